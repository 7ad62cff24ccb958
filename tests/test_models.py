import pytest
import torch

from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.models import (
    CentralizedCritic,
    CommNet,
    HybridActorNet,
    independent_critics,
    masked_policy,
    mean_of_others,
    mlp_actor_net,
)

J, F, A = 6, 7, 11


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def nets():
    return {
        "commnet": CommNet(n_agents=J, n_agent_inputs=F, n_agent_outputs=A),
        "mlp": mlp_actor_net(n_agent_inputs=F, n_agent_outputs=A, n_agents=J),
        "hybrid": HybridActorNet(n_agents=J, n_agent_inputs=F, n_agent_outputs=A),
    }


def test_mean_of_others_is_the_mean_over_the_other_agents():
    h = torch.randn(3, J, 5)
    expected = torch.stack([h[:, [k for k in range(J) if k != j]].mean(1) for j in range(J)], 1)
    assert torch.allclose(mean_of_others(h), expected, atol=1e-6)
    everyone = ~torch.eye(J, dtype=torch.bool).expand(3, J, J)
    assert torch.allclose(mean_of_others(h, everyone), expected, atol=1e-6)


@pytest.mark.parametrize("name", ["commnet", "mlp"])
def test_permutation_equivariance(name):
    net = nets()[name]
    x = torch.randn(4, J, F)
    perm = torch.randperm(J)
    assert torch.allclose(net(x[:, perm]), net(x)[:, perm], atol=1e-5)


def influence(net, k, x=None):
    """Which agents' outputs change when only agent k's input changes."""
    x = torch.randn(2, J, F) if x is None else x
    y = x.clone()
    y[:, k] += torch.randn(F) * 3
    return ((net(y) - net(x)).abs().amax((0, -1)) > 1e-6).tolist()


def test_commnet_talks_and_the_mlp_does_not():
    n = nets()
    assert influence(n["commnet"], 2) == [True] * J
    assert influence(n["mlp"], 2) == [j == 2 for j in range(J)]


def test_hybrid_talks_only_inside_its_commnet_half():
    hybrid = nets()["hybrid"]
    half = J // 2
    assert influence(hybrid, 0) == [j < half for j in range(J)]
    assert influence(hybrid, J - 1) == [j == J - 1 for j in range(J)]


def test_comm_range_cuts_communication_beyond_range():
    net = CommNet(n_agents=3, n_agent_inputs=F, n_agent_outputs=A, comm_range_m=1_000.0)
    obs = torch.randn(1, 3, F)
    position = torch.tensor([[[0.0, 0.0, 600.0], [500.0, 0.0, 600.0], [5_000.0, 0.0, 600.0]]])
    base = net(torch.cat([obs, position], -1))
    moved = obs.clone()
    moved[:, 0] += 3.0
    changed = (net(torch.cat([moved, position], -1)) - base).abs().amax(-1)[0] > 1e-6
    assert changed.tolist() == [True, True, False]  # agent 2 is 5 km away: out of range
    # Everyone in range again: agent 2 hears agent 0.
    near = position.clone()
    near[0, 2, 0] = 900.0
    base = net(torch.cat([obs, near], -1))
    changed = (net(torch.cat([moved, near], -1)) - base).abs().amax(-1)[0] > 1e-6
    assert changed.tolist() == [True, True, True]


def test_shapes_and_bad_inputs():
    for net in nets().values():
        assert net(torch.randn(5, 2, J, F)).shape == (5, 2, J, A)
    with pytest.raises(ValueError, match="expected inputs with shape\\[-2\\] = 6 agents"):
        nets()["commnet"](torch.randn(2, J + 1, F))
    with pytest.raises(ValueError, match="comm_steps = -1"):
        CommNet(n_agents=J, n_agent_inputs=F, n_agent_outputs=A, comm_steps=-1)
    with pytest.raises(ValueError, match="comm_range_m = 0"):
        CommNet(n_agents=J, n_agent_inputs=F, n_agent_outputs=A, comm_range_m=0)
    with pytest.raises(ValueError, match="n_agents >= 2"):
        HybridActorNet(n_agents=1, n_agent_inputs=F, n_agent_outputs=A)
    with pytest.raises(TypeError, match="takes no comm_range_m"):
        HybridActorNet(n_agents=J, n_agent_inputs=F, n_agent_outputs=A, comm_range_m=1_000.0)


def test_critics():
    critic = CentralizedCritic(state_dim=9, n_agents=J)
    value = critic(torch.randn(4, 3, 9))
    assert value.shape == (4, 3, J, 1)
    assert (value == value[..., :1, :]).all()  # one team value, broadcast
    iac = independent_critics(obs_dim=F, n_agents=J)
    x = torch.randn(4, 1, F).expand(4, J, F)  # same observation for everybody
    v = iac(x)
    assert v.shape == (4, J, 1) and not torch.allclose(v[:, 0], v[:, 1])  # per-agent parameters
    q = mlp_actor_net(n_agent_inputs=F, n_agent_outputs=A, n_agents=J, share_params=False)  # DQN's Q-networks
    q_values = q(torch.randn(4, 1, F).expand(4, J, F))
    assert q_values.shape == (4, J, A) and not torch.allclose(q_values[:, 0], q_values[:, 1])


def test_a_shared_independent_critic_is_one_network_for_every_agent():
    """critic=independent critic.share_params=true: V(o_j), each agent's value from its own observation."""
    from uam_torchrl.algorithms.networks import independent_critic
    from uam_torchrl.components import IndependentCriticConfig

    env = UAMEnv(EnvConfig(num_agents=J), num_envs=2, seed=0)
    shared = independent_critic(IndependentCriticConfig(share_params=True, hidden=32), env)
    separate = independent_critic(IndependentCriticConfig(hidden=32), env)
    size = env.obs_layout.size
    same = torch.randn(4, 1, size).expand(4, J, size)
    value = shared.module(same)
    assert value.shape == (4, J, 1) and torch.equal(value, value[:, :1].expand(4, J, 1))
    assert not torch.allclose(shared.module(torch.randn(4, J, size))[:, 0], value[:, 0])
    count = sum(p.numel() for p in shared.parameters())
    assert sum(p.numel() for p in separate.parameters()) == J * count


@pytest.mark.parametrize("name", ["commnet", "mlp", "hybrid"])
def test_masked_policies_never_emit_an_invalid_action(name):
    env = UAMEnv(EnvConfig(num_agents=J), num_envs=8, seed=0)
    net = {"commnet": CommNet, "hybrid": HybridActorNet}.get(name)
    if net is None:
        net = mlp_actor_net(n_agent_inputs=env.obs_layout.size, n_agent_outputs=A, n_agents=J)
    else:
        net = net(n_agents=J, n_agent_inputs=env.obs_layout.size, n_agent_outputs=A)
    with torch.no_grad():  # large logits: the mask, not the preference, must decide
        for p in net.parameters():
            p.mul_(20.0)
    policy = masked_policy(net, env.action_key)
    with torch.no_grad():
        rollout = env.rollout(150, policy=policy, break_when_any_done=False)
    mask, action = rollout["agents", "action_mask"], rollout["agents", "action"]
    assert mask.gather(-1, action[..., None]).all()
    assert torch.isfinite(rollout["agents", "action_log_prob"]).all()
    # The rollout crossed states where most actions are masked (aircraft on pads).
    assert (mask.sum(-1) <= 2).any()


def test_per_agent_mlp_computes_what_multi_agent_mlp_does():
    """The batched IAC critic is MultiAgentMLP(share_params=False) with the same weights."""
    from torchrl.modules import MultiAgentMLP

    from uam_torchrl.models import PerAgentMLP

    reference = MultiAgentMLP(
        n_agent_inputs=F,
        n_agent_outputs=2,
        n_agents=J,
        centralized=False,
        share_params=False,
        depth=2,
        num_cells=8,
        activation_class=torch.nn.ReLU,
    )
    batched = PerAgentMLP(in_features=F, out_features=2, n_agents=J, hidden=8, depth=2)
    weights = [value for key, value in sorted(reference.params.flatten_keys().items()) if key.endswith("weight")]
    biases = [value for key, value in sorted(reference.params.flatten_keys().items()) if key.endswith("bias")]
    with torch.no_grad():
        for k, (weight, bias) in enumerate(zip(weights, biases)):
            batched.weights[k].copy_(weight.transpose(-1, -2))
            batched.biases[k].copy_(bias.unsqueeze(-2))
    x = torch.randn(5, 3, J, F)
    torch.testing.assert_close(batched(x), reference(x))
    with pytest.raises(ValueError, match=f"shape\\[-2\\] = {J} agents"):
        batched(torch.randn(5, J + 1, F))
