"""The learners and fixed policies. An algorithm is a trainer with an actor and a critic
(uam_torchrl.components.Components), each built from its registered builder and the env's specs."""

from __future__ import annotations

from uam_torchrl.algorithms.base import Algorithm
from uam_torchrl.components import builder, check_components


def build_algorithm(components, env) -> Algorithm:
    """``components``: anything with ``trainer``, ``actor`` and ``critic`` configs (a RunConfig, a
    Components); checked against each other before anything is built."""
    check_components(components.trainer, components.actor, components.critic)
    return builder("trainer", components.trainer.name)(components, env)


__all__ = ["Algorithm", "build_algorithm"]
