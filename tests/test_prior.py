"""A rule prior (actor.prior=<rule>, models/prior.py): the untrained actor's most likely action is the
rule's, the logits are the network's plus β on the rule's action, RL moves the network and not the
rule, seeds trained together and resumed runs keep it, and what it cannot be is refused."""

from __future__ import annotations

import pytest
import torch
from conftest import FOUR_ITERATIONS, assert_stacked_step_is_each_seeds_own
from torchrl.envs.utils import ExplorationType, set_exploration_type

from uam_torchrl.algorithms import build_algorithm
from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.algorithms.stacked_td import StackedTD
from uam_torchrl.cli import compose_config, composed_run
from uam_torchrl.env import UAMEnv
from uam_torchrl.models import CommNet, HybridActorNet, mlp_actor_net
from uam_torchrl.models.actors import LOGITS_KEY
from uam_torchrl.models.prior import RulePriorNet, zero_output_layers
from uam_torchrl.seeds import Stream

TINY = [o for o in FOUR_ITERATIONS if not o.startswith("algo=")]
PRIOR = "actor.prior=greedy_local"


def _run(*overrides: str):
    cfg = compose_config([*TINY, *overrides])
    return composed_run(cfg)


@pytest.mark.parametrize(
    "overrides",
    [
        ["algo=commnet_mappo"],
        ["algo=commnet_ctde"],
        ["algo=hybrid"],
        ["algo=dnn"],
        ["algo=commnet_mappo", "actor.comm_range_m=20000"],  # the network also reads positions
    ],
)
def test_the_untrained_actor_acts_as_the_rule(overrides):
    """Most likely action = greedy_local's in every state of a rollout (its own states)."""
    run = _run(*overrides, PRIOR)
    env = UAMEnv(run.env, num_envs=2, seed=0)
    torch.manual_seed(0)
    policy = build_algorithm(run, env).policy
    rule = fixed_policy("greedy_local", env)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        rollout = env.rollout(60, policy=policy, break_when_any_done=False)
    wanted = rule(rollout.select(*rule.in_keys).clone())[env.action_key]
    assert torch.equal(rollout[env.action_key], wanted)
    assert rollout[env.action_key].unique().numel() > 2  # the rule did more than hold


def test_logits_are_the_networks_plus_beta_on_the_rules_action():
    run = _run("algo=commnet_mappo", PRIOR, "actor.prior_logit=2.5")
    env = UAMEnv(run.env, num_envs=2, seed=0)
    torch.manual_seed(0)
    algo = build_algorithm(run, env)
    prior = algo.actor_net
    assert isinstance(prior, RulePriorNet)
    with torch.no_grad():
        for parameter in prior.net.parameters():
            parameter.add_(0.1 * torch.randn_like(parameter))  # a network that adds something
        td = env.reset()
        logits = algo.policy.module[0](td.clone())[LOGITS_KEY]
        mask = td["agents", "action_mask"]
        observation = td["agents", "observation"]
        rule_action = fixed_policy("greedy_local", env).module(observation, mask)
        bonus = logits - prior.net(observation)
    expected = torch.nn.functional.one_hot(rule_action, bonus.shape[-1]).float() * 2.5
    torch.testing.assert_close(bonus, expected)


@pytest.mark.parametrize(
    "net,zeroed",
    [
        (CommNet(n_agents=3, n_agent_inputs=5, n_agent_outputs=4), {("decoder",)}),
        (HybridActorNet(n_agents=4, n_agent_inputs=5, n_agent_outputs=4), {("commnet", "decoder"), ("mlp", "6")}),
        (mlp_actor_net(n_agents=3, n_agent_inputs=5, n_agent_outputs=4), {("6",)}),
    ],
)
def test_only_the_output_layers_start_at_zero(net, zeroed):
    zero_output_layers(net)
    for key, parameter in net.params.items(True, True):
        assert bool((parameter == 0).all()) == (key[:-1] in zeroed), key
    assert torch.equal(net(torch.randn(2, net.n_agents, 5)), torch.zeros(2, net.n_agents, 4))


@pytest.mark.parametrize("algo", ["commnet_mappo", "commnet_ctde"])
def test_rl_moves_the_network_not_the_rule(algo):
    run = _run(f"algo={algo}", PRIOR)
    env = UAMEnv(run.env, num_envs=2, seed=0)
    torch.manual_seed(0)
    learner = build_algorithm(run, env)
    before = {name: p.detach().clone() for name, p in learner.actor_net.net.named_parameters()}
    rule_state = {name: b.clone() for name, b in learner.actor_net.rule.state_dict().items()}
    with torch.no_grad():
        batch = env.rollout(env.num_steps, policy=learner.policy, break_when_any_done=False)
    learner.update(batch)
    moved = [name for name, p in learner.actor_net.net.named_parameters() if not torch.equal(p, before[name])]
    assert len(moved) == len(before)  # every layer, the zeroed output layer first among them
    for name, value in learner.actor_net.rule.state_dict().items():
        assert torch.equal(value, rule_state[name])
    td = env.reset()  # after the update the logits are still the network's plus β on the rule's action
    with torch.no_grad():
        logits = learner.policy.module[0](td.clone())[LOGITS_KEY]
        observation, mask = td["agents", "observation"], td["agents", "action_mask"]
        bonus = logits - learner.actor_net.net(observation)
        rule_action = fixed_policy("greedy_local", env).module(observation, mask)
    expected = torch.nn.functional.one_hot(rule_action, bonus.shape[-1]).float() * run.actor.prior_logit
    torch.testing.assert_close(bonus, expected)


def test_seeds_stacked_step_with_a_prior_matches_each_seeds_own_step():
    """The stacked TD update of two seeds with a prior: one step's losses, diagnostics and
    gradients are each seed's own step's (its logits are the rule's alone at first: the losses
    alone would not see seeds mixed in the network)."""
    run = _run("algo=commnet_ctde", PRIOR)
    env = UAMEnv(run.env, num_envs=4, seed=[0, 1])
    algos, streams = [], []
    for seed in range(2):
        torch.manual_seed(seed)
        algos.append(build_algorithm(run, env))
        streams.append(Stream.current())
    with torch.no_grad():
        batch = env.rollout(env.num_steps, policy=algos[0].policy, break_when_any_done=False)
    columns = []
    for algo, stream, part in zip(algos, streams, batch.split(2)):
        with stream:
            columns.append(algo.draws(part))
    assert_stacked_step_is_each_seeds_own(StackedTD(algos), algos, columns)


def test_a_checkpoint_restores_the_prior_actor(tmp_path):
    run = _run("algo=commnet_mappo", PRIOR)
    env = UAMEnv(run.env, num_envs=2, seed=0)
    torch.manual_seed(0)
    trained = build_algorithm(run, env)
    with torch.no_grad():
        batch = env.rollout(env.num_steps, policy=trained.policy, break_when_any_done=False)
    trained.update(batch)
    state = trained.state_dict()
    assert not [key for key in state["actor"] if ".rule." in key]  # rebuilt from the env, not saved
    capacity = _run("algo=commnet_mappo", PRIOR, "env.capacity.stands=8", "env.capacity.fatos=2")  # another env's rule
    torch.manual_seed(1)
    restored = build_algorithm(capacity, UAMEnv(capacity.env, num_envs=2, seed=0))
    restored.load_state_dict(state)
    td = env.reset()
    with torch.no_grad():
        a = trained.policy.module[0](td.clone())[LOGITS_KEY]
        b = restored.policy.module[0](td.clone())[LOGITS_KEY]
    assert torch.equal(a, b)


@pytest.mark.parametrize(
    "overrides,match",
    [
        (
            ["algo=commnet_mappo", "actor.prior=greedy"],
            r"actor.prior = 'greedy' is not allowed; expected one of .*greedy_local",
        ),
        (["algo=commnet_mappo", "actor.prior=nobody"], r"actor.prior = 'nobody' is not allowed"),
        ([PRIOR, "algo=commnet_mappo", "actor.prior_logit=-1.0"], r"actor.prior_logit = -1.0 .*> 0"),
        ([PRIOR, "algo=dqn"], r"actor.prior = 'greedy_local' with trainer = 'dqn' is not allowed: .*expected"),
        (
            [PRIOR, "algo=commnet_mappo", "env.observation.nearest_vertiports=3"],
            r"actor.prior = 'greedy_local' is not allowed with env.observation.nearest_vertiports = 3: .*expected",
        ),
    ],
)
def test_impossible_priors_are_refused(overrides, match):
    with pytest.raises(ValueError, match=match):
        _run(*overrides)
