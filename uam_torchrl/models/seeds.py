"""A network of several seeds as one (``run.py seeds=[...]``, algorithms/stacked_td.py): every
parameter stacked along a leading seed dimension S, inputs (S, ...) with seed s's in block s.

Each ``nn.Linear`` becomes a :class:`SeedsLinear`, one batched product (``baddbmm``) over the seeds;
the rest of a network (activations, CommNet's sums over agents, the critic's broadcast to agents)
runs unchanged on the extra leading dimension. That is plain tensor code, not ``torch.func.vmap``:
without vmap's per-operator batching the stacked TD step is 7-18 % faster
(bench/results/seed_networks.md, docs/performance.md). A module reading parameters of its own outside ``nn.Linear``
layers (IAC's PerAgentMLP) is vmapped over the seeds as a whole (:class:`SeedsVmapped`).

Every nn.Linear weight of a stack is kept as (S, in, out) (:func:`linear_weights`): the product
reads it as it is, and the backward writes its gradient in that layout, where (S, out, in) would
take a transposing copy of every gradient on every step (~10 % of a step at S = 10).
"""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.func import functional_call, vmap


def linear(inputs: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None = None) -> torch.Tensor:
    """``nn.functional.linear``; with a seed-stacked ``weight`` (S, out, in) and ``bias`` (S, out),
    seed s's layer on ``inputs[s]`` (S, ..., in), as one batched product."""
    if weight.dim() == 2:
        return nn.functional.linear(inputs, weight, bias)
    seeds, out_features = weight.shape[0], weight.shape[1]
    if inputs.dim() < 2 or inputs.shape[0] != seeds:
        raise ValueError(f"inputs of shape {tuple(inputs.shape)} for {seeds} seeds' layers: expected (S={seeds}, ...)")
    flat = inputs.reshape(seeds, -1, inputs.shape[-1])
    product = torch.bmm(flat, weight.mT) if bias is None else torch.baddbmm(bias.unsqueeze(1), flat, weight.mT)
    return product.view(*inputs.shape[:-1], out_features)


def linear_weights(net: nn.Module) -> set[str]:
    """The names of ``net``'s nn.Linear weights: those a stack keeps as (S, in, out)."""
    return {f"{name}.weight" if name else "weight" for name, m in net.named_modules() if isinstance(m, nn.Linear)}


class SeedsLinear(nn.Module):
    """S seeds' ``nn.Linear`` layers as one: ``weight_in_out`` (S, in, out), ``bias`` (S, out) or
    None. ``weight`` is its view (S, out, in), which code written for ``nn.Linear.weight`` reads
    (CommNet's folded mean)."""

    def __init__(self, weight_in_out: torch.Tensor, bias: torch.Tensor | None):
        super().__init__()
        self.weight_in_out, self.bias = weight_in_out, bias

    @property
    def weight(self) -> torch.Tensor:
        return self.weight_in_out.mT

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        return linear(inputs, self.weight, self.bias)


class SeedsVmapped(nn.Module):
    """S seeds of ``module`` as ``vmap`` over the seeds; ``params``: name -> (S, ...), its nn.Linear
    weights (S, in, out) as :func:`over_seeds` takes them."""

    def __init__(self, module: nn.Module, params: dict[str, torch.Tensor]):
        super().__init__()
        # A parameterless copy to call (functional_call gives it each seed's parameters), not a
        # submodule: the stack's parameters are ``params``, not seed 0's.
        object.__setattr__(self, "module", copy.deepcopy(module).to("meta"))
        self.params = params
        self.transposed = linear_weights(module)
        self._seeds = vmap(lambda params, *inputs: functional_call(self.module, params, inputs))

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        params = {name: p.mT if name in self.transposed else p for name, p in self.params.items()}
        return self._seeds(params, *inputs)


def _reads_parameters_itself(module: nn.Module) -> bool:
    """Whether ``module``'s forward reads parameters itself: its own, or its parameter lists'."""
    containers = (nn.ParameterList, nn.ParameterDict)
    return bool(module._parameters) or any(isinstance(child, containers) for child in module.children())


def over_seeds(net: nn.Module, params: dict[str, torch.Tensor], prefix: str = "") -> nn.Module:
    """``net`` for S seeds at once: a copy whose parameter ``name`` is ``params[prefix + name]``,
    stacked (S, ...), every nn.Linear weight as (S, in, out). Modules without parameters are
    shared with ``net``. A network with buffers is refused: they would be seed 0's for every seed."""
    if prefix == "":
        buffers = [name for name, _ in net.named_buffers()]
        if buffers:
            raise ValueError(f"{type(net).__name__} holds buffers {buffers}: its seeds cannot be stacked")
    if isinstance(net, nn.Linear):
        return SeedsLinear(params[f"{prefix}weight"], params[f"{prefix}bias"] if net.bias is not None else None)
    if next(net.parameters(), None) is None:
        return net
    if _reads_parameters_itself(net):
        return SeedsVmapped(net, {name: params[prefix + name] for name, _ in net.named_parameters()})
    clone = copy.copy(net)  # its attributes (a CommNet's width, a prior's rule) shared, its children its own
    clone._modules = {name: over_seeds(child, params, f"{prefix}{name}.") for name, child in net._modules.items()}
    return clone
