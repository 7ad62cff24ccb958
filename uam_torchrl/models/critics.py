"""Value networks: the centralized critic V(s) of CTDE, independent critics V_j(o_j) for IAC,
and the per-agent Q-network for DQN."""

from __future__ import annotations

import torch
from torch import nn
from torchrl.modules import MLP, MultiAgentMLP


class CentralizedCritic(nn.Module):
    """V(s) on the global state (..., S), broadcast to every agent: (..., n_agents, 1).

    One value for the team, so every agent's TD error shares it (paper Sec. IV-C, Table IV: 256 hidden).
    """

    def __init__(self, *, state_dim: int, n_agents: int, hidden: int = 256, depth: int = 2,
                 activation_class: type[nn.Module] = nn.ReLU, device=None):
        super().__init__()
        self.n_agents = n_agents
        self.net = MLP(in_features=state_dim, out_features=1, depth=depth, num_cells=hidden,
                       activation_class=activation_class, device=device)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        value = self.net(state)  # (..., 1)
        return value.unsqueeze(-2).expand(*value.shape[:-1], self.n_agents, 1)


def independent_critics(*, obs_dim: int, n_agents: int, hidden: int = 256, depth: int = 2,
                        activation_class: type[nn.Module] = nn.ReLU, device=None) -> MultiAgentMLP:
    """IAC: one critic per agent on its own observation, parameters not shared."""
    return MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=1, n_agents=n_agents, centralized=False,
                         share_params=False, depth=depth, num_cells=hidden, activation_class=activation_class,
                         device=device)


def q_network(*, obs_dim: int, n_actions: int, n_agents: int, hidden: int = 64, depth: int = 3,
              share_params: bool = False, activation_class: type[nn.Module] = nn.ReLU, device=None) -> MultiAgentMLP:
    """Independent Q-learners: Q_j(o_j, ·) for every action, one network per agent by default."""
    return MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=n_actions, n_agents=n_agents, centralized=False,
                         share_params=share_params, depth=depth, num_cells=hidden, activation_class=activation_class,
                         device=device)
