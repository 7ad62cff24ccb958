"""An actor that starts from a hand-written rule and learns corrections to it (``actor.prior=<rule>``,
beyond the paper): residual policy learning (Silver et al. 2018, Johannink et al. 2019) on the
logits.

    logits_j = f_θ(o)_j + β · onehot(rule(o_j, mask_j))

The rule reads only what the actor reads (its observation and action mask), so the policy stays a
decentralized one on the same information. f_θ's output layers start at zero: the untrained
policy's most likely action is the rule's in every state, and a sampled action is the rule's with
probability e^β / (e^β + valid actions − 1). RL then moves f_θ where the rule's choice can be
improved; β is fixed, so the rule is never unlearnt, only outweighed.
"""

from __future__ import annotations

import torch
from torch import nn
from torchrl.modules.models.multiagent import MultiAgentNetBase


class RulePriorNet(nn.Module):
    """``net``'s logits plus ``logit`` (β) on ``rule``'s action; inputs as ``net``'s, then the mask."""

    reads_mask = True  # masked_policy adds the action mask to the module's inputs

    def __init__(self, net: nn.Module, rule: nn.Module, logit: float, *, start_at_zero: bool = True):
        super().__init__()
        self.net, self.logit = net, logit
        # Not a submodule: the rule is rebuilt from the env each time, so a checkpoint holds only
        # what was learnt, and loads under another env's map or capacity as a plain actor's does.
        object.__setattr__(self, "rule", rule)
        if start_at_zero:  # False: around a network that has learnt already
            zero_output_layers(net)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        *net_inputs, mask = inputs
        logits = self.net(*net_inputs)
        with torch.no_grad():
            action = self.rule(net_inputs[0], mask)
            bonus = nn.functional.one_hot(action, logits.shape[-1]).to(logits.dtype) * self.logit
        return logits + bonus


def output_layers(core: nn.Module) -> list[str]:
    """The names (in ``core``) of the linear layers that write a network's outputs: the core's own
    ``output_layers()`` where it declares them, else its last ``nn.Linear`` (TorchRL's MLP)."""
    if hasattr(core, "output_layers"):
        return core.output_layers()
    linears = [name for name, module in core.named_modules() if isinstance(module, nn.Linear)]
    if not linears:
        raise TypeError(f"{type(core).__name__} has no linear output layer to start at zero")
    return linears[-1:]


@torch.no_grad()
def zero_output_layers(net: nn.Module) -> None:
    """Set the weights and biases of ``net``'s output layers to 0, so that it starts by adding nothing."""
    if isinstance(net, MultiAgentNetBase):  # its parameters live in net.params, keyed as the core's modules
        for name in output_layers(net._empty_net):
            for parameter in net.params.get(tuple(name.split("."))).values():
                parameter.data.zero_()
        return
    for name in output_layers(net):
        for parameter in net.get_submodule(name).parameters():
            parameter.zero_()
