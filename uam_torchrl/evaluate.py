"""Inference episodes with fixed evaluation seeds, and the metrics.json they produce.

    python -m uam_torchrl.evaluate checkpoint=<run dir or .pt> [eval.episodes=100] [eval.seed=2023] [out=<dir>]

Evaluation runs the policy deterministically (the most likely valid action; Monte Carlo stays
uniformly random) on its own environment seeded with ``eval.seed``, apart from training's RNG.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf
from torchrl.envs.utils import ExplorationType, set_exploration_type

from uam_torchrl.checkpoint import atomic_write, load_checkpoint
from uam_torchrl.config import EvalConfig, RunConfig, to_run_config
from uam_torchrl.env import EnvConfig, UAMEnv

PER_AGENT = ("services", "landings", "vertiport_types", "energy_used_kwh", "separation_losses", "collisions", "lost")
PER_EPISODE = ("passengers_arrived", "passengers_served", "passengers_lost")


@torch.no_grad()
def run_episodes(policy, env_config: EnvConfig, eval_config: EvalConfig, device: str = "cpu") -> dict[str, torch.Tensor]:
    """Raw per-episode values: (episodes, J) per agent, (episodes,) per episode."""
    num_envs = min(eval_config.num_envs, eval_config.episodes)
    env = UAMEnv(env_config, num_envs=num_envs, device=device, seed=eval_config.seed)
    rounds = math.ceil(eval_config.episodes / num_envs)
    chunks: dict[str, list[torch.Tensor]] = {}
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(rounds):
            rollout = env.rollout(env.num_steps, policy=policy, break_when_any_done=False)
            last = rollout["next"][:, -1]
            values = {name: last["agents", "info", name] for name in PER_AGENT}
            values["reward"] = rollout["next", "agents", "reward"].sum(1)[..., 0]
            values["min_energy_kwh"] = rollout["next", "agents", "info", "energy_kwh"].amin(1)
            values.update({name: last["info", name] for name in PER_EPISODE})
            for name, value in values.items():
                chunks.setdefault(name, []).append(value.cpu())
    return {name: torch.cat(parts)[: eval_config.episodes] for name, parts in chunks.items()}


def summarize(raw: dict[str, torch.Tensor], *, algo: str, obs: str, seed: int) -> dict:
    services_total = raw["services"].sum(-1)
    per_agent_mean = {name: raw[name].mean(0) for name in ("services", "landings", "vertiport_types", "reward")}
    served_share = raw["passengers_served"] / raw["passengers_arrived"].clamp_min(1)
    return {
        "algo": algo,
        "obs": obs,
        "seed": seed,
        "episodes": int(services_total.numel()),
        "services_per_episode": services_total.mean().item(),
        "services_per_episode_std": services_total.std(unbiased=False).item(),
        "reward_per_episode": raw["reward"].mean().item(),  # per agent, summed over the episode
        "reward_per_episode_std": raw["reward"].mean(-1).std(unbiased=False).item(),
        "landings_per_agent": raw["landings"].mean().item(),
        "vertiport_types_per_agent": raw["vertiport_types"].mean().item(),
        "services_per_agent": raw["services"].mean().item(),
        "aircraft_lost_per_episode": raw["lost"].sum(-1).mean().item(),
        "collisions_per_episode": raw["collisions"].sum(-1).mean().item(),
        "share_of_demand_served": served_share.mean().item(),
        "per_agent": {name: value.tolist() for name, value in per_agent_mean.items()},
        # Fairness (paper Table IV): the variance across agents of the per-agent means.
        "per_agent_variance": {name: value.var(unbiased=False).item() for name, value in per_agent_mean.items()},
        "per_agent_std_over_episodes": {name: raw[name].std(0, unbiased=False).tolist()
                                        for name in ("services", "landings", "vertiport_types")},
    }


def write_json_atomic(path: str | Path, data: dict) -> None:
    text = json.dumps(data, indent=2) + "\n"
    atomic_write(path, lambda f: f.write(text.encode()))


def write_episodes_csv(path: str | Path, raw: dict[str, torch.Tensor]) -> None:
    """One row per (episode, agent): every raw value, so any statistic can be recomputed later."""
    agent_names = [n for n in raw if raw[n].ndim == 2]
    episode_names = [n for n in raw if raw[n].ndim == 1]
    episodes, agents = raw[agent_names[0]].shape
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["episode", "agent", *agent_names, *episode_names])
        for e in range(episodes):
            for j in range(agents):
                writer.writerow([e, j, *(raw[n][e, j].item() for n in agent_names),
                                 *(raw[n][e].item() for n in episode_names)])


def evaluate_to(directory: str | Path, policy, run: RunConfig) -> dict:
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    raw = run_episodes(policy, run.env, run.eval, run.device)
    metrics = summarize(raw, algo=run.algo.name, obs=run.env.obs_mode, seed=run.seed)
    write_episodes_csv(directory / "eval_episodes.csv", raw)
    write_json_atomic(directory / "metrics.json", metrics)
    return metrics


def main(argv: list[str]) -> None:
    from uam_torchrl.algorithms import build_algorithm

    overrides = OmegaConf.from_dotlist(argv)
    if "checkpoint" not in overrides:
        raise SystemExit("usage: python -m uam_torchrl.evaluate checkpoint=<run dir or .pt file> "
                         "[eval.episodes=N] [eval.seed=S] [out=<dir>]")
    checkpoint_path = Path(str(overrides.pop("checkpoint")))
    out = overrides.pop("out", None)
    state = load_checkpoint(checkpoint_path)
    config = OmegaConf.merge(OmegaConf.create(state["config"]), overrides)
    run = to_run_config(config)
    env = UAMEnv(run.env, num_envs=1, device=run.device, seed=run.eval.seed)
    algo = build_algorithm(run.algo, env)
    algo.load_state_dict(state["algo"])
    run_dir = checkpoint_path if checkpoint_path.is_dir() else checkpoint_path.parent
    if run_dir.name == "checkpoints":
        run_dir = run_dir.parent
    target = Path(out) if out is not None else (
        run_dir / "evaluations" / f"iter{state['iteration']:06d}_seed{run.eval.seed}_episodes{run.eval.episodes}")
    if (target / "metrics.json").exists():
        raise SystemExit(f"{target / 'metrics.json'} exists already; choose another out=<dir> (results are never overwritten)")
    metrics = evaluate_to(target, algo.policy, run)
    print(json.dumps({k: metrics[k] for k in ("algo", "obs", "episodes", "services_per_episode",
                                               "reward_per_episode")}, indent=2))
    print(f"wrote {target / 'metrics.json'}")


if __name__ == "__main__":
    main(sys.argv[1:])
