"""Builders of the actor and critic groups' networks (registered in uam_torchrl.components), from
their configs and the env's specs: no dimension is written down, any EnvBase with the agent group's
keys works (see ``spec_sizes``)."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule

from uam_torchrl.algorithms.base import spec_sizes
from uam_torchrl.env import GROUP
from uam_torchrl.models import CentralizedCritic, CommNet, HybridActorNet, independent_critics, mlp_actor_net

VALUE_KEY = (GROUP, "state_value")


def _actor_sizes(actor, env) -> dict:
    sizes = spec_sizes(env)
    return dict(
        n_agents=sizes.num_agents,
        n_agent_inputs=sizes.obs_dim,
        n_agent_outputs=sizes.num_actions,
        hidden=actor.hidden,
        device=env.device,
    )


def commnet_actor(actor, env) -> torch.nn.Module:
    """Logits per agent and action, (..., J, A), from ("agents", "observation")."""
    return CommNet(comm_steps=actor.comm_steps, comm_range_m=actor.comm_range_m, **_actor_sizes(actor, env))


def hybrid_actor(actor, env) -> torch.nn.Module:
    return HybridActorNet(comm_steps=actor.comm_steps, **_actor_sizes(actor, env))


def mlp_actor(actor, env) -> torch.nn.Module:
    """Logits (or DQN's Q-values) per agent and action."""
    return mlp_actor_net(depth=actor.depth, share_params=actor.share_params, **_actor_sizes(actor, env))


def _critic_sizes(critic, env) -> dict:
    return dict(n_agents=spec_sizes(env).num_agents, hidden=critic.hidden, depth=critic.depth, device=env.device)


def centralized_critic(critic, env) -> TensorDictModule:
    """V per agent, (..., J, 1), at ``VALUE_KEY``, from the global "state"."""
    state_dim = spec_sizes(env).state_dim
    if state_dim is None:
        raise ValueError(
            "critic = 'centralized' needs a global \"state\" in the env's observation spec "
            "(TorchRL's PettingZooWrapper: return_state=True)"
        )
    net = CentralizedCritic(state_dim=state_dim, **_critic_sizes(critic, env))
    return TensorDictModule(net, in_keys=["state"], out_keys=[VALUE_KEY])


def independent_critic(critic, env) -> TensorDictModule:
    """One V_j(o_j) per agent at ``VALUE_KEY`` (with ``share_params``, one network for all agents)."""
    obs_dim = spec_sizes(env).obs_dim
    if critic.share_params:
        net = mlp_actor_net(n_agent_inputs=obs_dim, n_agent_outputs=1, share_params=True, **_critic_sizes(critic, env))
    else:
        net = independent_critics(obs_dim=obs_dim, **_critic_sizes(critic, env))
    return TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[VALUE_KEY])
