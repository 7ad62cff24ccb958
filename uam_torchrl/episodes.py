"""The evaluation's episodes as data, before any policy plays them: every passenger each one draws.

What an episode draws does not depend on the policy: the env's random streams draw the start pads,
the start hour and every step's arrivals and destinations before, and independently of, any action
(docs/environment.md, "Episodes as data"). So the passengers of every evaluation episode are found
by stepping the env that evaluation builds (``rollouts.evaluation_rollouts``: its seed, its number
of environments, its rounds) with every aircraft holding on its pad, and reading its passenger
ledger. Which of them are turned away at a full queue, and every fate, do depend on the policy:
they are not here (eval_passengers.csv.gz holds them for the policy evaluated).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch
from tensordict import TensorDictBase

from uam_torchrl.config import EvalConfig
from uam_torchrl.env import GROUP, Action, EnvConfig
from uam_torchrl.rollouts import evaluation_rollouts


@dataclass(frozen=True, eq=False)
class EpisodePassengers:
    """The passengers one evaluation episode draws, in id order (turned-away ones included).

    ``episode``: its index (environment episode % num_envs of round episode // num_envs);
    ``start_pads``: each aircraft's pad at t = 0; ``start_hour``: the clock at t = 0. Per passenger
    (numpy int64 arrays of one length): ``origin`` and ``destination`` (vertiport indices in map
    order), ``arrival_step`` (≤ 0 for the initial queue) and ``deadline_step``, the last state at which
    it may board (max(arrival + patience_steps − 1, 0)). ``num_steps``: the episode's steps T.
    """

    episode: int
    start_pads: tuple[int, ...]
    start_hour: float
    origin: np.ndarray
    destination: np.ndarray
    arrival_step: np.ndarray
    deadline_step: np.ndarray
    num_steps: int
    patience_steps: int

    def __eq__(self, other) -> bool:
        if not isinstance(other, EpisodePassengers):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            if isinstance(getattr(self, f.name), np.ndarray)
            else getattr(self, f.name) == getattr(other, f.name)
            for f in fields(self)
        )

    __hash__ = None  # holds arrays


def _hold(tensordict: TensorDictBase) -> TensorDictBase:
    """Every aircraft holds (HOLD is always allowed on a pad, where every aircraft starts)."""
    mask = tensordict.get((GROUP, "action_mask"))
    action = torch.full(mask.shape[:-1], int(Action.HOLD), dtype=torch.long, device=mask.device)
    return tensordict.set((GROUP, "action"), action)


def evaluation_passengers(
    env_config: EnvConfig, eval_config: EvalConfig, device: str = "cpu"
) -> list[EpisodePassengers]:
    """The passengers of each of the ``eval_config.episodes`` evaluation episodes of ``env_config``,
    as every evaluation of any policy with these settings draws them, without running a policy."""
    found: list[EpisodePassengers] = []
    rounds = evaluation_rollouts(_hold, env_config.evaluated(), eval_config, device, record_passengers=True)
    for env, _ in rounds:
        for recorded in env.ledger.episodes():
            if len(found) == eval_config.episodes:
                break
            arrays = {
                name: np.ascontiguousarray(recorded[name])
                for name in ("origin", "destination", "arrival_step", "deadline_step")
            }
            for array in arrays.values():
                array.setflags(write=False)
            found.append(
                EpisodePassengers(
                    episode=len(found),
                    start_pads=recorded["start_pads"],
                    start_hour=recorded["start_hour"],
                    **arrays,
                    num_steps=env.num_steps,
                    patience_steps=env.queues.patience_steps,
                )
            )
    return found
