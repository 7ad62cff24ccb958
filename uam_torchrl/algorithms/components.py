"""The actor and critic groups' networks, built from their configs and the env's specs (no
dimension is written down: any EnvBase with the agent group's keys, see ``spec_sizes``)."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule

from uam_torchrl.algorithms.base import spec_sizes
from uam_torchrl.env import GROUP
from uam_torchrl.models import CentralizedCritic, CommNet, HybridActorNet, independent_critics, mlp_actor_net

VALUE_KEY = (GROUP, "state_value")


def actor_network(actor, env) -> torch.nn.Module:
    """Logits (or DQN's Q-values) per agent and action, (..., J, A), from ("agents", "observation")."""
    sizes = spec_sizes(env)
    common = dict(
        n_agents=sizes.num_agents,
        n_agent_inputs=sizes.obs_dim,
        n_agent_outputs=sizes.num_actions,
        hidden=actor.hidden,
        device=env.device,
    )
    if actor.name == "commnet":
        return CommNet(comm_steps=actor.comm_steps, comm_range_m=actor.comm_range_m, **common)
    if actor.name == "hybrid":
        return HybridActorNet(comm_steps=actor.comm_steps, **common)
    if actor.name == "mlp":
        return mlp_actor_net(depth=actor.depth, share_params=actor.share_params, **common)
    raise ValueError(f"actor = {actor.name!r} has no network; expected 'commnet', 'hybrid' or 'mlp'")


def critic_module(critic, env) -> TensorDictModule:
    """V per agent, (..., J, 1), at ``VALUE_KEY``."""
    sizes = spec_sizes(env)
    common = dict(n_agents=sizes.num_agents, hidden=critic.hidden, depth=critic.depth, device=env.device)
    if critic.name == "centralized":
        if sizes.state_dim is None:
            raise ValueError(
                "critic = 'centralized' needs a global \"state\" in the env's observation spec "
                "(TorchRL's PettingZooWrapper: return_state=True)"
            )
        return TensorDictModule(CentralizedCritic(state_dim=sizes.state_dim, **common), ["state"], [VALUE_KEY])
    if critic.name == "independent":
        net = independent_critics(obs_dim=sizes.obs_dim, **common)
        return TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[VALUE_KEY])
    raise ValueError(f"critic = {critic.name!r} has no network; expected 'centralized' or 'independent'")
