"""The primitive action set (paper Sec. IV-A-3): its moves and random valid actions. Routes over the
move lattice: uam_torchrl.env.routes."""

from __future__ import annotations

import math
from enum import IntEnum

import torch


class Action(IntEnum):
    HOLD = 0  # hover when airborne; stand (and charge) on a pad
    EAST = 1
    NORTH_EAST = 2
    NORTH = 3
    NORTH_WEST = 4
    WEST = 5
    SOUTH_WEST = 6
    SOUTH = 7
    SOUTH_EAST = 8
    TAKE_OFF = 9  # climb from a pad to cruise altitude
    LAND = 10  # descend onto the nearest pad within the landing radius


NUM_ACTIONS = len(Action)
MOVE_ACTIONS = tuple(Action(a) for a in range(Action.EAST, Action.SOUTH_EAST + 1))
_DIAGONAL = 1 / math.sqrt(2)
# Unit (east, north) vector of each horizontal move, in MOVE_ACTIONS order.
MOVE_DIRECTIONS = (
    (1.0, 0.0),
    (_DIAGONAL, _DIAGONAL),
    (0.0, 1.0),
    (-_DIAGONAL, _DIAGONAL),
    (-1.0, 0.0),
    (-_DIAGONAL, -_DIAGONAL),
    (0.0, -1.0),
    (_DIAGONAL, -_DIAGONAL),
)


def move_table_m(step_m: float, dtype=torch.float32, device="cpu") -> torch.Tensor:
    """(NUM_ACTIONS, 2) horizontal displacement of each action; zero for non-moves."""
    table = torch.zeros(NUM_ACTIONS, 2, dtype=torch.float64)
    for action, (dx, dy) in zip(MOVE_ACTIONS, MOVE_DIRECTIONS):
        table[action] = torch.tensor([dx * step_m, dy * step_m], dtype=torch.float64)
    return table.to(dtype=dtype, device=device)


def random_valid_action(action_mask: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """A uniformly random valid action per agent, from a (..., NUM_ACTIONS) bool mask.

    Draws one uniform number per agent and picks the k-th valid action: cheaper than one number
    per action. Every mask row must hold at least one True (the environment guarantees it).
    """
    # int8 counts (at most NUM_ACTIONS): the same integers as int64, an eighth of the memory traffic.
    running_count = action_mask.cumsum(-1, dtype=torch.int8)
    valid_count = running_count[..., -1]
    uniform = torch.rand(valid_count.shape, generator=generator, device=action_mask.device)
    k = (uniform * valid_count).to(torch.int8).clamp_max(valid_count - 1)
    # The k-th valid action is the first index whose running count of valid actions exceeds k.
    return (running_count <= k[..., None]).sum(-1)
