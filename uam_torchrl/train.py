"""The training loop: collect whole episodes with TorchRL's Collector, update, log, checkpoint.

Each iteration collects one episode in each of ``train.num_envs`` environments (frames_per_batch =
num_envs × T), so iterations end on episode boundaries and a resumed run starts fresh episodes.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf
from torchrl.collectors import Collector
from tqdm import tqdm

from uam_torchrl.algorithms import Algorithm, build_algorithm
from uam_torchrl.checkpoint import (
    best_window_iteration,
    drop_resume_only,
    load_checkpoint,
    save_checkpoint,
    window_ends,
)
from uam_torchrl.config import RunConfig
from uam_torchrl.env import UAMEnv
from uam_torchrl.evaluate import evaluate_to, run_episodes
from uam_torchrl.loggers import CSVLog, RunLogger
from uam_torchrl.metrics import episode_values, training_row
from uam_torchrl.rundir import CHECKPOINTS, TRAIN_LOG, is_finished, iteration_file, remove_interrupted_writes


def _checkpoint_state(run: RunConfig, algo: Algorithm, env: UAMEnv, iteration: int, episodes: int) -> dict:
    return {
        "config": OmegaConf.to_container(OmegaConf.structured(run)),
        "algo": algo.state_dict(),
        "iteration": iteration,
        "episodes": episodes,
        "env_frames": episodes * env.num_steps,
        "updates": algo.updates,
        # The env generator as it was before the reset that ended the last batch: the next collector
        # resets again, and must draw the same fresh episodes as the uninterrupted run did.
        "rng": {"torch": torch.get_rng_state(), "env": env.rng_state_before_last_reset},
    }


def train(run: RunConfig, run_dir: str | Path, *, resume: bool = False, checkpoint: dict | None = None) -> dict:
    """Train, checkpoint and evaluate into ``run_dir``; returns the evaluation metrics. With
    ``resume``, continue from ``checkpoint`` (the caller loaded it already), else from the newest
    checkpoint that loads, else from the start."""
    run.validate_training()
    run_dir = Path(run_dir)
    # Adam's second moments of rarely-active inputs decay into subnormal floats, which x86 CPUs
    # compute up to 100x slower: flushed, Algorithm 1's 55 000 steps take ~30 % less time
    # (~90 % less for Adam over IAC's ten critics). Values below 1e-38 become 0; nothing else changes.
    torch.set_flush_denormal(True)
    torch.manual_seed(run.seed)
    env = UAMEnv(run.env, num_envs=run.train.num_envs, device=run.device, seed=run.seed)
    algo = build_algorithm(run, env)
    start_iteration, episodes_done = 0, 0
    state = None
    if resume:
        remove_interrupted_writes(run_dir / CHECKPOINTS)
        try:
            state = checkpoint if checkpoint is not None else load_checkpoint(run_dir)
        except FileNotFoundError:  # killed before its first checkpoint: from the start
            state = None
    if state is not None:
        algo.load_state_dict(state["algo"])
        algo.load_replay_state_dict(state.get("replay"))
        start_iteration, episodes_done = state["iteration"], state["episodes"]
        algo.updates = state.get("updates", 0)
        torch.set_rng_state(state["rng"]["torch"])
        env.set_rng_state(state["rng"]["env"])

    iterations = math.ceil(run.train.episodes / run.train.num_envs) if algo.trainable else 0
    remaining = max(0, iterations - start_iteration)
    if resume and not remaining and is_finished(run_dir):
        raise ValueError(
            f"{run_dir} is a finished run ({start_iteration} of {iterations} iterations, metrics.json "
            "written): nothing to resume"
        )
    # Resumed: what was logged after the checkpoint is logged again by the resumed iterations.
    logger = RunLogger(
        run_dir,
        run.logger,
        experiment_name=run_dir.name,
        hparams=OmegaConf.to_container(OmegaConf.structured(run)),
        resumed_at=start_iteration if resume else None,
    )
    try:
        if remaining:
            episodes_done = _iterate(run, env, algo, logger, state, run_dir, start_iteration, iterations, episodes_done)
        if not algo.trainable or not remaining:
            save_checkpoint(
                run_dir / CHECKPOINTS,
                _checkpoint_state(run, algo, env, start_iteration, episodes_done),
                start_iteration,
            )
        last = iterations if remaining else start_iteration
        extra = keep_best(run, algo, run_dir, last) if run.train.keep_best and algo.trainable else None
        metrics = evaluate_to(run_dir, algo.policy, run, extra=extra)
        logger.log_evaluation(last, metrics)
    finally:
        logger.close()
    drop_resume_only(run_dir / CHECKPOINTS, last)
    return metrics


def _iterate(
    run: RunConfig,
    env: UAMEnv,
    algo: Algorithm,
    logger: RunLogger,
    state: dict | None,
    run_dir: Path,
    start_iteration: int,
    iterations: int,
    episodes_done: int,
) -> int:
    """Collect and update from ``start_iteration`` + 1 to ``iterations``, logging and checkpointing
    each; returns the episodes done."""
    remaining = iterations - start_iteration
    frames_per_batch = run.train.num_envs * env.num_steps
    collector = Collector(
        env,
        algo.policy,
        frames_per_batch=frames_per_batch,
        total_frames=remaining * frames_per_batch,
        device=run.device,
        auto_register_policy_transforms=False,
    )
    if state is not None:  # again: building the collector runs the policy once (DQN draws ε-greedy there)
        torch.set_rng_state(state["rng"]["torch"])
    progress = tqdm(
        total=iterations,
        initial=start_iteration,
        desc=f"{run.algo.name} ({run.env.obs_mode})",
        unit="iter",
        dynamic_ncols=True,
    )
    started = time.perf_counter()
    for iteration, batch in enumerate(collector, start=start_iteration + 1):
        if not batch["next", "done"][:, -1].all():
            raise RuntimeError("a collected batch does not end on episode boundaries")
        collected = time.perf_counter()
        episode_means = training_row(episode_values(batch, run.env.battery.capacity_kwh))
        row = {"iteration": iteration, **episode_means, **algo.update(batch)}
        collector.update_policy_weights_()
        episodes_done += run.train.num_envs
        now = time.perf_counter()
        agent_frames = batch.numel() * env.num_agents
        row.update(
            episodes=episodes_done,
            env_frames=episodes_done * env.num_steps,
            updates=algo.updates,
            agent_frames_per_s=agent_frames / (now - started),
            collect_s=collected - started,
            update_s=now - collected,
        )
        logger.log(iteration, row)
        progress.update(1)
        progress.set_postfix(
            reward=f"{row['episode_reward']:.1f}",
            services=f"{row['services']:.1f}",
            fps=f"{row['agent_frames_per_s']:.0f}",
        )
        if iteration % run.train.checkpoint_every == 0 or iteration == iterations:
            save_checkpoint(
                run_dir / CHECKPOINTS,
                _checkpoint_state(run, algo, env, iteration, episodes_done),
                iteration,
                latest_only={"replay": algo.replay_state_dict()},
            )
        started = time.perf_counter()
    progress.close()
    collector.shutdown()
    return episodes_done


def keep_best(run: RunConfig, algo: Algorithm, run_dir: Path, last: int) -> dict:
    """Load into ``algo`` the checkpoint ``train.keep_best`` chooses (by ``train.keep_best_by``) among
    the run's checkpoints at keep_best, 2·keep_best, … of train_log.csv's iterations (which a resumed
    run continues), ``last`` when there is none; returns the fields that say which for metrics.json."""
    services = [float(row["services"]) for row in CSVLog(run_dir / TRAIN_LOG).read()]  # [] if nothing ran
    window, directory = run.train.keep_best, run_dir / CHECKPOINTS
    chosen = {"keep_best": window, "keep_best_by": run.train.keep_best_by}
    loaded = last  # the iteration whose weights algo holds
    if run.train.keep_best_by == "validation":
        scores = {}
        for loaded in window_ends(len(services), window, directory):
            algo.load_state_dict(load_checkpoint(iteration_file(directory, loaded))["algo"])
            scores[loaded] = validation_services(algo.policy, run)
        best = max(scores, key=scores.get) if scores else None  # the first on a tie
        chosen.update(
            validation_seed=run.train.validation_seed,
            validation_services={str(k): value for k, value in scores.items()},
        )
    else:
        best = best_window_iteration(services, window, directory)
    if best is None:  # fewer iterations than one window: the last iterate
        best = last
    if best != loaded:
        algo.load_state_dict(load_checkpoint(iteration_file(directory, best))["algo"])
    return {"evaluated_iteration": best, **chosen}


def validation_services(policy, run: RunConfig) -> float:
    """Services per episode of ``policy`` on the validation episodes: ``run.eval``'s episodes and
    exploration on ``train.validation_seed`` (``train.validation_episodes`` of them when given)."""
    episodes = run.train.validation_episodes or run.eval.episodes
    validation = dataclasses.replace(
        run.eval, seed=run.train.validation_seed, episodes=episodes, num_envs=min(run.eval.num_envs, episodes)
    )
    return run_episodes(policy, run.env, validation, run.device)["services"].sum(-1).mean().item()
