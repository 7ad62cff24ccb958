"""Simple vectorized test policies that exercise the whole simulator (test helpers)."""

from __future__ import annotations

import torch

from uam_torchrl.env import Action, UAMEnv


def toward_destination(env: UAMEnv, td) -> torch.Tensor:
    """Fly the first seated passenger home: take off when loaded, move closer, land at the target.

    Empty aircraft hold (and charge). Produces deliveries, so alighting and services are exercised.
    """
    mask = td["agents", "action_mask"]
    obs = td["agents", "observation"]
    seats = obs[..., env.obs_layout["seat_destination"]].unflatten(-1, (env.num_seats, env.num_vertiports))
    loaded = seats.sum((-1, -2)) > 0
    target = seats.sum(-2).argmax(-1)  # the destination most seated passengers share
    position = td["agents", "info", "position_m"][..., :2]
    goal = env.vertiport_xy[target]
    moves = slice(Action.EAST, Action.SOUTH_EAST + 1)
    after = position[..., None, :] + env.move_table[moves]
    distance = (after - goal[..., None, :]).norm(dim=-1) + 1e9 * ~mask[..., moves]
    action = torch.where(loaded & mask[..., moves].any(-1), distance.argmin(-1) + Action.EAST, Action.HOLD)
    at_goal = (position - goal).norm(dim=-1) <= env.config.landing_radius_m
    action = torch.where(loaded & at_goal & mask[..., Action.LAND], Action.LAND, action)
    return torch.where(loaded & mask[..., Action.TAKE_OFF], Action.TAKE_OFF, action)
