"""CommNet actors (Sukhbaatar et al. 2016; paper Sec. IV-B) and the Hybrid actor, as TorchRL
multi-agent networks.

Agents talk by averaging hidden states: each communication step computes, for agent j,
c_j = mean of the other agents' h, then h <- act(W [h, c]). Parameters are shared across agents,
so the networks are equivariant to permuting agents.
"""

from __future__ import annotations

import torch
from torch import nn
from torchrl.modules.models.multiagent import MultiAgentNetBase

from uam_torchrl.models.defaults import ACTIVATION
from uam_torchrl.models.seeds import linear


def mean_of_others(hidden: torch.Tensor, neighbours: torch.Tensor | None = None) -> torch.Tensor:
    """For every agent, the mean hidden state of the other agents, over dim -2.

    Without ``neighbours`` everyone talks to everyone: (sum - self) / (J - 1), no loop. With a
    (..., J, J) bool ``neighbours`` matrix (self excluded), the mean runs over each agent's
    neighbours only, and is zero for an agent with none.
    """
    n_agents = hidden.shape[-2]
    if neighbours is None:
        if n_agents == 1:
            return torch.zeros_like(hidden)
        return (hidden.sum(-2, keepdim=True) - hidden) / (n_agents - 1)
    weights = neighbours.to(hidden.dtype)
    return weights @ hidden / weights.sum(-1, keepdim=True).clamp_min(1.0)


class CommNetCore(nn.Module):
    """Encoder -> ``comm_steps`` communication steps -> decoder, over inputs (..., J, F).

    With ``comm_range_m`` set, the last three input features are each agent's position in metres,
    and agents only average the hidden states of agents within that range.
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        *,
        hidden: int = 64,
        comm_steps: int = 2,
        activation_class: type[nn.Module] = ACTIVATION,
        comm_range_m: float | None = None,
        device=None,
    ):
        super().__init__()
        if comm_steps < 0:
            raise ValueError(f"comm_steps = {comm_steps} is not allowed; expected an integer >= 0")
        if comm_range_m is not None and not comm_range_m > 0:
            raise ValueError(f"comm_range_m = {comm_range_m} is not allowed; expected > 0 or None (everyone)")
        self.comm_range_m = comm_range_m
        self.encoder = nn.Linear(in_features, hidden, device=device)
        self.communicate = nn.ModuleList(nn.Linear(2 * hidden, hidden, device=device) for _ in range(comm_steps))
        self.decoder = nn.Linear(hidden, out_features, device=device)
        self.activation = activation_class()

    def output_layers(self) -> list[str]:
        """The layers that write the outputs (models/prior.py starts them at zero)."""
        return ["decoder"]

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        neighbours = None
        if self.comm_range_m is not None:
            inputs, position_m = inputs[..., :-3], inputs[..., -3:]
            # exact differences: cdist's matrix-product form (J > 25) errs by tens of metres, per CPU
            gap_m = torch.cdist(position_m, position_m, compute_mode="donot_use_mm_for_euclid_dist")
            eye = torch.eye(gap_m.shape[-1], dtype=torch.bool, device=gap_m.device)
            neighbours = (gap_m <= self.comm_range_m) & ~eye
        h = self.activation(self.encoder(inputs))
        for layer in self.communicate:
            if neighbours is None:
                h = self.activation(_talk_to_everyone(layer, h))
            else:
                h = self.activation(layer(torch.cat([h, mean_of_others(h, neighbours)], -1)))
        return self.decoder(h)


def _talk_to_everyone(layer: nn.Module, hidden: torch.Tensor) -> torch.Tensor:
    """``layer(cat[h, mean_of_others(h)])`` (an nn.Linear, or seeds' layers stacked as one,
    models/seeds.py) with the mean over all other agents folded into the
    weights: W_h h + W_c (sum - h) / (J - 1) + b = (W_h - W_c / (J - 1)) h + (W_c sum / (J - 1) + b).
    The second term is one row per group, not per agent, so a step does half the communication
    layer's multiply-adds and none of the concatenation's copies (the TD learner's 55 000 small
    steps, docs/performance.md); the result is the same up to float rounding (tests/test_models.py)."""
    n_agents = hidden.shape[-2]
    width = hidden.shape[-1]
    # [..., :width]: the weight may be seeds' stacked, (S, out, in)
    weight_self, weight_others = layer.weight[..., :width], layer.weight[..., width:]
    if n_agents == 1:  # no one to hear: the mean of the others is zero
        return linear(hidden, weight_self, layer.bias)
    weight_others = weight_others / (n_agents - 1)
    everyone = linear(hidden.sum(-2, keepdim=True), weight_others, layer.bias)
    return linear(hidden, weight_self - weight_others) + everyone


class _HybridCore(nn.Module):
    """The first ``n_comm`` agents run a CommNet among themselves (``commnet_kwargs`` as
    CommNetCore's), the others a plain MLP of the same width, depth and activation."""

    def __init__(self, in_features: int, out_features: int, *, n_comm: int, device=None, **commnet_kwargs):
        super().__init__()
        self.n_comm = n_comm
        self.commnet = CommNetCore(in_features, out_features, device=device, **commnet_kwargs)
        hidden, activation_class = self.commnet.encoder.out_features, type(self.commnet.activation)
        layers: list[nn.Module] = [nn.Linear(in_features, hidden, device=device), activation_class()]
        for _ in self.commnet.communicate:
            layers += [nn.Linear(hidden, hidden, device=device), activation_class()]
        layers.append(nn.Linear(hidden, out_features, device=device))
        self.mlp = nn.Sequential(*layers)

    def output_layers(self) -> list[str]:
        return ["commnet.decoder", f"mlp.{len(self.mlp) - 1}"]

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.commnet(inputs[..., : self.n_comm, :]), self.mlp(inputs[..., self.n_comm :, :])], -2)


class _SharedAgentNet(MultiAgentNetBase):
    """A MultiAgentNetBase whose one shared network (``core``) sees all agents at once (dim -2).
    ``core_kwargs`` are CommNetCore's: ``hidden`` (Table IV: 64), ``comm_steps`` K (default 2),
    ``activation_class`` (Table IV: ReLU); their defaults live there."""

    core: type[nn.Module]

    def __init__(self, *, n_agents: int, n_agent_inputs: int, n_agent_outputs: int, device=None, **core_kwargs):
        self.n_agent_inputs = n_agent_inputs
        self.n_agent_outputs = n_agent_outputs
        self._core_kwargs = core_kwargs
        super().__init__(n_agents=n_agents, centralized=False, share_params=True, agent_dim=-2, device=device)

    def _build_single_net(self, *, device, **kwargs):
        return self.core(self.n_agent_inputs, self.n_agent_outputs, device=device, **self._core_kwargs)

    def _pre_forward_check(self, inputs: torch.Tensor) -> torch.Tensor:
        if inputs.shape[-2] != self.n_agents:
            raise ValueError(
                f"{type(self).__name__} expected inputs with shape[-2] = {self.n_agents} agents, "
                f"got shape {tuple(inputs.shape)}"
            )
        return inputs


class CommNet(_SharedAgentNet):
    """CommNet over (..., n_agents, n_agent_inputs) -> (..., n_agents, n_agent_outputs); keyword
    arguments as ``_SharedAgentNet``'s, and

    Keyword Args:
        comm_range_m (float, optional): talk only to agents within this range; then the inputs end
            with each agent's position in metres (3 features). Default: everyone, as the paper.
    """

    core = CommNetCore

    def __init__(self, *, comm_range_m: float | None = None, **kwargs):
        self.comm_range_m = comm_range_m
        super().__init__(comm_range_m=comm_range_m, **kwargs)


class HybridActorNet(_SharedAgentNet):
    """Paper's Hybrid baseline: agents [0, n_agents // 2) run CommNet and talk only among
    themselves; the others run an MLP of the same depth. All agents stay in one group, so one
    centralized critic spans them. Keyword arguments as ``_SharedAgentNet``'s."""

    core = _HybridCore

    def __init__(self, *, n_agents: int, **kwargs):
        if n_agents < 2:
            raise ValueError(f"HybridActorNet needs n_agents >= 2 to split into two halves, got {n_agents}")
        if "comm_range_m" in kwargs:  # its CommNet half would read the last 3 inputs as positions
            raise TypeError("HybridActorNet takes no comm_range_m: its agents talk to their whole half")
        super().__init__(n_agents=n_agents, n_comm=n_agents // 2, **kwargs)
