"""Inference episodes with fixed evaluation seeds, and the files they produce.

    python -m uam_torchrl.evaluate checkpoint=<run dir or .pt> [eval.episodes=100] [eval.seed=2023] [out=<dir>]

Evaluation runs the policy deterministically (the most likely valid action; Monte Carlo stays
uniformly random) on its own environment seeded with ``eval.seed``, apart from training's RNG.
It writes, next to each other:

- ``metrics.json``: the summary the report reads (in total and per agent on average; fairness);
- ``eval_agents.csv``: its per-agent arrays, one row per agent (``uam_torchrl.eval_agents``:
  per-agent means and spreads over the episodes, battery energy over time);
- ``eval_episodes.csv``: one row per (episode, agent) with every per-episode raw value;
- ``eval_steps.csv.gz``: one row per (episode, step, agent): position, altitude, battery energy and
  action, so trajectories and energy over time can be redrawn without rerunning;
- ``eval_passengers.csv.gz``: one row per (episode, passenger), every passenger the episode drew in
  id order (``uam_torchrl.env.ledger``): origin, destination, arrival and deadline steps, when and
  into which aircraft it boarded, when it was delivered or lost, and its outcome;
- ``eval_episode0.gif`` (``eval.video=true``, the default): episode 0 drawn step by step
  (``uam_torchrl.render``), the video the dashboard shows.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import torch
from hydra.errors import HydraException
from omegaconf.errors import OmegaConfBaseException

from uam_torchrl.checkpoint import CheckpointError, load_checkpoint
from uam_torchrl.config import EvalConfig, RunConfig
from uam_torchrl.env import EnvConfig
from uam_torchrl.env.ledger import COLUMNS as PASSENGER_COLUMNS
from uam_torchrl.eval_agents import split_per_agent, write_agents_csv
from uam_torchrl.memory import check_evaluation_fits, env_step_bytes
from uam_torchrl.metrics import episode_values
from uam_torchrl.policy import LoadedPolicy, built_policy, checked_run_config
from uam_torchrl.rollouts import evaluation_rollouts
from uam_torchrl.rundir import (
    AGENTS_CSV,
    EPISODES_CSV,
    EVALUATIONS,
    METRICS,
    PASSENGERS_CSV,
    STEPS_CSV,
    VIDEO_GIF,
    is_finished,
    run_of,
    write_json_atomic,
    write_rows_atomic,
)

PER_STEP = ("x_m", "y_m", "altitude_m", "energy_kwh", "action")
# Fairness (paper Table ④) in the paper's counting, where the start pad is one landing and one type:
# the variance of landings does not change with that +1, but the variance of types and every Jain
# index do.
FAIRNESS = ("services", "landings_incl_start", "vertiport_types_incl_start")
# The same two quantities counted from the first take-off on (the start pad not counted); their
# variances stay in metrics.json under the names earlier runs used.
COUNTED_AFTER_START = ("landings", "vertiport_types")


@torch.no_grad()
def run_episodes(
    policy,
    env_config: EnvConfig,
    eval_config: EvalConfig,
    device: str = "cpu",
    record=None,
    *,
    record_passengers: bool = False,
) -> dict[str, torch.Tensor]:
    """Raw values: (episodes, J) per agent, (episodes,) per episode, (episodes, T + 1, J) per step.

    Step 0 of the per-step values is the state after reset; its action is -1 (none taken yet).
    ``record(round_index, env, rollout)``, if given, sees each round's rollout; with
    ``record_passengers`` the env keeps its passenger ledger (``env.ledger``), for ``record`` to read.
    """
    chunks: dict[str, list[torch.Tensor]] = {}
    rounds = evaluation_rollouts(policy, env_config, eval_config, device, record_passengers=record_passengers)
    for round_index, (env, rollout) in enumerate(rounds):
        if record is not None:
            record(round_index, env, rollout)
        values = episode_values(rollout, env_config.battery.capacity_kwh, env_config.dt_s)
        position_m = torch.cat(
            [rollout["agents", "info", "position_m"][:, :1], rollout["next", "agents", "info", "position_m"]], 1
        )
        action = rollout["agents", "action"].float()
        values.update(
            x_m=position_m[..., 0],
            y_m=position_m[..., 1],
            altitude_m=position_m[..., 2],
            action=torch.cat([torch.full_like(action[:, :1], -1.0), action], 1),
        )
        if env.cities is not None:  # which city each episode flew: its generator seed
            values["city_seed"] = torch.tensor([float(env.cities.seeds[c]) for c in env.city.tolist()])
        for name, value in values.items():
            chunks.setdefault(name, []).append(value.cpu())
    return {name: torch.cat(parts)[: eval_config.episodes] for name, parts in chunks.items()}


def jain_index(values: torch.Tensor) -> float | None:
    """Jain's fairness index (Σx)² / (n Σx²) of all the values: 1 = all equal, 1/n = one takes all.

    Undefined (None) when every value is zero.
    """
    square_sum = values.pow(2).sum().item()
    if square_sum == 0:
        return None
    return values.sum().item() ** 2 / (values.numel() * square_sum)


def summarize(raw: dict[str, torch.Tensor], *, algo: str, obs: str, seed: int, label: str | None = None) -> dict:
    """The evaluation's summary: what metrics.json holds, with the per-agent arrays that
    ``evaluate_to`` writes to eval_agents.csv instead (``eval_agents.PER_AGENT_KEYS``)."""
    services_total = raw["services"].sum(-1)
    per_agent_mean = {
        name: raw[name].mean(0)
        for name in (
            "services",
            "landings",
            "vertiport_types",
            "landings_incl_start",
            "vertiport_types_incl_start",
            "reward",
            "min_soc",
            "energy_used_kwh",
            "separation_losses",
            "collisions",
            "lost",
        )
    }
    return {
        "algo": algo,
        "label": label or algo,
        "obs": obs,
        "seed": seed,
        "episodes": int(services_total.numel()),
        "services_per_episode": services_total.mean().item(),
        "services_per_episode_std": services_total.std(unbiased=False).item(),
        "reward_per_episode": raw["reward"].mean().item(),  # per agent, summed over the episode
        "reward_per_episode_std": raw["reward"].mean(-1).std(unbiased=False).item(),
        # Landings and types after the start only: an aircraft that never takes off scores 0 and 0.
        "landings_per_agent": raw["landings"].mean().item(),
        "vertiport_types_per_agent": raw["vertiport_types"].mean().item(),
        # The paper's counting (Table ③), the start pad included: the same aircraft scores 1 and 1.
        "landings_per_agent_incl_start": raw["landings_incl_start"].mean().item(),
        "vertiport_types_per_agent_incl_start": raw["vertiport_types_incl_start"].mean().item(),
        "services_per_agent": raw["services"].mean().item(),
        "energy_used_kwh_per_agent": raw["energy_used_kwh"].mean().item(),
        "min_soc": raw["min_soc"].amin(-1).mean().item(),  # the lowest agent's, averaged over episodes
        "separation_losses_per_episode": raw["separation_losses"].sum(-1).mean().item(),
        "collisions_per_episode": raw["collisions"].sum(-1).mean().item(),
        "aircraft_lost_per_episode": raw["lost"].sum(-1).mean().item(),
        # With an energy reserve (env.reserve; 0 without): diversions to the nearest pad, steps below it.
        "diversions_per_episode": raw["diversions"].sum(-1).mean().item(),
        "reserve_breaches_per_episode": raw["reserve_breaches"].sum(-1).mean().item(),
        # With vertiport capacity (0 without): refused landings, take-offs that waited for a FATO,
        # minutes waited for a charger, emergency landings beyond a pad's stands or FATOs.
        "landing_refusals_per_episode": raw["landing_refusals"].sum(-1).mean().item(),
        "fato_waits_per_episode": raw["fato_waits"].sum(-1).mean().item(),
        "charger_wait_min_per_episode": raw["charger_wait_min"].sum(-1).mean().item(),
        "emergency_landings_per_episode": raw["emergency_landings"].sum(-1).mean().item(),
        "per_vertiport": {
            name.split(".", 1)[1]: raw[name].mean(0).tolist() for name in raw if name.startswith("vertiport.")
        },
        "passengers_arrived_per_episode": raw["passengers_arrived"].mean().item(),
        "passengers_served_per_episode": raw["passengers_served"].mean().item(),
        "passengers_lost_per_episode": raw["passengers_lost"].mean().item(),
        "share_of_demand_served": raw["share_of_demand_served"].mean().item(),
        # The passengers' side, per episode then averaged over the episodes (metrics.waiting_times).
        "passengers_boarded_per_episode": raw["passengers_boarded"].mean().item(),
        "wait_mean_min": raw["wait_mean_min"].mean().item(),
        "wait_p95_min": raw["wait_p95_min"].mean().item(),
        "share_boarded_within_patience": raw["share_boarded_within_patience"].mean().item(),
        "per_agent": {name: value.tolist() for name, value in per_agent_mean.items()},
        # Fairness (paper Table ④): the variance across agents of the per-agent means, and Jain's index.
        "per_agent_variance": {
            name: per_agent_mean[name].var(unbiased=False).item()
            for name in FAIRNESS + COUNTED_AFTER_START + ("reward",)
        },
        "jain_index": {name: jain_index(per_agent_mean[name]) for name in FAIRNESS},
        "per_agent_std_over_episodes": {
            name: raw[name].std(0, unbiased=False).tolist() for name in FAIRNESS + COUNTED_AFTER_START
        },
        # Battery energy of every agent over the episode (paper Fig. 13), mean over episodes: [agent][step].
        "energy_kwh_over_time": raw["energy_kwh"].mean(0).T.tolist(),
    }


def write_episodes_csv(path: str | Path, raw: dict[str, torch.Tensor]) -> None:
    """One row per (episode, agent): every per-episode raw value, so any statistic can be recomputed."""
    agent_names = [n for n in raw if raw[n].ndim == 2 and not n.startswith("vertiport.")]
    episode_names = [n for n in raw if raw[n].ndim == 1]
    agent_values = torch.stack([raw[n] for n in agent_names], -1).tolist()  # (E, J, A)
    per_episode = torch.stack([raw[n] for n in episode_names], -1).tolist()  # (E, P)
    rows = (
        [e, j, *agent_values[e][j], *per_episode[e]]
        for e in range(len(agent_values))
        for j in range(len(agent_values[e]))
    )
    write_rows_atomic(Path(path), ["episode", "agent", *agent_names, *episode_names], rows)


def write_steps_csv(path: str | Path, raw: dict[str, torch.Tensor]) -> None:
    """One row per (episode, step, agent): where each aircraft was, its battery energy and its action."""
    values = torch.stack([raw[n] for n in PER_STEP], -1).tolist()  # (E, T + 1, J, S)
    rows = (
        [e, t, j, *(round(v, 3) for v in values[e][t][j])]
        for e in range(len(values))
        for t in range(len(values[e]))
        for j in range(len(values[e][t]))
    )
    write_rows_atomic(Path(path), ["episode", "step", "agent", *PER_STEP], rows, compress=True)


def write_passengers_csv(path: str | Path, episodes: list[dict]) -> None:
    """One row per (episode, passenger) of ``episodes`` (``PassengerLedger.episodes()``'s, in episode order)."""

    def rows():
        for e, episode in enumerate(episodes):
            columns = [episode[name].tolist() for name in PASSENGER_COLUMNS]
            for values in zip(*columns):
                yield [e, *values]

    write_rows_atomic(Path(path), ["episode", *PASSENGER_COLUMNS], rows(), compress=True)


def evaluate_to(directory: str | Path, policy, run: RunConfig, *, extra: dict | None = None) -> dict:
    """Evaluate ``policy`` as ``run.eval`` says into ``directory``; ``extra``: more fields for
    metrics.json. Returns the whole summary: metrics.json's fields and eval_agents.csv's arrays (what
    ``eval_agents.read_evaluation(directory)`` reads back)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    episode_0, passengers = {}, []

    def keep_episode_0_and_passengers(round_index, env, rollout):
        passengers.extend(env.ledger.episodes())  # this round's, before the next round's reset
        if round_index == 0 and run.eval.video:
            from uam_torchrl.render import episode_snapshots

            episode_0.update(env=env, snapshots=episode_snapshots(env, rollout, 0))

    raw = run_episodes(
        policy, run.env.evaluated(), run.eval, run.device, record=keep_episode_0_and_passengers, record_passengers=True
    )
    metrics = summarize(raw, algo=run.algo.name, obs=run.env.obs_mode, seed=run.seed, label=run.label)
    metrics["eval_exploration"] = run.eval.exploration
    metrics.update(extra or {})
    write_episodes_csv(directory / EPISODES_CSV, raw)
    write_steps_csv(directory / STEPS_CSV, raw)
    write_passengers_csv(directory / PASSENGERS_CSV, passengers[: run.eval.episodes])
    if episode_0:
        from uam_torchrl.render import render_episode

        render_episode(episode_0["env"], episode_0["snapshots"], directory / VIDEO_GIF)
    summary, per_agent = split_per_agent(metrics)
    write_agents_csv(directory / AGENTS_CSV, per_agent)
    write_json_atomic(directory / METRICS, summary)  # last: its presence marks a finished evaluation
    return metrics


def evaluation_dir(checkpoint_path: Path, state: dict, run: RunConfig) -> Path:
    """Where an evaluation of a checkpoint goes by default: <run dir>/evaluations/<what was evaluated>."""
    suffix = "" if run.eval.exploration == "deterministic" else f"_{run.eval.exploration}"
    saved_env = state["config"].get("env", {})
    trained_on = "cities" if saved_env.get("cities", {}).get("enabled") else saved_env.get("map_file")
    flown = "cities" if run.env.cities.enabled else run.env.map_file
    if flown != trained_on:  # another map than the training's: named, so evaluations on several never collide
        suffix += f"_{'cities' if flown == 'cities' else Path(flown).stem}"
    return (
        run_of(checkpoint_path)
        / EVALUATIONS
        / f"iter{state['iteration']:06d}_seed{run.eval.seed}_episodes{run.eval.episodes}{suffix}"
    )


def prepare_evaluation(
    checkpoint_path: str | Path, overrides: dict | list[str] | None = None, out: str | Path | None = None
) -> tuple[LoadedPolicy, Path]:
    """(the saved policy with the run config to evaluate it with, where the evaluation goes), or the
    refusal: an unreadable checkpoint, a bad override, a finished evaluation at ``out``."""
    state = load_checkpoint(checkpoint_path)
    run = checked_run_config(state, overrides, checkpoint_path)
    target = Path(out) if out is not None else evaluation_dir(Path(checkpoint_path), state, run)
    if is_finished(target):  # refused before anything is built or played
        raise FileExistsError(
            f"{target / METRICS} exists already; choose another out=<dir> (results are never overwritten)"
        )
    loaded = built_policy(run, state, checkpoint_path)
    check_evaluation_fits(env_step_bytes(loaded.env), loaded.env.num_steps, run.eval, run.device)
    return loaded, target


def evaluate_checkpoint(
    checkpoint_path: str | Path, overrides: dict | list[str] | None = None, out: str | Path | None = None
) -> tuple[dict, Path]:
    """Evaluate a saved policy into ``out`` (default ``evaluation_dir``); an existing evaluation
    there is never overwritten. ``overrides``: Hydra overrides of the run's config
    (["eval.episodes=100"], as on the command line), or a dict merged into it
    ({"eval": {"exploration": "random"}})."""
    return _evaluate_prepared(*prepare_evaluation(checkpoint_path, overrides, out))


def _evaluate_prepared(loaded: LoadedPolicy, target: Path) -> tuple[dict, Path]:
    return evaluate_to(target, loaded.policy, loaded.run), target


def main(argv: list[str]) -> None:
    from uam_torchrl.errors import refuse

    # checkpoint= and out= say what to evaluate and where; every other argument is a Hydra
    # override of the run's own config.
    own = {arg.split("=", 1)[0]: arg.split("=", 1)[1] for arg in argv if arg.startswith(("checkpoint=", "out="))}
    if "checkpoint" not in own:
        raise SystemExit(
            "usage: python -m uam_torchrl.evaluate checkpoint=<run dir or .pt file> "
            "[eval.episodes=N] [eval.seed=S] [eval.exploration=deterministic|random] [out=<dir>]"
        )
    overrides = [arg for arg in argv if not arg.startswith(("checkpoint=", "out="))]
    try:  # refusals are one line, exit 2 (HYDRA_FULL_ERROR=1: the traceback); a failure while evaluating is not caught
        prepared = prepare_evaluation(Path(own["checkpoint"]), overrides, own.get("out"))
    except (OSError, CheckpointError, ValueError, HydraException, OmegaConfBaseException) as error:
        refuse("python -m uam_torchrl.evaluate", error)
    metrics, target = _evaluate_prepared(*prepared)
    print(
        json.dumps(
            {k: metrics[k] for k in ("algo", "obs", "episodes", "services_per_episode", "reward_per_episode")}, indent=2
        )
    )
    print(f"wrote {target / METRICS}")


if __name__ == "__main__":
    main(sys.argv[1:])
