"""Value networks: the centralized critic V(s) of CTDE and independent critics V_j(o_j) for IAC
(DQN's Q-networks are the MLP actor's, models/actors.py)."""

from __future__ import annotations

import torch
from torch import nn
from torchrl.modules import MLP

from uam_torchrl.models.defaults import ACTIVATION


class CentralizedCritic(nn.Module):
    """V(s) on the global state (..., S), broadcast to every agent: (..., n_agents, 1).

    One value for the team, so every agent's TD error shares it (paper Sec. IV-C, Table IV: 256 hidden).
    """

    def __init__(self, *, state_dim: int, n_agents: int, hidden: int = 256, depth: int = 2, **mlp_kwargs):
        """``mlp_kwargs`` (``activation_class``: ReLU unless given, ``device``) go to TorchRL's MLP."""
        super().__init__()
        self.n_agents = n_agents
        mlp_kwargs.setdefault("activation_class", ACTIVATION)
        self.net = MLP(in_features=state_dim, out_features=1, depth=depth, num_cells=hidden, **mlp_kwargs)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        value = self.net(state)  # (..., 1)
        return value.unsqueeze(-2).expand(*value.shape[:-1], self.n_agents, 1)


class PerAgentMLP(nn.Module):
    """One MLP per agent, parameters not shared, over inputs (..., n_agents, in_features).

    What ``MultiAgentMLP(centralized=False, share_params=False)`` computes, with each layer's
    weights stacked as (n_agents, in, out) and applied as one batched matmul (``baddbmm``) instead
    of a ``vmap`` over per-agent modules: IAC's ten 256-wide critics take 55 000 small steps over
    the paper's budget, and at 32 transitions the vmap machinery costs more than the arithmetic.
    Each agent's layer starts as ``nn.Linear`` would (uniform in ±1/sqrt(in)).
    """

    def __init__(
        self,
        *,
        in_features: int,
        out_features: int,
        n_agents: int,
        hidden: int = 256,
        depth: int = 2,
        activation_class: type[nn.Module] = ACTIVATION,
        device=None,
    ):
        super().__init__()
        if depth < 0:
            raise ValueError(f"depth = {depth} is not allowed; expected an integer >= 0 (hidden layers)")
        self.n_agents = n_agents
        widths = [in_features, *([hidden] * depth), out_features]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(widths[:-1], widths[1:]):
            bound = fan_in**-0.5
            self.weights.append(
                nn.Parameter(torch.empty(n_agents, fan_in, fan_out, device=device).uniform_(-bound, bound))
            )
            self.biases.append(nn.Parameter(torch.empty(n_agents, 1, fan_out, device=device).uniform_(-bound, bound)))
        self.activation = activation_class()

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        if inputs.shape[-2] != self.n_agents:
            raise ValueError(
                f"PerAgentMLP expected inputs with shape[-2] = {self.n_agents} agents, got shape {tuple(inputs.shape)}"
            )
        batch_shape = inputs.shape[:-2]
        h = inputs.reshape(-1, self.n_agents, inputs.shape[-1]).transpose(0, 1)  # (J, N, F)
        last = len(self.weights) - 1
        for k, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(bias, h, weight)
            if k < last:
                h = self.activation(h)
        return h.transpose(0, 1).reshape(*batch_shape, self.n_agents, h.shape[-1])


def independent_critics(*, obs_dim: int, n_agents: int, **per_agent_kwargs) -> PerAgentMLP:
    """IAC: one critic per agent on its own observation, parameters not shared (``per_agent_kwargs``
    as PerAgentMLP's: hidden 256, depth 2, ReLU unless given)."""
    return PerAgentMLP(in_features=obs_dim, out_features=1, n_agents=n_agents, **per_agent_kwargs)
