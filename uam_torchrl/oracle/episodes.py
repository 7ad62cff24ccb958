"""The bound and the plan of every evaluation episode, and the file that holds them (oracle.json)."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Callable

import numpy as np
from tensordict.nn import TensorDictModule

from uam_torchrl.config import EvalConfig
from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.oracle.instance import instance_of, relaxations
from uam_torchrl.oracle.model import build_network, reachability_bound, solve_bound, solve_plan
from uam_torchrl.oracle.plan import EpisodePlan, aircraft_schedules, plan_policy

ORACLE_JSON = "oracle.json"
# How the bound is computed: the LP of the network (the default), or the timing of each passenger
# alone (reachability_bound: looser, for models too large to solve).
BOUND_MODELS = ("lp", "reachability")
# A plan below this share of the bound is searched for again, with twice the time: HiGHS's heuristics
# sometimes stall on a poor incumbent (29 of 97 in one episode of the paper's setting, in 20 s).
RETRY_BELOW = 0.9
REACHABILITY_RELAXES = [
    "bound = reachability: seats, the fleet's size and batteries are unlimited; a passenger counts if an aircraft "
    "could stand on its origin within its window early enough to reach its destination by the end."
]


@dataclasses.dataclass
class EpisodeOracle:
    """One episode's bound and (with a plan) its integer solution and schedules."""

    episode: int
    arrivals: int
    upper_bound: float
    bound_status: str
    bound_seconds: float
    plan_model: float | None = None  # deliveries the integer solution's model counts
    plan_dual_bound: float | None = None
    plan_status: str | None = None
    plan_seconds: float | None = None
    plan: EpisodePlan | None = None

    def record(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "plan"}


def solve_episodes(
    env_config: EnvConfig,
    eval_config: EvalConfig,
    *,
    plan: bool = True,
    time_limit_s: float = 20.0,
    plan_stops: bool = False,
    retry: bool = True,
    bound_model: str = "lp",
    threads: int = 1,
    first: int | None = None,
    progress: Callable[[EpisodeOracle], None] | None = None,
) -> list[EpisodeOracle]:
    """The bound (and the plan) of every evaluation episode (or of its ``first`` ones: the same
    episodes, which a shorter evaluation would not be), in episode order. ``retry``: search once more,
    for twice ``time_limit_s``, for a plan below RETRY_BELOW of the bound."""
    from uam_torchrl.episodes import evaluation_passengers

    check_bound_model(bound_model, plan)
    env = UAMEnv(env_config, num_envs=1)
    results = []
    for episode in evaluation_passengers(env_config, eval_config)[:first]:
        instance = instance_of(
            env, episode.start_pads, episode.origin, episode.destination, episode.arrival_step, episode.deadline_step
        )
        if bound_model == "reachability":
            started = time.perf_counter()
            value = reachability_bound(instance)
            result = EpisodeOracle(episode.episode, len(episode.origin), value, "exact", time.perf_counter() - started)
        else:
            result = _solved(instance, env, episode, plan, plan_stops, retry, time_limit_s, threads)
        results.append(result)
        if progress is not None:
            progress(result)
    return results


def check_bound_model(bound_model: str, plan: bool) -> None:
    """Refuse an unknown bound model, or a plan without the LP it starts from."""
    if bound_model not in BOUND_MODELS:
        raise ValueError(f"bound = {bound_model!r} is not allowed; expected one of {BOUND_MODELS}")
    if plan and bound_model != "lp":
        raise ValueError(f"bound = {bound_model!r} is not allowed with plan=true: the plan starts from the LP")


def _solved(instance, env, episode, plan, plan_stops, retry, time_limit_s, threads) -> EpisodeOracle:
    """One episode's LP bound and, with ``plan``, its integer plan and schedules."""
    network = build_network(instance)
    bound = solve_bound(network, threads=threads)
    if not np.isfinite(bound.objective):
        raise RuntimeError(f"episode {episode.episode}: the bound's LP ended '{bound.status}' with no solution")
    result = EpisodeOracle(
        episode=episode.episode,
        arrivals=len(episode.origin),
        upper_bound=bound.objective,
        bound_status=bound.status,
        bound_seconds=bound.seconds,
    )
    if not plan:
        return result
    plan_network = build_network(instance, stops=plan_stops, energy="fleet")
    solution = solve_plan(plan_network, start=bound, time_limit_s=time_limit_s, threads=threads)
    if retry and not solution.objective >= RETRY_BELOW * bound.objective:  # heuristics stalled: once more
        second = solve_plan(plan_network, start=bound, time_limit_s=2 * time_limit_s, threads=threads)
        if second.objective > solution.objective or not np.isfinite(solution.objective):
            solution = dataclasses.replace(second, seconds=solution.seconds + second.seconds)
    result.plan_status, result.plan_seconds = solution.status, solution.seconds
    schedules = [[] for _ in range(env.num_agents)]  # no integer solution in time: it stands still
    if solution.flight_counts is not None:
        result.plan_model, result.plan_dual_bound = solution.objective, solution.dual_bound
        schedules = aircraft_schedules(
            instance, plan_network.flights, solution.flight_counts, solution.wait_counts, episode.start_pads, env
        )
    result.plan = EpisodePlan(tuple(int(p) for p in episode.start_pads), schedules)
    return result


def replay_plans(env_config: EnvConfig, eval_config: EvalConfig, results: list[EpisodeOracle]) -> np.ndarray:
    """What each episode's plan delivers in the simulator, flown as the evaluation plays episodes."""
    from uam_torchrl.evaluate import run_episodes

    eval_config = dataclasses.replace(eval_config, video=False, exploration="deterministic")
    num_envs = min(eval_config.num_envs, eval_config.episodes)
    env = UAMEnv(env_config, num_envs=1)
    policy = plan_policy(env, [r.plan for r in results], num_envs)
    raw = run_episodes(policy, env_config, eval_config)
    return raw["services"].sum(-1).numpy()[: len(results)]


def oracle_record(
    env_config: EnvConfig, eval_config: EvalConfig, results, plan_services, *, command: str, bound_model: str = "lp"
) -> dict:
    """oracle.json's contents."""
    env = UAMEnv(env_config, num_envs=1)
    episodes = [r.record() for r in results]
    if plan_services is not None:
        for record, served in zip(episodes, plan_services):
            record["plan_services"] = float(served)
    bounds = np.array([r.upper_bound for r in results])
    summary = {
        "episodes_solved": len(results),
        "arrivals_mean": float(np.mean([r.arrivals for r in results])),
        "upper_bound_mean": float(bounds.mean()),
        "bound_seconds_total": float(sum(r.bound_seconds for r in results)),
    }
    if plan_services is not None:
        served = np.asarray(plan_services, dtype=float)
        summary.update(
            plan_services_mean=float(served.mean()),
            plan_model_mean=float(np.mean([r.plan_model or 0.0 for r in results])),
            plan_share_of_bound=float(np.mean(served / np.where(bounds > 0, bounds, np.nan))),
            plan_seconds_total=float(sum(r.plan_seconds or 0.0 for r in results)),
        )
    return {
        "command": command,
        "env": dataclasses.asdict(env_config),
        "eval": {"seed": eval_config.seed, "episodes": eval_config.episodes, "num_envs": eval_config.num_envs},
        "bound_model": bound_model,
        "relaxations": relaxations(env) + (REACHABILITY_RELAXES if bound_model == "reachability" else []),
        "summary": summary,
        "episodes": episodes,
    }


def write_oracle(out: str | Path, record: dict) -> Path:
    from uam_torchrl.rundir import write_json_atomic

    path = Path(out) / ORACLE_JSON
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, record)
    return path


def oracle_plan_actor(actor, env: UAMEnv) -> TensorDictModule:
    """The actor ``oracle_plan``'s builder: the plans of the evaluation ``actor.eval_*`` names, made
    on first use."""
    eval_config = EvalConfig(
        episodes=actor.eval_episodes, seed=actor.eval_seed, num_envs=actor.eval_num_envs, video=False
    )
    config = env.config

    def plans() -> list[EpisodePlan]:
        return [r.plan for r in solve_episodes(config, eval_config, time_limit_s=actor.time_limit_s)]

    return plan_policy(env, plans, min(eval_config.num_envs, eval_config.episodes))
