"""The trainers by name (the trainer group's choices); an algorithm is a trainer with an actor and
a critic (uam_torchrl.config.Components), built from the env's specs."""

from __future__ import annotations

from uam_torchrl.algorithms.actor_critic import TDActorCritic
from uam_torchrl.algorithms.base import Algorithm
from uam_torchrl.algorithms.dqn import IndependentDQN
from uam_torchrl.algorithms.fixed import FixedPolicy
from uam_torchrl.algorithms.ppo import PPOActorCritic
from uam_torchrl.config import check_components

TRAINERS: dict[str, type[Algorithm]] = {
    cls.config_class.name: cls for cls in (TDActorCritic, PPOActorCritic, IndependentDQN, FixedPolicy)
}


def build_algorithm(components, env) -> Algorithm:
    """``components``: anything with ``trainer``, ``actor`` and ``critic`` configs (a RunConfig, a
    Components); checked against each other before anything is built."""
    check_components(components.trainer, components.actor, components.critic)
    return TRAINERS[components.trainer.name](components, env)


__all__ = ["TRAINERS", "Algorithm", "build_algorithm"]
