"""DNN baseline: plain MLP actors of CommNet's depth, no communication; one centralized critic."""

from uam_torchrl.algorithms.actor_critic import TDActorCritic

DEFAULTS = {"actor": "mlp", "critic": "centralized", "reward": "team"}
build = TDActorCritic
