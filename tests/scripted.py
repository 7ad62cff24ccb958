"""Drive a one-environment UAMEnv with explicit per-agent actions (test helper)."""

from __future__ import annotations

import torch
from torchrl.envs.utils import step_mdp

from uam_torchrl.env import UAMEnv


def act(env: UAMEnv, td, actions, *, check_valid: bool = True):
    """One step of env 0 with ``actions`` (one per agent); returns the next root tensordict.

    The full transition is kept as ``act.last`` (with "next"), for reading rewards.
    """
    action = torch.as_tensor([int(a) for a in actions], dtype=torch.long).expand(env.num_envs, -1).clone()
    if check_valid:
        mask = td["agents", "action_mask"]
        valid = mask.gather(-1, action[..., None]).squeeze(-1)
        assert bool(valid.all()), f"scripted action {actions} is masked: {mask[0].int().tolist()}"
    td = td.clone()
    td["agents", "action"] = action
    out = env.step(td)
    act.last = out
    return step_mdp(out, keep_other=True, exclude_action=False)


def reward(env_index: int = 0):
    return act.last["next", "agents", "reward"][env_index, :, 0]
