"""Monte Carlo baseline: uniformly random valid actions; nothing to learn (evaluation only)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule

from uam_torchrl.algorithms.base import Algorithm
from uam_torchrl.config import AlgoConfig
from uam_torchrl.env import GROUP, UAMEnv
from uam_torchrl.env.actions import random_valid_action

DEFAULTS = {"actor": "random", "critic": "none"}


class _RandomValid(torch.nn.Module):
    def __init__(self, generator: torch.Generator):
        super().__init__()
        self.generator = generator

    def forward(self, mask: torch.Tensor) -> torch.Tensor:
        return random_valid_action(mask, self.generator)


class MonteCarlo(Algorithm):
    trainable = False

    def __init__(self, config: AlgoConfig, env: UAMEnv):
        super().__init__(config, env)
        # Seeded from torch's global RNG, which the run seeds: reproducible, and different per seed.
        self.generator = torch.Generator(device=env.device).manual_seed(int(torch.randint(2**62, (1,))))
        self._policy = TensorDictModule(
            _RandomValid(self.generator), in_keys=[(GROUP, "action_mask")], out_keys=[env.action_key]
        )

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        return {}


build = MonteCarlo
