"""The memory an evaluation or a training batch will take, estimated from the env's specs before
anything large is built, so that a fleet that does not fit is refused in one line with the number
that does (not killed by the system after hours of training).

What is counted, per environment-step of a rollout (``env_step_bytes``): every observation leaf
twice (the step and its ``next``), the action, the reward and the done flags (twice), and the
policy's outputs (its logits and log-probability, or DQN's action values and the chosen one). At
10 aircraft that is 7 602 bytes, exactly what a rollout of commnet_ctde holds
(tests/test_memory.py checks the estimate against a real rollout's ``bytes()``). A rollout of
``num_envs`` environments holds ``num_envs × T`` of them, twice at its peak: TorchRL keeps the steps
while it stacks them. A training batch is the same for the collector's frames, and a replay memory
holds ``trainer.replay_size`` transitions from its first write (LazyTensorStorage allocates them).
"""

from __future__ import annotations

import math
from pathlib import Path

import torch

from uam_torchrl.env.actions import NUM_ACTIONS

# Logits and log-probability (actor-critics), or action values and the chosen value (DQN), per agent.
POLICY_OUTPUT_FLOATS = NUM_ACTIONS + 1
# TorchRL's rollout and collector hold a batch's steps while they stack them into one tensordict.
ROLLOUT_PEAK = 2
# The share of the free memory a batch may plan on: the process, the networks and the files it
# writes need the rest.
USABLE_SHARE = 0.8
MEMINFO = Path("/proc/meminfo")


def spec_bytes(spec) -> int:
    """Bytes one environment's tensors of ``spec`` hold (its leaves' sizes times their element sizes)."""
    return sum(
        leaf.shape.numel() * torch.empty((), dtype=leaf.dtype).element_size()
        for _, leaf in spec.items(include_nested=True, leaves_only=True)
    )


def env_step_bytes(env) -> int:
    """Bytes one environment-step of a rollout of ``env`` holds (for one environment of its batch):
    see the module's docstring. ``env`` may have any batch size: its specs are divided by it."""
    envs = max(1, env.batch_size.numel())
    observed = spec_bytes(env.full_observation_spec) + spec_bytes(env.full_done_spec)
    acted = spec_bytes(env.full_action_spec) + spec_bytes(env.full_reward_spec)
    policy = env.num_agents * POLICY_OUTPUT_FLOATS * 4
    return (2 * observed + acted) // envs + policy


def available_bytes(device: str | torch.device = "cpu") -> int | None:
    """The memory free for a batch on ``device``: the GPU's free memory on CUDA, the system's
    MemAvailable on a Linux CPU; None where it cannot be read (then nothing is refused)."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.mem_get_info(device)[0]
    if device.type == "cpu" and MEMINFO.is_file():
        for line in MEMINFO.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    return None


def _gb(count: float) -> str:
    return f"{count / 1e9:.1f} GB"


def check_evaluation_fits(step_bytes: int, num_steps: int, eval_config, device, *, free: int | None = None) -> None:
    """Refuse an evaluation whose rounds (``eval.num_envs`` episodes at a time) would not fit in the
    free memory, naming the ``eval.num_envs`` that does. Fewer envs per round draw other episodes
    (an env's draws follow its batch), so the evaluation is refused rather than split silently."""
    free = available_bytes(device) if free is None else free
    if free is None:
        return
    num_envs = min(eval_config.num_envs, eval_config.episodes)
    per_env = ROLLOUT_PEAK * num_steps * step_bytes
    budget = USABLE_SHARE * free
    if num_envs * per_env <= budget:
        return
    fitting = math.floor(budget / per_env)
    advice = f"eval.num_envs={fitting} fits" if fitting >= 1 else "not even one episode at a time fits: fewer aircraft"
    raise ValueError(
        f"eval.num_envs = {eval_config.num_envs} is not allowed here: a round of {num_envs} episodes would take "
        f"about {_gb(num_envs * per_env)} ({num_steps} steps × {step_bytes / 1e6:.2f} MB per episode-step, twice "
        f"while stacked), more than {USABLE_SHARE:.0%} of the {_gb(free)} free on {device}; {advice}"
    )


def check_training_fits(step_bytes: int, num_steps: int, run, *, free: int | None = None) -> None:
    """Refuse a training whose collected batch (``train.num_envs`` episodes per seed) and replay
    memory (``trainer.replay_size`` transitions, where it has one) would not fit in the free memory,
    naming what does."""
    free = available_bytes(run.device) if free is None else free
    if free is None or run.train.episodes == 0:
        return
    seeds = len(run.seeds) if run.seeds else 1
    trainer = run.trainer
    # TD actor-critics replay unless trainer.replay = false; DQN always does; PPO has no replay.
    replay_slots = getattr(trainer, "replay_size", 0) if getattr(trainer, "replay", True) else 0
    batch = ROLLOUT_PEAK * run.train.num_envs * seeds * num_steps * step_bytes
    replay = seeds * replay_slots * step_bytes
    budget = USABLE_SHARE * free
    if batch + replay <= budget:
        return
    per_env = ROLLOUT_PEAK * seeds * num_steps * step_bytes
    fitting_envs = math.floor((budget - replay) / per_env) if budget > replay else 0
    advice = [f"train.num_envs={fitting_envs}"] if fitting_envs >= 1 else []
    if replay:
        fitting_replay = math.floor((budget - per_env * run.train.num_envs) / (seeds * step_bytes))
        if fitting_replay >= 1:
            advice.append(f"trainer.replay_size={fitting_replay}")
    advice_text = (" or ".join(advice) + " fits") if advice else "fewer aircraft or fewer seeds together"
    raise ValueError(
        f"train.num_envs = {run.train.num_envs} is not allowed here: a training batch of "
        f"{run.train.num_envs * seeds} episodes{f' and a replay of {replay_slots} transitions' if replay else ''} "
        f"would take about {_gb(batch + replay)} ({step_bytes / 1e6:.2f} MB per episode-step), more than "
        f"{USABLE_SHARE:.0%} of the {_gb(free)} free on {run.device}; {advice_text}"
    )
