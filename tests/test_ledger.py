"""Episodes as data (uam_torchrl/env/ledger.py, uam_torchrl/episodes.py; docs/environment.md,
"Episodes as data"): every passenger an evaluation episode draws, by id, with its fate. What an
episode draws (passengers, start pads, start hour) is the same under every policy; which passengers
a full queue turns away, and every fate, depend on it."""

from __future__ import annotations

import csv
import functools
import gzip
from collections import Counter

import numpy as np
import pytest
import torch

from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.config import EvalConfig, to_run_config
from uam_torchrl.env import GROUP, EnvConfig, UAMEnv
from uam_torchrl.env.config import SPEC_V1_RULES, CapacityConfig, DemandConfig, ReserveConfig
from uam_torchrl.env.energy import BatteryParams
from uam_torchrl.env.ledger import COLUMNS, OUTCOMES
from uam_torchrl.episodes import EpisodePassengers, evaluation_passengers
from uam_torchrl.rollouts import evaluation_rollouts

EVAL = EvalConfig(episodes=4, num_envs=4, seed=7)
POLICIES = ("random", "greedy", "greedy_local")  # Monte Carlo, the dispatcher and its local twin


def _operations(**demand) -> EnvConfig:
    """conf/env/operations.yaml as an EnvConfig."""
    return EnvConfig(
        reserve=ReserveConfig(soc=0.2),
        capacity=CapacityConfig(fatos=1, stands=4, chargers=2),
        battery=BatteryParams(taper_soc=0.8),
        demand=DemandConfig(profile="nhts_weekday", start_hour=6.0, start_hour_max=20.0, **demand),
    )


CONFIGS = {
    "dallas": EnvConfig,
    "spec_v1": lambda: EnvConfig(**SPEC_V1_RULES),
    "operations": _operations,
    "dallas_queue_2": lambda: EnvConfig(demand=DemandConfig(queue_capacity=2)),
    # Patience (10 steps) shorter than the initial queue (20 steps): its oldest may board at state 0 only.
    "dallas_patience_10": lambda: EnvConfig(demand=DemandConfig(patience_s=300.0)),
}


def _policy(name: str, config: EnvConfig):
    torch.manual_seed(0)  # Monte Carlo's generator is seeded from torch's
    return fixed_policy(name, UAMEnv(config, num_envs=1, seed=0))


@functools.cache
def _played(config_name: str, policy_name: str):
    """(last step of the rollout, the ledger's episodes) of ``policy_name``'s evaluation episodes."""
    config = CONFIGS[config_name]()
    rounds = evaluation_rollouts(_policy(policy_name, config), config, EVAL, record_passengers=True)
    (env, rollout), *more = list((env, rollout[:, -1]) for env, rollout in rounds)
    assert not more
    return env, rollout, env.ledger.episodes()


@functools.cache
def _drawn(config_name: str) -> list[EpisodePassengers]:
    return evaluation_passengers(CONFIGS[config_name](), EVAL)


@pytest.mark.parametrize("config_name", ["dallas", "spec_v1", "operations"])
def test_every_policy_sees_the_passengers_start_pads_and_hours_evaluation_passengers_gives(config_name):
    drawn = _drawn(config_name)
    assert [d.episode for d in drawn] == list(range(EVAL.episodes))
    hours = {d.start_hour for d in drawn}
    if config_name == "operations":  # each episode's hour drawn in 06:00-20:00
        assert len(hours) == EVAL.episodes and all(6.0 <= h <= 20.0 for h in hours)
    else:
        assert hours == {8.0}
    for policy_name in POLICIES:
        env, _, episodes = _played(config_name, policy_name)
        for d, played in zip(drawn, episodes, strict=True):
            assert (d.num_steps, d.patience_steps) == (env.num_steps, env.queues.patience_steps)
            assert played["finished"] and played["start_pads"] == d.start_pads and len(d.start_pads) == env.num_agents
            assert played["start_hour"] == d.start_hour
            for name in ("origin", "destination", "arrival_step", "deadline_step"):
                assert np.array_equal(played[name], getattr(d, name)), (policy_name, d.episode, name)
            assert (d.origin != d.destination).all() and d.arrival_step.min() <= 0 < d.arrival_step.max()
            assert (np.diff(d.arrival_step) >= 0).all()  # ids in order of drawing: step first
            assert np.array_equal(d.deadline_step, np.maximum(d.arrival_step + d.patience_steps - 1, 0))
    assert _drawn(config_name) == evaluation_passengers(CONFIGS[config_name](), EVAL)  # and it is reproducible


def test_a_full_queue_turns_away_whom_the_policy_decides_but_draws_the_same():
    """With two places per queue, which arrivals find it full depends on who boarded before: the
    turned-away sets of two policies differ, while the passengers drawn are the same."""
    turned_away = {}
    for policy_name in ("random", "greedy"):
        _, _, episodes = _played("dallas_queue_2", policy_name)
        for k, (played, d) in enumerate(zip(episodes, _drawn("dallas_queue_2"), strict=True)):
            assert np.array_equal(played["origin"], d.origin) and np.array_equal(played["destination"], d.destination)
            assert np.array_equal(played["arrival_step"], d.arrival_step)
        turned_away[policy_name] = [set(e["passenger"][e["outcome"] == "turned_away"].tolist()) for e in episodes]
    assert all(turned_away["greedy"]) and all(turned_away["random"])
    assert turned_away["greedy"] != turned_away["random"]


@pytest.mark.parametrize("policy_name", POLICIES)
@pytest.mark.parametrize("config_name", ["dallas", "spec_v1", "operations", "dallas_queue_2", "dallas_patience_10"])
def test_the_ledger_agrees_with_the_envs_own_counters(config_name, policy_name):
    env, last, episodes = _played(config_name, policy_name)
    info, agents = last["next", "info"], last["next", GROUP, "info"]
    assert torch.equal(env.ledger.seat_ids >= 0, env.seats >= 0)
    outcomes_seen, left_at_once = Counter(), 0
    for b, e in enumerate(episodes):
        outcome = e["outcome"]
        count = Counter(outcome.tolist())
        outcomes_seen.update(count)
        assert set(count) <= set(OUTCOMES)
        assert len(outcome) == info["passengers_arrived"][b].item()
        assert count["delivered"] == info["passengers_served"][b].item()
        assert count["turned_away"] + count["gave_up"] + count["stranded"] == info["passengers_lost"][b].item()
        assert count["waiting_at_end"] == info["passengers_waiting"][b].item()
        assert count["aboard_at_end"] == info["passengers_aboard"][b].item()
        boarded = e["boarding_step"] >= 0
        assert boarded.sum() == info["boarding_waits"][b].sum().item()
        delivered = outcome == "delivered"
        services = np.bincount(e["aircraft"][delivered], minlength=env.num_agents)
        assert services.tolist() == agents["services"][b].tolist()
        # Boarding within the passenger's window, delivery later, each fate with its own steps.
        low = np.maximum(e["arrival_step"], 0)
        assert (e["boarding_step"][boarded] >= low[boarded]).all()
        assert (e["boarding_step"][boarded] <= e["deadline_step"][boarded]).all()
        assert (e["aircraft"][boarded] >= 0).all() and (e["aircraft"][~boarded] == -1).all()
        assert (e["delivery_step"][delivered] > e["boarding_step"][delivered]).all()
        assert (e["delivery_step"][~delivered] == -1).all()
        assert set(outcome[~boarded]) <= {"gave_up", "turned_away", "waiting_at_end"}
        assert set(outcome[boarded]) <= {"delivered", "stranded", "aboard_at_end"}
        gave_up, away, stranded = (outcome == name for name in ("gave_up", "turned_away", "stranded"))
        assert np.array_equal(e["lost_step"][gave_up], e["deadline_step"][gave_up] + 1)
        assert np.array_equal(e["lost_step"][away], low[away])
        assert (e["lost_step"][stranded] > e["boarding_step"][stranded]).all()
        assert (e["lost_step"][~(gave_up | away | stranded)] == -1).all()
        left_at_once += int((gave_up & (e["arrival_step"] + env.queues.patience_steps - 1 < 0)).sum())
        waiting = outcome == "waiting_at_end"
        assert (e["deadline_step"][waiting] >= env.num_steps).all()  # still within its patience at the end
    assert outcomes_seen["gave_up"] + outcomes_seen["waiting_at_end"] > 0
    assert outcomes_seen["delivered"] + outcomes_seen["stranded"] + outcomes_seen["aboard_at_end"] > 0
    if (config_name, policy_name) == ("spec_v1", "random"):  # Monte Carlo runs aircraft dry: depletion = "lost"
        assert outcomes_seen["stranded"] > 0
    if policy_name != "random":  # Monte Carlo may deliver no one in four episodes (the paper's 0.2 per hour)
        assert outcomes_seen["delivered"] > 0
    if config_name == "dallas_queue_2":
        assert outcomes_seen["turned_away"] > 0
    if config_name == "dallas_patience_10":  # deadline max(a + P - 1, 0) = 0: gone at state 1
        assert left_at_once > 0


def _hold(td):
    return td.set((GROUP, "action"), torch.zeros(td[GROUP, "action_mask"].shape[:-1], dtype=torch.long))


def test_a_finished_episode_stays_readable_after_the_reset_that_follows_it():
    """TorchRL's rollout does not reset after its last step, but step_and_maybe_reset (collectors, a
    longer rollout) and the next rollout do: the ledger keeps each env's last finished episode."""
    config = EnvConfig(episode_length_s=300.0)  # 10 steps
    env = UAMEnv(config, num_envs=2, seed=3, record_passengers=True)
    t = env.num_steps
    assert env.ledger.episodes()[0]["steps"] == 0  # nothing played yet
    first = env.rollout(t, _hold, break_when_any_done=False)
    played = env.ledger.episodes()
    assert all(e["finished"] and e["steps"] == t for e in played)
    assert [len(e["passenger"]) for e in played] == first["next", "info", "passengers_arrived"][:, -1].tolist()
    # The next rollout resets first; its last episode ends at step t - 1 of t + 3, and 3 steps follow.
    longer = env.rollout(t + 3, _hold, break_when_any_done=False)
    kept = env.ledger.episodes()
    assert [e["finished"] for e in kept] == [True, True]
    assert [len(e["passenger"]) for e in kept] == longer["next", "info", "passengers_arrived"][:, t - 1].tolist()
    assert kept[0]["arrival_step"].max() <= t
    env.reset()  # again: the last finished episode is kept until the next one finishes
    assert [len(e["passenger"]) for e in env.ledger.episodes()] == [len(e["passenger"]) for e in kept]
    fresh = UAMEnv(config, num_envs=2, seed=3, record_passengers=True)
    fresh.reset()
    started = fresh.ledger.episodes()  # the current one when none has finished
    assert [e["finished"] for e in started] == [False, False]
    assert all(e["steps"] == 0 and (e["arrival_step"] <= 0).all() for e in started)
    unrecorded = UAMEnv(config, num_envs=2, seed=3)
    assert unrecorded.ledger is None and unrecorded.queues.ids is None
    assert not UAMEnv(EnvConfig(compile=True), record_passengers=True).compiled  # the ledger's hooks run eager


def test_evaluate_to_writes_every_episodes_passengers(tmp_path):
    from uam_torchrl.evaluate import evaluate_to

    components = {"trainer": {"name": "none"}, "actor": {"name": "greedy"}, "critic": {"name": "none"}}
    run = to_run_config(
        {"algo": {"name": "greedy"}, **components, "eval": {"episodes": 3, "num_envs": 2, "video": False}}
    )
    metrics = evaluate_to(tmp_path, fixed_policy("greedy", UAMEnv(run.env, num_envs=1, seed=0)), run)
    with gzip.open(tmp_path / "eval_passengers.csv.gz", "rt") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    expected = "episode passenger origin destination arrival_step deadline_step boarding_step aircraft"
    assert reader.fieldnames == ["episode", *COLUMNS] == [*expected.split(), "delivery_step", "lost_step", "outcome"]
    drawn = evaluation_passengers(run.env, run.eval)  # two rounds: the second's first episode only
    assert [int(r["episode"]) for r in rows] == [d.episode for d in drawn for _ in d.origin]
    assert [int(r["passenger"]) for r in rows] == [k for d in drawn for k in range(len(d.origin))]
    for name in ("origin", "destination", "arrival_step", "deadline_step"):
        assert [int(r[name]) for r in rows] == [int(v) for d in drawn for v in getattr(d, name)]
    delivered = sum(r["outcome"] == "delivered" for r in rows)
    assert delivered == pytest.approx(metrics["passengers_served_per_episode"] * 3)
    assert len(rows) == pytest.approx(metrics["passengers_arrived_per_episode"] * 3)
