"""Hybrid baseline: half the agents CommNet (talking among themselves), half MLP; one centralized critic."""

from uam_torchrl.algorithms.actor_critic import TDActorCritic

DEFAULTS = {"actor": "hybrid", "critic": "centralized", "reward": "team"}
build = TDActorCritic
