"""The perfect-information bound and plan (uam_torchrl.oracle): hand-made episodes whose optimum is
known by hand, and a property over 200 random episodes: no policy of the project, nor the replayed
plan, ever delivers more than the bound, and the plan keeps every invariant of the checker."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from uam_torchrl.algorithms.fixed import fixed_policy, random_policy
from uam_torchrl.config import EvalConfig
from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.config import SPEC_V1_RULES
from uam_torchrl.env.invariants import InvariantChecker
from uam_torchrl.env.maps import generate_city, write_map
from uam_torchrl.episodes import evaluation_passengers
from uam_torchrl.evaluate import run_episodes
from uam_torchrl.oracle import build_network, instance_of, solve_bound, solve_plan
from uam_torchrl.oracle.episodes import solve_episodes
from uam_torchrl.oracle.plan import EpisodePlan, aircraft_schedules, plan_policy

ROOT = Path(__file__).resolve().parents[1]
DT_S = 30.0


def line_map(tmp_path: Path, pads: int, spacing_km: float = 20.0) -> str:
    """``pads`` sites on one meridian, ``spacing_km`` apart, centred in the area."""
    lat0, spacing_deg = 32.8, spacing_km / 111.2
    sites = [
        {"id": chr(65 + k), "name": f"pad {k}", "latitude": lat0 + (k - (pads - 1) / 2) * spacing_deg,
         "longitude": -97.0, "arrivals_per_h": 0.0}
        for k in range(pads)
    ]  # fmt: skip
    path = tmp_path / f"line{pads}.yaml"
    path.write_text(yaml.safe_dump({"name": f"line{pads}", "area_half_width_m": 30_000.0, "vertiports": sites}))
    return str(path)


def scripted_env(config: EnvConfig, passengers) -> UAMEnv:
    """One env whose arrivals are ``passengers`` [(origin, destination, step)]: the random demand is
    off (all rates 0) and these are enqueued at their step (step 0: the initial queue's one step)."""
    env = UAMEnv(config, num_envs=1, seed=0)
    queues = env.queues

    def arrive(step, streams, env_mask=None, rate_scale=None):
        now = int(step[0])
        new = torch.zeros(1, queues.num_vertiports, dtype=torch.long)
        arriving = sorted((o, d) for o, d, s in passengers if s == now)
        for o, _ in arriving:
            new[0, o] += 1
        destination = torch.tensor([d for _, d in arriving], dtype=torch.long)
        return new.sum(-1), queues.enqueue(step, new, destination, env_mask)

    queues.arrive = arrive
    return env


def hand_config(tmp_path, pads: int, aircraft: int, steps: int, **changes) -> EnvConfig:
    settings = dict(
        map_file=line_map(tmp_path, pads),
        num_agents=aircraft,
        initial_pads="round_robin",  # aircraft j on pad j mod N
        episode_length_s=steps * DT_S,
        demand={"arrivals_per_h": [0.0] * pads, "initial_queue_s": DT_S, **changes.pop("demand", {})},
    )
    settings.update(changes)
    return EnvConfig(**settings)


def bound_and_plan(config: EnvConfig, passengers, *, stops: bool = False) -> tuple[float, float, float]:
    """(the bound, the plan's model, what the plan delivers flown in the simulator)."""
    env = scripted_env(config, passengers)
    start_pads = [j % env.num_vertiports for j in range(env.num_agents)]
    origin, destination, arrival = (np.array([p[k] for p in passengers], dtype=np.int64) for k in range(3))
    deadline = np.maximum(arrival + env.queues.patience_steps - 1, 0)
    instance = instance_of(env, start_pads, origin, destination, arrival, deadline)
    bound = solve_bound(build_network(instance))
    network = build_network(instance, stops=stops, energy="fleet")
    plan = solve_plan(network, start=bound, time_limit_s=20)
    schedules = aircraft_schedules(instance, network.flights, plan.flight_counts, plan.wait_counts, start_pads, env)
    policy = plan_policy(env, [EpisodePlan(tuple(start_pads), schedules)], 1)
    rollout = env.rollout(env.num_steps, policy=policy, break_when_any_done=False)
    return bound.objective, plan.objective, float(rollout["next", "info", "passengers_served"][0, -1])


def legs(tmp_path, pads: int = 2) -> np.ndarray:
    env = UAMEnv(hand_config(tmp_path, pads, 1, 40))
    return np.where(np.eye(pads, dtype=bool), 0, np.array(env.route_steps) + 2)


def test_one_aircraft_carries_its_seats_once_when_a_second_trip_cannot_land_in_time(tmp_path):
    leg = int(legs(tmp_path)[0, 1])
    three = [(0, 1, 0)] * 3
    assert bound_and_plan(hand_config(tmp_path, 2, 1, leg), three) == pytest.approx((3, 3, 3))
    # Five for 4 seats: the fifth needs A→B→A→B, three legs; the episode holds two.
    five = [(0, 1, 0)] * 5
    assert bound_and_plan(hand_config(tmp_path, 2, 1, 3 * leg - 1), five) == pytest.approx((4, 4, 4))
    assert bound_and_plan(hand_config(tmp_path, 2, 1, 3 * leg), five) == pytest.approx((5, 5, 5))


def test_two_aircraft_cross(tmp_path):
    leg = int(legs(tmp_path)[0, 1])
    crossing = [(0, 1, 0), (0, 1, 0), (1, 0, 0), (1, 0, 0)]
    assert bound_and_plan(hand_config(tmp_path, 2, 2, leg), crossing) == pytest.approx((4, 4, 4))
    assert bound_and_plan(hand_config(tmp_path, 2, 2, leg - 1), crossing) == pytest.approx((0, 0, 0))


def test_a_passenger_who_leaves_before_any_aircraft_can_reach_it_is_not_counted(tmp_path):
    leg = int(legs(tmp_path)[0, 1])
    passengers = [(0, 1, 0), (1, 0, 0)]  # the aircraft starts on A; B's passenger waits for it
    patient = {"patience_s": (leg + 1) * DT_S}  # may still board at state leg
    impatient = {"patience_s": leg * DT_S}  # gone at state leg, when the aircraft lands on B
    assert bound_and_plan(hand_config(tmp_path, 2, 1, 2 * leg, demand=patient), passengers) == pytest.approx((2, 2, 2))
    assert bound_and_plan(hand_config(tmp_path, 2, 1, 2 * leg, demand=impatient), passengers) == pytest.approx(
        (1, 1, 1)
    )


def test_the_way_back_waits_for_the_charger(tmp_path):
    """One aircraft whose battery holds exactly one flight (the take-off minimum): it lands on B
    empty and needs ceil(minimum / charge per step) steps on the charger before it can fly back: an
    episode of two legs brings 4 passengers, one that leaves time for the charge 8.
    Four passengers each way fill the aircraft, and no fraction of it can hold more than its share of
    a battery, so the bound equals the optimum (up to the model's 1e-3 kWh in the simulator's favour;
    see the next test for where it does not)."""
    leg = int(legs(tmp_path)[0, 1])
    env = UAMEnv(hand_config(tmp_path, 2, 1, 40))
    minimum_kwh = float(env.takeoff_min_kwh[0])
    charging = math.ceil(minimum_kwh / (env.config.battery.charger_power_w * DT_S / 3.6e6))
    one_flight = {"capacity_kwh": minimum_kwh}
    passengers = [(0, 1, 0)] * 4 + [(1, 0, 0)] * 4
    short = hand_config(tmp_path, 2, 1, 2 * leg, battery=one_flight, demand={"patience_s": 3600.0})  # no time to charge
    enough = hand_config(tmp_path, 2, 1, 2 * leg + charging, battery=one_flight, demand={"patience_s": 3600.0})
    assert bound_and_plan(short, passengers) == pytest.approx((4, 4, 4), abs=1e-2)
    assert bound_and_plan(enough, passengers) == pytest.approx((8, 8, 8))


def test_the_lp_bound_lets_a_fraction_of_an_aircraft_fly_one_passenger(tmp_path):
    """Where one passenger fills a quarter of the seats, a quarter of the aircraft can carry it on a
    quarter of the take-off minimum: the LP's bound (2) is above the optimum (1), never below, and
    the integer plan finds the optimum."""
    leg = int(legs(tmp_path)[0, 1])
    env = UAMEnv(hand_config(tmp_path, 2, 1, 40))
    minimum_kwh = float(env.takeoff_min_kwh[0])
    charging = math.ceil((minimum_kwh - 1.0) / (env.config.battery.charger_power_w * DT_S / 3.6e6))
    soc = (minimum_kwh + 1.0) / env.config.battery.capacity_kwh
    short = hand_config(tmp_path, 2, 1, 2 * leg + charging - 1, battery={"initial_soc": soc})
    assert bound_and_plan(short, [(0, 1, 0), (1, 0, 1)]) == pytest.approx((2, 1, 1))


def test_a_stop_on_the_way_serves_both_passengers(tmp_path):
    """A—B—C on a line, one aircraft on A: A→B and A→C passengers both ride A→B→C (a stop)."""
    steps = legs(tmp_path, 3)
    passengers = [(0, 2, 0), (0, 1, 0)]
    horizon = int(steps[0, 1] + steps[1, 2])
    assert horizon < steps[0, 2] + steps[2, 1] + steps[1, 2]  # no time to go A→C and back through B
    assert bound_and_plan(hand_config(tmp_path, 3, 1, horizon), passengers, stops=True) == pytest.approx((2, 2, 2))
    # The direct-flight network plans one of them; flown, first-come boarding seats both anyway.
    bound, plan, flown = bound_and_plan(hand_config(tmp_path, 3, 1, horizon), passengers, stops=False)
    assert (bound, plan) == pytest.approx((2, 1)) and flown <= bound


# --------------------------------------------------------------------------- 200 random episodes
PROPERTY_STEPS = 20


def property_configs(tmp_path) -> list[EnvConfig]:
    """8 cities of 2-4 pads with 1-5 aircraft over 20 steps: the calibrated rules, spec_v1's, and
    operations' (reserve, capacity, charging curve, demand by time of day)."""
    operations = dict(
        reserve={"soc": 0.2},
        capacity={"fatos": 1, "stands": 3, "chargers": 1},
        battery={"taper_soc": 0.8},
        demand={"profile": "nhts_weekday", "start_hour": 6.0, "start_hour_max": 20.0},
    )
    configs = []
    for k, (pads, aircraft, rules) in enumerate(
        [(2, 1, {}), (3, 2, {}), (4, 3, {}), (3, 5, {}), (2, 2, SPEC_V1_RULES), (4, 4, SPEC_V1_RULES),
         (3, 3, operations), (4, 5, operations)]
    ):  # fmt: skip
        path = tmp_path / f"city{k}.yaml"
        write_map(generate_city(pads, seed=k, half_width_m=20_000.0, mean_arrivals_per_h=40.0), path, command="test")
        settings = {"map_file": str(path), "num_agents": aircraft, "episode_length_s": PROPERTY_STEPS * DT_S}
        for key, value in rules.items():
            settings[key] = {**settings.get(key, {}), **value} if isinstance(value, dict) else value
        configs.append(EnvConfig(**settings))
    return configs


def smoke_learner(config: EnvConfig, tmp_path: Path):
    from uam_torchrl.config import to_run_config
    from uam_torchrl.policy import load_policy
    from uam_torchrl.train import train

    run = to_run_config(
        {
            "algo": {"name": "commnet_mappo"},
            "trainer": {"name": "ppo"},
            "actor": {"name": "commnet"},
            "critic": {"name": "centralized"},
            "train": {"episodes": 2, "num_envs": 2},
            "env": {
                "map_file": config.map_file,
                "num_agents": config.num_agents,
                "episode_length_s": config.episode_length_s,
            },
            "logger": {"wandb": False},
            "eval": {"episodes": 2, "num_envs": 2, "video": False},
        }
    )
    train(run, tmp_path)
    return load_policy(tmp_path).policy


@pytest.mark.slow
def test_no_policy_and_no_plan_exceeds_the_bound_in_200_random_episodes(tmp_path):
    eval_config = EvalConfig(episodes=25, num_envs=25, seed=7, video=False)
    torch.manual_seed(0)
    checked, plan_served = 0, 0.0
    for index, config in enumerate(property_configs(tmp_path)):
        env = UAMEnv(config, num_envs=1)
        results = solve_episodes(config, eval_config, time_limit_s=0.05, retry=False)  # any plan will do here
        bounds = np.array([r.upper_bound for r in results])
        assert len(bounds) == 25 and (bounds >= 0).all()
        arrivals = np.array([len(p.origin) for p in evaluation_passengers(config, eval_config)])
        assert (bounds <= arrivals + 1e-6).all()
        policies = {
            "monte_carlo": random_policy(None, env),
            "greedy": fixed_policy("greedy", env),
            "greedy_local": fixed_policy("greedy_local", env),
        }
        if index == 0:
            policies["commnet_mappo (smoke)"] = smoke_learner(config, tmp_path / "learner")
        for name, policy in policies.items():
            served = run_episodes(policy, config, eval_config)["services"].sum(-1).numpy()
            assert (served <= bounds + 1e-6).all(), f"{name} beat the bound on config {index}: {served} > {bounds}"
        # The plan flown step by step on the evaluation's env, each step checked as it happens (the
        # capacity invariants read the env's state).
        plan = plan_policy(env, [r.plan for r in results], eval_config.num_envs)
        flown = UAMEnv(config, num_envs=eval_config.num_envs, seed=eval_config.seed)
        check = InvariantChecker(flown)
        td = flown.reset()
        assert check.observation(td) == []
        for t in range(flown.num_steps):
            out = flown.step(plan(td))
            assert check.transition(out, out["next"]) == [], f"config {index}, step {t}"
            td = out["next"]
        served = td["info", "passengers_served"].numpy()
        assert (served <= bounds + 1e-6).all(), f"the plan beat the bound on config {index}: {served} > {bounds}"
        plan_served += served.sum()
        checked += len(bounds)
    assert checked >= 200 and plan_served > 0  # the plans flew passengers: alighting was checked too


# --------------------------------------------------------------------------- the command and the preset
SHORT = ["env.episode_length_s=600", "eval.episodes=2", "eval.num_envs=2"]


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("oracle") / "out"
    args = [*SHORT, "time_limit_s=5", f"out={out}"]
    return out, subprocess.run([sys.executable, "-m", "uam_torchrl.oracle", *args], capture_output=True, text=True)


def test_the_command_writes_each_episodes_bound_and_plan(oracle_run):
    out, done = oracle_run
    assert done.returncode == 0, done.stderr[-3000:]
    record = json.loads((out / "oracle.json").read_text())
    assert record["eval"] == {"seed": 2023, "episodes": 2, "num_envs": 2}
    assert [e["episode"] for e in record["episodes"]] == [0, 1]
    for episode in record["episodes"]:
        assert 0 <= episode["plan_services"] <= episode["upper_bound"] + 1e-6 <= episode["arrivals"] + 1e-6
    assert record["relaxations"] and record["command"].startswith("python -m uam_torchrl.oracle")


@pytest.mark.parametrize(
    "args, message",
    [
        (["out={out}"], "oracle.json exists already; choose another out=<dir>"),
        (["time_limit_s=-1", "out={new}"], "time_limit_s = '-1' is not allowed; expected a number > 0"),
        (["bound=reachability", "out={new}"], "bound = 'reachability' is not allowed with plan=true"),
        (["plan=maybe", "out={new}"], "plan = 'maybe' is not allowed; expected true or false"),
        (["env.num_agents=0", "out={new}"], "env.num_agents = 0 is not allowed"),
        ([], "out=<dir> is missing"),
    ],
)
def test_a_bad_input_is_one_line(oracle_run, tmp_path, capsys, args, message):
    from uam_torchrl.oracle.__main__ import main

    out, _ = oracle_run
    with pytest.raises(SystemExit) as exited:
        main([arg.format(out=out, new=tmp_path / "new") for arg in args])
    error = capsys.readouterr().err
    assert exited.value.code == 2 and message in error and error.count("\n") == 1, error
    assert not (tmp_path / "new").exists()


def test_algo_oracle_plan_evaluates_like_any_policy_through_run_py(oracle_run, tmp_path):
    from conftest import run_py

    common = [*SHORT, "eval.video=false", "logger=csv"]
    done = run_py(tmp_path, "algo=oracle_plan", "actor.time_limit_s=5", *common, f"hydra.run.dir={tmp_path / 'run'}")
    assert done.returncode == 0, done.stderr[-3000:]
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["algo"] == "oracle_plan" and metrics["episodes"] == 2
    record = json.loads((oracle_run[0] / "oracle.json").read_text())  # the same evaluation's bounds
    assert metrics["services_per_episode"] <= record["summary"]["upper_bound_mean"] + 1e-6


def test_a_plan_refuses_an_evaluation_it_was_not_made_for(tmp_path):
    config = EnvConfig(episode_length_s=600.0)
    planned_for = EvalConfig(episodes=1, num_envs=1, seed=1, video=False)
    results = solve_episodes(config, planned_for, time_limit_s=2)
    policy = plan_policy(UAMEnv(config), [r.plan for r in results], 1)
    with pytest.raises(RuntimeError, match="planned for another evaluation"):
        run_episodes(policy, config, EvalConfig(episodes=1, num_envs=1, seed=2, video=False))


def test_the_reachability_bound_counts_the_passengers_an_unlimited_fleet_could_fetch_in_time(tmp_path):
    from uam_torchrl.oracle.model import reachability_bound

    leg = int(legs(tmp_path)[0, 1])
    config = hand_config(tmp_path, 2, 1, 2 * leg, demand={"patience_s": leg * DT_S})
    env = UAMEnv(config)
    # Five A→B at 0 (an unlimited fleet takes them all), B→A at 0 (gone at state leg, when an aircraft
    # from A lands), A→B at leg + 1 (cannot land by 2·leg).
    passengers = [(0, 1, 0)] * 5 + [(1, 0, 0), (0, 1, leg + 1)]
    origin, destination, arrival = (np.array([p[k] for p in passengers]) for k in range(3))
    deadline = np.maximum(arrival + env.queues.patience_steps - 1, 0)
    instance = instance_of(env, [0], origin, destination, arrival, deadline)
    assert reachability_bound(instance) == 5
    assert solve_bound(build_network(instance)).objective == pytest.approx(4)  # one aircraft, 4 seats
