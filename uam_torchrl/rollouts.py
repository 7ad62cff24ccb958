"""The evaluation's episodes, played: one module below ``evaluate`` (the metrics and files) and
``render`` (the videos), which both replay them; it imports neither."""

from __future__ import annotations

import math

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from uam_torchrl.config import EvalConfig
from uam_torchrl.env import EnvConfig, UAMEnv


@torch.no_grad()
def evaluation_rollouts(
    policy,
    env_config: EnvConfig,
    eval_config: EvalConfig,
    device: str = "cpu",
    *,
    record_passengers: bool = False,
):
    """Yield (env, rollout) per round: ``eval_config.num_envs`` episodes at a time (at most
    ``episodes``) on one env seeded with ``eval_config.seed``; the rollouts have shape (num_envs, T).
    Episode k is environment k % num_envs of round k // num_envs. ``record_passengers``: the env
    keeps a passenger ledger (``env.ledger.episodes()``: the round's episodes, read before the next
    round), which draws nothing: the episodes are the same either way."""
    from uam_torchrl.memory import check_evaluation_fits, env_step_bytes

    num_envs = min(eval_config.num_envs, eval_config.episodes)
    env = UAMEnv(
        env_config, num_envs=num_envs, device=device, seed=eval_config.seed, record_passengers=record_passengers
    )
    check_evaluation_fits(env_step_bytes(env), env.num_steps, eval_config, device)  # before the rollout
    with set_exploration_type(ExplorationType[eval_config.exploration.upper()]):
        for _ in range(math.ceil(eval_config.episodes / num_envs)):
            yield env, env.rollout(env.num_steps, policy=policy, break_when_any_done=False)
