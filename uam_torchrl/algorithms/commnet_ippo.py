"""CommNet actors + one independent critic per agent on its own reward (IAC's), trained with PPO (beyond the paper):
the commnet_mappo learner with another critic, so the paper's architectural claims can be
checked with a second learner (docs/results.md)."""

from uam_torchrl.algorithms.commnet_mappo import CommNetMAPPO

DEFAULTS = {"actor": "commnet", "critic": "independent", "reward": "individual"}
build = CommNetMAPPO
