import pytest
import torch

from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.models import (
    CentralizedCritic,
    CommNet,
    HybridActorNet,
    PerAgentMLP,
    independent_critics,
    masked_entropy,
    masked_log_softmax,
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


def _concatenated_commnet(core, inputs):
    """CommNetCore's forward as the paper writes it: every layer on [h, mean of the others' h]."""
    h = core.activation(core.encoder(inputs))
    for layer in core.communicate:
        h = core.activation(layer(torch.cat([h, mean_of_others(h)], -1)))
    return core.decoder(h)


@pytest.mark.parametrize("n_agents", [1, 2, 6])
def test_commnet_with_the_mean_folded_into_its_weights_computes_the_concatenated_form(n_agents):
    net = CommNet(n_agents=n_agents, n_agent_inputs=F, n_agent_outputs=A)
    core = net._empty_net
    net.params.to_module(core, return_swap=False)
    x = torch.randn(5, n_agents, F)
    grads = []
    for forward in (core, lambda inputs: _concatenated_commnet(core, inputs)):
        core.zero_grad()
        out = forward(x)
        (out * torch.linspace(-1, 1, A)).sum().backward()
        grads.append((out.detach(), [p.grad.clone() for p in core.parameters()]))
    (folded, folded_grads), (written, written_grads) = grads
    assert torch.allclose(folded, written, atol=1e-6)
    for got, expected in zip(folded_grads, written_grads):
        assert torch.allclose(got, expected, rtol=1e-5, atol=1e-6)


def test_masked_log_softmax_and_entropy_over_the_valid_actions():
    logits = (torch.randn(64, J, A) * 40).requires_grad_(True)  # some valid logits far below the top
    mask = torch.rand(64, J, A) < 0.4
    mask[..., 3] = True
    log_p = masked_log_softmax(logits, mask)
    lowest = torch.finfo(log_p.dtype).min
    assert (log_p[~mask] == lowest).all()  # probability 0, as MaskedCategorical's
    valid = logits.masked_fill(~mask, float("-inf"))
    expected = torch.log_softmax(valid, -1)
    assert torch.allclose(log_p[mask], expected[mask], atol=1e-5)
    probs = expected.exp()
    expected_entropy = -(probs * expected.masked_fill(~mask, 0)).sum(-1)
    entropy = masked_entropy(log_p, mask)
    assert torch.allclose(entropy, expected_entropy, atol=1e-5)
    (grad,) = torch.autograd.grad((log_p[..., 3] + entropy).sum(), logits)
    reference = logits.detach().requires_grad_(True)
    ref_log_p = torch.log_softmax(reference.masked_fill(~mask, float("-inf")), -1)
    ref_entropy = -(ref_log_p.exp() * ref_log_p.masked_fill(~mask, 0)).sum(-1)
    (expected_grad,) = torch.autograd.grad((ref_log_p[..., 3] + ref_entropy).sum(), reference)
    assert torch.allclose(grad, expected_grad, atol=1e-5)
    assert (grad[~mask] == 0).all()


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


class _FirstValid(torch.nn.Module):
    """A rule for a prior: each agent's first valid action."""

    def forward(self, observation, mask):
        return mask.int().argmax(-1)


def _prior(net):
    from uam_torchrl.models.prior import RulePriorNet

    return RulePriorNet(net, _FirstValid(), 2.0, start_at_zero=False)


@pytest.mark.parametrize(
    "build",
    [
        lambda: CommNet(n_agents=J, n_agent_inputs=F, n_agent_outputs=A),
        lambda: CommNet(n_agents=J, n_agent_inputs=F, n_agent_outputs=A, comm_range_m=0.5),
        lambda: HybridActorNet(n_agents=J, n_agent_inputs=F, n_agent_outputs=A),
        lambda: mlp_actor_net(n_agent_inputs=F, n_agent_outputs=A, n_agents=J),
        lambda: _prior(CommNet(n_agents=J, n_agent_inputs=F, n_agent_outputs=A)),
        lambda: CentralizedCritic(state_dim=F, n_agents=J, hidden=16),
        lambda: PerAgentMLP(in_features=F, out_features=1, n_agents=J, hidden=8),
    ],
    ids=["commnet", "commnet_ranged", "hybrid", "mlp", "commnet_prior", "centralized_critic", "per_agent_mlp"],
)
def test_a_network_over_seeds_is_each_seeds_own_network(build):
    """over_seeds: three seeds' networks as one, each seed's outputs and gradients its own to 1e-6,
    with nn.Linear weights kept (S, in, out) and other parameters (PerAgentMLP's) vmapped; the
    seeds' networks as the stacked TD step takes them (stacked_td._plain)."""
    from uam_torchrl.algorithms.stacked_td import _plain
    from uam_torchrl.models.prior import RulePriorNet
    from uam_torchrl.models.seeds import SeedsLinear, linear_weights, over_seeds

    seeds = [_plain(build()) for _ in range(3)]
    linear = linear_weights(seeds[0])
    names = [name for name, _ in seeds[0].named_parameters()]
    params = {}
    for name in names:
        stacked = torch.stack([dict(net.named_parameters())[name].detach() for net in seeds])
        params[name] = (stacked.mT.contiguous() if name in linear else stacked).requires_grad_(True)
    together = over_seeds(seeds[0], params)
    assert any(isinstance(m, SeedsLinear) for m in together.modules()) == bool(linear)
    assert not list(together.parameters())  # the stack's parameters are ``params``, none of seed 0's
    batch = (4, 2) if isinstance(seeds[0], CentralizedCritic) else (4, 2, J)
    inputs = [torch.randn(3, *batch, F)]
    if getattr(getattr(seeds[0], "core", None), "comm_range_m", None) is not None:
        inputs.append(torch.rand(3, *batch, 3))  # positions in a unit cube: some in range, some not
    if isinstance(seeds[0], RulePriorNet):
        inputs.append(torch.rand(3, *batch, A) > 0.3)  # the action mask
    out = together(*inputs)
    weights = torch.linspace(-1, 1, out.shape[-1])
    (out * weights).sum().backward()
    for s, net in enumerate(seeds):
        own = net(*[x[s] for x in inputs])
        torch.testing.assert_close(out[s], own, rtol=1e-6, atol=1e-6)
        (own * weights).sum().backward()
        for name, parameter in net.named_parameters():
            grad = params[name].grad[s]
            torch.testing.assert_close(grad.mT if name in linear else grad, parameter.grad, rtol=1e-5, atol=1e-6)


def test_a_network_with_buffers_is_not_stacked_over_seeds():
    from uam_torchrl.models.seeds import linear, over_seeds

    net = torch.nn.BatchNorm1d(F)
    with pytest.raises(ValueError, match=r"holds buffers \['running_mean', 'running_var', 'num_batches_tracked'\]"):
        over_seeds(net, {name: p.unsqueeze(0) for name, p in net.named_parameters()})
    with pytest.raises(ValueError, match=r"inputs of shape \(2, 5, 7\) for 3 seeds' layers"):
        linear(torch.randn(2, 5, F), torch.randn(3, A, F), torch.randn(3, A))
