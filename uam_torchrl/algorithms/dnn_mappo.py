"""MLP actors of CommNet's depth, no communication (the DNN baseline's) + one centralized critic,
trained with PPO (beyond the paper): the commnet_mappo learner with another actor, so the paper's
architectural claims can be checked with a second learner (docs/results.md)."""

from uam_torchrl.algorithms.commnet_mappo import CommNetMAPPO

DEFAULTS = {"actor": "mlp", "critic": "centralized", "reward": "team"}
build = CommNetMAPPO
