"""Masked stochastic policies over the environment's agent group, and the plain MLP actor."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor

from uam_torchrl.models.defaults import ACTIVATION

GROUP = "agents"
OBSERVATION_KEY = (GROUP, "observation")
MASK_KEY = (GROUP, "action_mask")
LOGITS_KEY = (GROUP, "logits")
POSITION_KEY = (GROUP, "info", "position_m")


EXP_UNDERFLOW = -87.0  # a float32 input whose exponential is still a normal float (above about -87.3)


def masked_log_softmax(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """log π over the valid actions, as MaskedCategorical gives it: invalid logits are replaced by the
    lowest float (probability 0), not shifted. Written out, it is 3x faster than log_softmax over
    11 actions, which matters in the TD learner's 55 000 small steps.

    The log-sum-exp takes the exponential of the shifted logits clamped at ``EXP_UNDERFLOW``:
    ``torch.exp`` of an input below about -87.3 (every masked logit) runs tens of times slower than
    in range on the CPU (docs/performance.md), and exp(-87) is far below an ulp of the sum (>= 1),
    so the sum is the same."""
    logits = logits.masked_fill(~mask, torch.finfo(logits.dtype).min)
    top = logits.detach().amax(-1, keepdim=True)  # the gradient through the shift is zero
    exps = (logits - top).clamp_min(EXP_UNDERFLOW).exp()
    return logits - (top + exps.sum(-1, keepdim=True).log())


def masked_entropy(log_p: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """-Σ π log π over the valid actions, from ``masked_log_softmax``'s ``log_p`` (without
    exponentials of the masked entries' lowest floats, as there)."""
    probs = log_p.clamp_min(EXP_UNDERFLOW).exp() * mask
    return -(probs * log_p).sum(-1)


def mlp_actor_net(
    *, hidden: int = 64, depth: int = 3, share_params: bool = True, **multi_agent_mlp_kwargs
) -> MultiAgentMLP:
    """Agents that do not talk, one output per action: the DNN baseline's actor (CommNet's depth,
    parameters shared), or with ``share_params=False`` DQN's independent Q-networks. The other
    keywords are MultiAgentMLP's, as CommNet's: ``n_agents``, ``n_agent_inputs``, ``n_agent_outputs``,
    ``device``, ``activation_class`` (Table IV's ReLU unless given)."""
    multi_agent_mlp_kwargs.setdefault("activation_class", ACTIVATION)
    return MultiAgentMLP(
        centralized=False, share_params=share_params, depth=depth, num_cells=hidden, **multi_agent_mlp_kwargs
    )


def masked_policy(net: nn.Module, action_key, *, uses_position: bool = False) -> ProbabilisticActor:
    """Wrap a logits network into a policy that samples only valid actions (MaskedCategorical).

    Writes ``action_key`` and its log-probability ("agents", "action_log_prob"). With
    ``uses_position`` the network also reads each agent's position (range-limited CommNet); a
    network that ``reads_mask`` (a rule prior) reads the action mask last.
    """
    in_keys = [OBSERVATION_KEY, POSITION_KEY] if uses_position else [OBSERVATION_KEY]
    if getattr(net, "reads_mask", False):  # a rule prior's rule reads it (models/prior.py)
        in_keys.append(MASK_KEY)
    logits = TensorDictModule(net, in_keys=in_keys, out_keys=[LOGITS_KEY])
    return ProbabilisticActor(
        logits,
        in_keys={"logits": LOGITS_KEY, "mask": MASK_KEY},
        out_keys=[action_key],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
    )
