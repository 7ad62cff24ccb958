"""Policies that learn nothing (the trainer ``none``): the paper's Monte Carlo baseline (uniformly
random valid actions, actor=random) and, through the actor registry, any other fixed actor (the
rule-based dispatcher, actor=greedy). Evaluation only."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule

from uam_torchrl.algorithms.base import Algorithm
from uam_torchrl.components import build, component_schema
from uam_torchrl.env import GROUP, UAMEnv
from uam_torchrl.env.actions import random_valid_action


class _RandomValid(torch.nn.Module):
    def __init__(self, generator: torch.Generator):
        super().__init__()
        self.generator = generator

    def forward(self, mask: torch.Tensor) -> torch.Tensor:
        return random_valid_action(mask, self.generator)


def random_policy(actor, env: UAMEnv) -> TensorDictModule:
    # Seeded from torch's global RNG, which the run seeds: reproducible, and different per seed.
    generator = torch.Generator(device=env.device).manual_seed(int(torch.randint(2**62, (1,))))
    return TensorDictModule(_RandomValid(generator), in_keys=[(GROUP, "action_mask")], out_keys=[env.action_key])


def fixed_policy(actor_name: str, env: UAMEnv) -> TensorDictModule:
    """The policy of the fixed actor ``actor_name`` ("random": Monte Carlo, "greedy") with its defaults."""
    return build("actor", component_schema("actor", actor_name)(), env)


class FixedPolicy(Algorithm):
    def __init__(self, components, env: UAMEnv):
        super().__init__(components, env)
        self._policy = build("actor", self.actor_config, env)

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        return {}
