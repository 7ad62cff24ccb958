"""Networks: CommNet, Hybrid and MLP actors, centralized and independent critics."""

from uam_torchrl.models.actors import masked_entropy, masked_log_softmax, masked_policy, mlp_actor_net
from uam_torchrl.models.commnet import CommNet, CommNetCore, HybridActorNet, mean_of_others
from uam_torchrl.models.critics import CentralizedCritic, PerAgentMLP, independent_critics

__all__ = [
    "CentralizedCritic",
    "CommNet",
    "CommNetCore",
    "HybridActorNet",
    "independent_critics",
    "masked_entropy",
    "masked_log_softmax",
    "masked_policy",
    "mean_of_others",
    "mlp_actor_net",
    "PerAgentMLP",
]
