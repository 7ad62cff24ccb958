"""Soak UAMEnv: random configs and maps, adversarial actions, refused inputs and partial resets, with
every invariant of docs/environment.md (Section 14) checked after every step and every reset.

    python bench/soak.py [--agent-steps 10000000] [--seed 0] [--threads N] [--out bench/results/soak.json]

Prints how many agent-steps, steps, resets and configs it ran and each invariant's violations (0
expected), and writes the same to --out. Exits 1 on any violation. `make soak` runs 10^7 agent-steps;
the test suite runs 10^5 (tests/test_soak.py).

Per config: a random map (2..5 of the Dallas sites, random arrival rates, a wider or tighter area)
or the packaged one, and random values for every rule that changes the dynamics (agents, seats,
step length, episode length, observability and range, landing radius, depletion, hover, demand,
queues, patience, initial pads, battery charge, shaping, k-nearest observation, seen queues, the
egocentric frame, demand by time of day, energy reserve, vertiport capacity). Per step, one of:
a valid random action; any action (masked ones are executed as HOLD); a per-agent mix; each given as indices of a random
integer dtype or as a one-hot of a random dtype. Each config's first step and one step in 20 first submit an input
the env must refuse (float or bool indices, NaN or two-hot one-hots, an index out of range, a wrong shape, no
action key, a step past the end) and checks that it raised the documented error and changed nothing.
Finished sub-environments are reset together with a random 3 % of the others (TorchRL's partial
reset); now and then all are reset.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import random
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import torch
import yaml

from uam_torchrl.env import NUM_ACTIONS, EnvConfig, UAMEnv
from uam_torchrl.env.actions import random_valid_action
from uam_torchrl.env.config import (
    CapacityConfig,
    CitiesConfig,
    DemandConfig,
    ObservationConfig,
    ReserveConfig,
    RewardWeights,
)
from uam_torchrl.env.energy import AircraftParams, BatteryParams
from uam_torchrl.env.invariants import InvariantChecker
from uam_torchrl.env.map import load_map
from uam_torchrl.env.reserve import min_landing_radius_m
from uam_torchrl.rundir import write_json_atomic

RESULTS = Path(__file__).parent / "results" / "soak.json"
INDEX_DTYPES = (torch.int64, torch.int32, torch.int16, torch.int8, torch.uint8)
ONE_HOT_DTYPES = (torch.bool, torch.float32, torch.float64, torch.int64, torch.uint8)
ENV_STATE = ("t", "position_m", "pad", "energy_kwh", "seats", "lost", "visited", "departure_pad")


def random_map(rng: random.Random, directory: Path, index: int) -> str:
    dallas = load_map("dallas")
    sites = rng.sample(list(dallas.vertiports), rng.randint(2, len(dallas.vertiports)))
    raw = {
        "name": f"soak{index}",
        "area_half_width_m": rng.choice([30_000.0, 32_000.0, 45_000.0, 80_000.0]),
        "vertiports": [
            {
                "id": v.id,
                "name": v.name,
                "latitude": v.latitude_deg,
                "longitude": v.longitude_deg,
                "arrivals_per_h": rng.choice([0.0, 2.0, 30.0, 200.0]),
            }
            for v in sites
        ],
    }
    path = directory / f"soak{index}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def random_config(rng: random.Random, directory: Path, index: int) -> EnvConfig:
    dt_s = rng.choice([10.0, 15.0, 30.0, 60.0])
    # A move may not be longer than a landing disc is wide (docs/environment.md §4): r >= v·dt / 2.
    step_m = AircraftParams().cruise_speed_m_s * dt_s
    landing_radius_m = rng.choice([r for r in (1_600.0, 4_000.0, 10_000.0) if 2 * r >= step_m])
    # An energy reserve needs a landing radius beyond about half a move (EnvConfig.reserve).
    reserve = ReserveConfig()
    if landing_radius_m > min_landing_radius_m(AircraftParams().cruise_speed_m_s * dt_s):
        reserve = rng.choice(
            [ReserveConfig(), ReserveConfig(soc=rng.choice([0.0, 0.2, 0.5])), ReserveConfig(minutes=5.0)]
        )
    num_agents = rng.choice([1, 2, 3, 5, 10, 16])
    # Vertiport capacity: at least one stand per aircraft over the 2..5 pads of any map.
    capacity = CapacityConfig(
        fatos=rng.choice([None, None, 0, 1, 2]),
        stands=rng.choice([None, 16] if num_agents > 8 else [None, 4, 16]),
        chargers=rng.choice([None, None, 0, 1, 2]),
    )
    config = EnvConfig(
        map_file="dallas" if rng.random() < 0.4 else random_map(rng, directory, index),
        num_agents=num_agents,
        capacity=capacity,
        aircraft=AircraftParams(seats=rng.choice([1, 2, 4, 6])),
        battery=BatteryParams(initial_soc=rng.choice([0.05, 0.2, 0.6, 1.0])),
        demand=DemandConfig(
            demand_scale=rng.choice([0.0, 0.5, 1.0, 8.0]),
            queue_capacity=rng.choice([1, 4, 32]),
            patience_s=rng.choice([60.0, 600.0, 1800.0]),
            initial_queue_s=rng.choice([0.0, 600.0]),
            gravity_exponent=rng.choice([0.0, 1.1, 3.0]),
            profile=rng.choice([None, None, "nhts_weekday"]),
            start_hour=rng.choice([0.0, 8.0, 23.5]),
            start_hour_max=rng.choice([None, 24.0]),
        ),
        reward=RewardWeights(shaping=rng.choice(["paper", "potential"]), landing=rng.choice([0.0, 1.0])),
        observation=ObservationConfig(
            nearest_aircraft=rng.choice([None, None, 1, 3, 8]),
            nearest_vertiports=rng.choice([None, None, 1, 3]),
            vertiport_queues=bool(rng.random() < 0.5),
        ),
        dt_s=dt_s,
        episode_length_s=dt_s * rng.choice([3, 8, 40, 120]),
        obs_mode=rng.choice(["pomdp", "fomdp"]),
        observation_range_m=rng.choice([2_000.0, 15_000.0, 100_000.0]),
        collision_distance_m=rng.choice([0.0, 150.0, 5_000.0]),
        separation_distance_m=rng.choice([0.0, 555.0, 10_000.0]),
        landing_radius_m=landing_radius_m,
        reserve=reserve,
        initial_pads=rng.choice(["random", "round_robin"]),
        depletion=rng.choice(["lost", "none"]),
        airborne_hold=rng.random() < 0.3,
        land_at_departure=rng.random() < 0.3,
    )
    if rng.random() < 0.3:  # the egocentric frame needs both k; drawn last, so the draws above stay
        seen = config.observation
        config.observation = ObservationConfig(
            frame="egocentric",
            nearest_aircraft=seen.nearest_aircraft or 2,
            nearest_vertiports=seen.nearest_vertiports or 6,
            vertiport_queues=seen.vertiport_queues,
        )
        # Half of those: each environment its own generated city (per-environment maps), with what
        # they allow (no capacity, the maps' rates) and a move and radius the generator's routes hold for.
        if rng.random() < 0.5:
            first = rng.randrange(0, 10_000)
            fewest = rng.choice([2, 3, 4])
            cities = CitiesConfig(
                enabled=True,
                train_seeds=[first, first + rng.choice([1, 5, 40])],
                eval_seeds=[first + 100, first + 105],
                vertiports=[fewest, fewest + rng.choice([0, 3, 6])],
                mean_arrivals_per_h=[rng.choice([0.0, 10.0]), 40.0],
                split=rng.choice(["train", "eval"]),
            )
            config = dataclasses.replace(
                config,
                cities=cities,
                capacity=CapacityConfig(),
                demand=dataclasses.replace(config.demand, arrivals_per_h=None),
                landing_radius_m=4_000.0,
                dt_s=min(dt_s, 30.0),
            )
    return config


def adversarial_action(mask: torch.Tensor, rng: random.Random, generator: torch.Generator) -> torch.Tensor:
    valid = random_valid_action(mask, generator)
    anything = torch.randint(0, NUM_ACTIONS, mask.shape[:-1], generator=generator)
    mode = rng.choice(["valid", "valid", "any", "mixed"])
    if mode == "valid":
        index = valid
    elif mode == "any":
        index = anything
    else:
        index = torch.where(torch.rand(mask.shape[:-1], generator=generator) < 0.5, valid, anything)
    if rng.random() < 0.3:
        return torch.nn.functional.one_hot(index, NUM_ACTIONS).to(rng.choice(ONE_HOT_DTYPES))
    return index.to(rng.choice(INDEX_DTYPES))


def refused_input(td, env: UAMEnv, rng: random.Random, generator: torch.Generator):
    """(a tensordict the env must refuse, the error type it must raise)."""
    b, j = td.batch_size[0], env.num_agents
    bad = td.clone()
    index = random_valid_action(td["agents", "action_mask"], generator)
    kind = rng.choice(["float", "bool", "nan", "two_hot", "zero_hot", "too_big", "negative", "shape", "missing"])
    if kind == "float":
        bad["agents", "action"] = index.float() + 0.7
        return bad, TypeError
    if kind == "bool":
        bad["agents", "action"] = index > 0
        return bad, TypeError
    one_hot = torch.nn.functional.one_hot(index, NUM_ACTIONS).float()
    if kind == "nan":
        one_hot[rng.randrange(b), rng.randrange(j), rng.randrange(NUM_ACTIONS)] = float("nan")
        bad["agents", "action"] = one_hot
    elif kind == "two_hot":
        one_hot[rng.randrange(b), rng.randrange(j)] = 0.0
        one_hot[rng.randrange(b), rng.randrange(j), :2] = 1.0
        bad["agents", "action"] = one_hot
    elif kind == "zero_hot":
        one_hot[rng.randrange(b), rng.randrange(j)] = 0.0
        bad["agents", "action"] = one_hot
    elif kind in ("too_big", "negative"):
        index[rng.randrange(b), rng.randrange(j)] = NUM_ACTIONS if kind == "too_big" else -1
        bad["agents", "action"] = index
    elif kind == "shape":
        bad["agents", "action"] = torch.zeros(b, j, 3, dtype=torch.long)
    else:
        bad.exclude(("agents", "action"), inplace=True)
        return bad, KeyError
    return bad, ValueError


def _env_state(env: UAMEnv) -> list[torch.Tensor]:
    return [getattr(env, name).clone() for name in ENV_STATE] + [v.clone() for v in env.counters.values()]


def soak(agent_steps: int, seed: int = 0, log=print, configs=random_config) -> dict:
    """``configs(rng, directory, index)``: each config's rules (random_config; a test may hold some
    rule on, so that a fault planted in it cannot go unmet)."""
    rng = random.Random(seed)
    violations: Counter[str] = Counter()
    examples: dict[str, str] = {}
    totals = Counter()
    refused_configs: list[str] = []
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as maps:
        index = 0
        while totals["agent_steps"] < agent_steps:
            index += 1
            config = configs(rng, Path(maps), index)
            num_envs = rng.choice([1, 4, 16, 64, 64, 256])
            try:
                env = UAMEnv(config, num_envs=num_envs, seed=rng.randrange(2**31))
            except ValueError as error:  # a valid config the env refused: a bug too
                refused_configs.append(f"{config}: {error}")
                violations["a valid config is accepted"] += 1
                continue
            totals["configs"] += 1
            if env.cities is not None:
                totals["per_environment_map_configs"] += 1
            check = InvariantChecker(env)
            generator = torch.Generator().manual_seed(rng.randrange(2**31))
            context = f"config {index} (num_envs {num_envs}): {config}"

            def record(failed: list[str]) -> None:
                for name in failed:
                    violations[name] += 1
                    examples.setdefault(name, context)

            td = env.reset()
            record(check.observation(td))
            totals["resets"] += num_envs
            steps = min(3 * env.num_steps + 2, max(8, 40_000 // (num_envs * env.num_agents)))
            for step in range(steps):
                if step == 0 or rng.random() < 0.05:  # each config's first step too: every config is tried
                    bad, error_type = refused_input(td, env, rng, generator)
                    before = _env_state(env)
                    try:
                        env.step(bad)
                        violations[f"refuses a bad action ({error_type.__name__})"] += 1
                    except error_type:
                        totals["refused_inputs"] += 1
                    if not all(torch.equal(a, b) for a, b in zip(before, _env_state(env))):
                        record(["a refused input changes nothing"])
                td["agents", "action"] = adversarial_action(td["agents", "action_mask"], rng, generator)
                out = env.step(td)
                record(check.transition(td, out["next"]))
                totals["steps"] += 1
                totals["agent_steps"] += num_envs * env.num_agents
                if env.cities is not None:
                    totals["per_environment_map_agent_steps"] += num_envs * env.num_agents
                td = out["next"].exclude(("agents", "reward"))
                done = td["done"][:, 0]
                if done.any() and rng.random() < 0.05:  # a step past the end must be refused
                    td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
                    before = _env_state(env)
                    try:
                        env.step(td)
                        violations["refuses a step past the end"] += 1
                    except RuntimeError:
                        totals["refused_inputs"] += 1
                    if not all(torch.equal(a, b) for a, b in zip(before, _env_state(env))):
                        record(["a refused step changes nothing"])
                if rng.random() < 0.01:
                    td = env.reset()
                    record(check.observation(td))
                    totals["resets"] += num_envs
                    continue
                reset = done | (torch.rand(num_envs, generator=generator) < 0.03)
                if reset.any():
                    given = td.clone()
                    given.set("_reset", reset[:, None])
                    td = env.reset(given)
                    record(check.partial_reset(given, reset, td))
                    td = td.exclude("_reset")
                    totals["resets"] += int(reset.sum())
            log(
                f"config {index:4d}: {totals['agent_steps']:>11,d} agent-steps, "
                f"{sum(violations.values())} violations, {time.perf_counter() - started:7.1f} s"
            )
    seconds = time.perf_counter() - started
    return {
        "agent_steps": totals["agent_steps"],
        "steps": totals["steps"],
        "resets": totals["resets"],
        "configs": totals["configs"],
        "per_environment_map_configs": totals["per_environment_map_configs"],
        "per_environment_map_agent_steps": totals["per_environment_map_agent_steps"],
        "refused_inputs": totals["refused_inputs"],
        "seed": seed,
        "violations": dict(violations),
        "violation_count": sum(violations.values()),
        "examples": examples,
        "refused_configs": refused_configs[:10],
        "seconds": round(seconds, 1),
        "agent_steps_per_s": round(totals["agent_steps"] / seconds),
        "torch": torch.__version__,
        "machine": platform.machine(),
        "threads": torch.get_num_threads(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent-steps", type=int, default=10_000_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    args = parser.parse_args(argv)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    if args.agent_steps < 1:
        parser.error(f"--agent-steps = {args.agent_steps} is not allowed; expected an integer >= 1")
    report = soak(args.agent_steps, args.seed)
    print(
        f"{report['agent_steps']:,} agent-steps ({report['steps']:,} steps, {report['resets']:,} sub-environment "
        f"resets, {report['configs']} configs, {report['refused_inputs']:,} refused inputs) in "
        f"{report['seconds']} s: {report['violation_count']} invariant violations; "
        f"{report['per_environment_map_agent_steps']:,} of the agent-steps with per-environment maps "
        f"({report['per_environment_map_configs']} configs)"
    )
    for name, count in sorted(report["violations"].items()):
        print(f"  {count:8d}  {name}\n            first in {report['examples'].get(name, '-')}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(args.out, report)
    print(f"-> {args.out}")
    return 1 if report["violation_count"] else 0


if __name__ == "__main__":
    sys.exit(main())
