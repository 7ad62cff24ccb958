"""IAC baseline: CommNet actors, one independent critic V_j(o_j) per agent on its own reward."""

from uam_torchrl.algorithms.actor_critic import TDActorCritic

DEFAULTS = {"actor": "commnet", "critic": "independent", "reward": "individual"}
build = TDActorCritic
