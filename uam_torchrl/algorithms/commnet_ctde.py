"""The proposed method: CommNet actors trained with one centralized critic V(s) (CTDE)."""

from uam_torchrl.algorithms.actor_critic import TDActorCritic

DEFAULTS = {"actor": "commnet", "critic": "centralized", "reward": "team"}
build = TDActorCritic
