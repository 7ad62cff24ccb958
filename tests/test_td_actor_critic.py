"""The TD actor-critic's hand-vectorised step is TorchRL's A2CLoss with TD(0), and Algorithm 1's
schedule takes J gradient steps per finished episode."""

import pytest
import torch

from uam_torchrl.algorithms import build_algorithm
from uam_torchrl.components import (
    CentralizedCriticConfig,
    CommNetActorConfig,
    Components,
    HybridActorConfig,
    IndependentCriticConfig,
    MLPActorConfig,
    TDActorCriticConfig,
)
from uam_torchrl.env import GROUP, EnvConfig, UAMEnv


def td(**trainer) -> Components:
    """CommNet + the centralized critic under the TD actor-critic; on-policy and uncorrected (the
    paper's step) unless ``trainer`` says otherwise."""
    values = {"replay": False, "importance_weight_clip": None, **trainer}
    return Components(trainer=TDActorCriticConfig(**values))


def _collected(algo, env):
    batch = env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False)
    return algo.prepare(batch).reshape(-1)


@pytest.mark.parametrize(
    "critic,actor,entropy",
    [
        ("centralized", "commnet", 0.0),
        ("independent", "commnet", 0.01),
        ("centralized", "mlp", 0.0),
        ("centralized", "hybrid", 0.01),
    ],
)
def test_step_equals_torchrls_a2c_loss_with_td0(critic, actor, entropy):
    torch.manual_seed(0)
    env = UAMEnv(EnvConfig(episode_length_s=600.0), num_envs=3, seed=0)
    actors = {"commnet": CommNetActorConfig, "mlp": MLPActorConfig, "hybrid": HybridActorConfig}
    critics = {"centralized": CentralizedCriticConfig, "independent": IndependentCriticConfig}
    components = td(entropy_coeff=entropy)
    components.actor, components.critic = actors[actor](), critics[critic]()
    algo = build_algorithm(components, env)
    sample = _collected(algo, env)[torch.randperm(60)[:32]]
    reference = algo.reference_loss(env)

    expected_td = sample.clone()
    with torch.no_grad():
        reference.value_estimator(expected_td)
    expected = reference(expected_td)
    ours = algo.losses(sample.clone())
    assert torch.allclose(ours["advantage"], expected_td[GROUP, "advantage"], atol=1e-5)
    names = ["loss_objective", "loss_critic"] + (["loss_entropy"] if entropy else [])
    for name in names:
        assert torch.allclose(ours[name], expected[name], rtol=1e-5, atol=1e-6), name

    params = list(algo.policy.parameters()) + list(algo.critic.parameters())
    grads_expected = torch.autograd.grad(sum(expected[n] for n in names), params, allow_unused=True)
    grads_ours = torch.autograd.grad(sum(ours[n] for n in names), params, allow_unused=True)
    for a, b in zip(grads_ours, grads_expected):
        assert (a is None) == (b is None)
        if a is not None:
            assert torch.allclose(a, b, rtol=1e-4, atol=1e-6)


def test_algorithm_1_schedule_takes_j_updates_per_finished_episode():
    env = UAMEnv(EnvConfig(episode_length_s=300.0), num_envs=4, seed=0)
    config = td(replay=True, updates_per_episode=None, replay_batch_size=32)  # None: J per episode
    algo = build_algorithm(config, env)
    batch = env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False)
    algo.update(batch)
    assert algo.updates == 4 * env.num_agents
    assert len(algo.replay) == 4 * env.num_steps
    algo.update(batch)
    assert algo.updates == 2 * 4 * env.num_agents


def test_a_replayed_update_steps_on_its_draws_in_order_a_chunk_at_a_time():
    """The update gathers its mini-batches REPLAYED_STEPS steps at a time (less fresh memory): every
    step still gets the mini-batch that drawing them all at once gives, once and in order, also in
    the last, shorter chunk."""
    import copy

    from uam_torchrl.algorithms.base import REPLAYED_STEPS

    env = UAMEnv(EnvConfig(episode_length_s=300.0), num_envs=5, seed=0)  # 5 x J = 50 steps: 32 + 18
    algo = build_algorithm(td(replay=True, updates_per_episode=None, replay_batch_size=8), env)
    batch = env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False)
    twin = copy.deepcopy(algo)
    state = torch.get_rng_state()
    expected = twin.draws(batch.clone())
    steps = len(next(iter(expected.values())))
    assert steps == 5 * env.num_agents and steps % REPLAYED_STEPS  # the last chunk is shorter
    seen = []
    algo._step = lambda sample: seen.append(sample) or {"loss_actor": torch.zeros(())}
    torch.set_rng_state(state)
    algo.update(batch)
    assert len(seen) == steps
    for k, sample in enumerate(seen):
        for key, column in expected.items():
            assert torch.equal(sample[key], column[k]), (k, key)


def test_updates_per_episode_needs_the_replay():
    with pytest.raises(ValueError, match="trainer.updates_per_episode = 10 needs trainer.replay = true"):
        TDActorCriticConfig(replay=False, updates_per_episode=10).validate()


def test_td_lambda_one_stores_the_discounted_return_to_go():
    env = UAMEnv(EnvConfig(episode_length_s=300.0), num_envs=2, seed=0)
    config = td(replay=True, updates_per_episode=1, td_lambda=1.0, gamma=0.9)
    algo = build_algorithm(config, env)
    batch = env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False)
    algo.update(batch)
    stored = algo.replay[:]  # extended in collection order: env 0's steps, then env 1's
    reward = algo.prepare(batch.clone())["next", GROUP, "reward"]
    expected = torch.zeros_like(reward)
    running = torch.zeros_like(reward[:, 0])
    for t in reversed(range(env.num_steps)):  # the episode ends at T: nothing to bootstrap
        running = reward[:, t] + 0.9 * running
        expected[:, t] = running
    assert torch.allclose(stored[GROUP, "value_target"], expected.reshape(-1, *expected.shape[2:]), atol=1e-4)
    # The step learns from the stored return, not from r + γ V(s').
    sample = stored[:8]
    value = algo.critic.module(sample["state"])
    assert torch.allclose(algo.losses(sample)["advantage"], sample[GROUP, "value_target"] - value.detach())


def test_normalized_advantage_is_standardised_for_the_actor_only():
    env = UAMEnv(EnvConfig(episode_length_s=300.0), num_envs=2, seed=0)
    plain = build_algorithm(td(), env)
    torch.manual_seed(1)
    normalized = build_algorithm(td(normalize_advantage=True), env)
    normalized.actor_net.load_state_dict(plain.actor_net.state_dict())
    normalized.critic.load_state_dict(plain.critic.state_dict())
    sample = _collected(plain, env)[:16]
    a, b = plain.losses(sample.clone()), normalized.losses(sample.clone())
    assert torch.equal(a["loss_critic"], b["loss_critic"]) and torch.equal(a["advantage"], b["advantage"])
    adv = a["advantage"]
    standardised = (adv - adv.mean()) / adv.std()
    logits = plain.actor_net(sample[GROUP, "observation"]).masked_fill(~sample[GROUP, "action_mask"], torch.finfo().min)
    log_p = logits.log_softmax(-1).gather(-1, sample[GROUP, "action"][..., None])
    assert torch.allclose(b["loss_objective"], -(log_p * standardised).mean(), atol=1e-6)


def test_truncated_importance_weights_stop_pushing_actions_the_policy_no_longer_takes():
    env = UAMEnv(EnvConfig(episode_length_s=300.0), num_envs=2, seed=0)
    algo = build_algorithm(td(importance_weight_clip=1.0), env)
    plain = build_algorithm(td(), env)
    plain.actor_net.load_state_dict(algo.actor_net.state_dict())
    plain.critic.load_state_dict(algo.critic.state_dict())
    with torch.no_grad():
        sample = _collected(algo, env)[:16]
    # On-policy (μ = π) the weights are 1: the paper's step.
    assert torch.allclose(
        algo.losses(sample.clone())["loss_objective"], plain.losses(sample.clone())["loss_objective"], atol=1e-6
    )
    # A behaviour policy far likelier than π to take the action: weight π/μ, here e^-5.
    stale = sample.clone()
    stale[GROUP, "action_log_prob"] = stale[GROUP, "action_log_prob"] + 5.0
    ratio_loss = algo.losses(stale)["loss_objective"]
    assert torch.allclose(
        ratio_loss, plain.losses(sample.clone())["loss_objective"] * torch.exp(torch.tensor(-5.0)), rtol=1e-4, atol=1e-7
    )
    # A behaviour policy less likely than π: the weight is truncated at the clip.
    rare = sample.clone()
    rare[GROUP, "action_log_prob"] = rare[GROUP, "action_log_prob"] - 5.0
    assert torch.allclose(
        algo.losses(rare)["loss_objective"], plain.losses(sample.clone())["loss_objective"], atol=1e-6
    )


def test_a_checkpointed_replay_holds_only_its_transitions_and_refills_the_same_slots(tmp_path):
    from uam_torchrl.checkpoint import plain_to_tensordict

    env = UAMEnv(EnvConfig(episode_length_s=300.0), num_envs=2, seed=0)
    config = td(replay=True, replay_size=25, updates_per_episode=1, replay_batch_size=8)
    algo = build_algorithm(config, env)
    algo.update(env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False))  # 2·10 of 25 slots
    state = algo.replay_state_dict()
    assert "replay" not in algo.state_dict()
    assert state["transitions"]["batch_size"] == [2 * env.num_steps]  # stored as plain tensors (checkpoint.py)
    assert len(plain_to_tensordict(state["transitions"])) == 2 * env.num_steps

    torch.save(state, tmp_path / "small.pt")
    big = build_algorithm(
        td(replay=True, replay_size=50_000, updates_per_episode=1, replay_batch_size=8),
        env,
    )
    big.load_replay_state_dict(state)
    torch.save(big.replay_state_dict(), tmp_path / "big.pt")  # the capacity's unfilled slots are not saved
    assert (tmp_path / "big.pt").stat().st_size < 1.2 * (tmp_path / "small.pt").stat().st_size

    more = env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False)
    algo.update(more)  # wraps around: 40 transitions into 25 slots
    restored = build_algorithm(config, env)
    restored.load_replay_state_dict(algo.replay_state_dict())
    assert (restored.replay[:] == algo.replay[:]).all()
    extra = algo.prepare(more.clone()).reshape(-1)[:3].select(*algo.sample_keys)
    algo.replay.extend(extra.clone())
    restored.replay.extend(extra.clone())
    assert (restored.replay[:] == algo.replay[:]).all()  # the next write went to the same slots


def test_a_replay_larger_than_the_configured_one_is_refused():
    env = UAMEnv(EnvConfig(episode_length_s=300.0), num_envs=2, seed=0)
    config = td(replay=True, replay_size=50, updates_per_episode=1, replay_batch_size=8)
    algo = build_algorithm(config, env)
    algo.update(env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False))
    small = build_algorithm(td(replay=True, replay_size=5, updates_per_episode=1, replay_batch_size=2), env)
    with pytest.raises(ValueError, match="holds 20 transitions, more than trainer.replay_size = 5"):
        small.load_replay_state_dict(algo.replay_state_dict())


@pytest.mark.parametrize("trainer", [{}, {"replay": True, "updates_per_episode": 2, "replay_batch_size": 8}])
def test_an_update_logs_the_critics_explained_variance(trainer):
    from uam_torchrl.algorithms.base import explained_variance

    env = UAMEnv(EnvConfig(episode_length_s=300.0), num_envs=2, seed=0)
    algo = build_algorithm(td(**trainer), env)
    batch = env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False)
    logs = algo.update(batch)
    assert isinstance(logs["explained_variance"], float) and logs["explained_variance"] <= 1.0
    # The formula: 1 − Var(target − V)/Var(target) over the mini-batch, per agent, averaged over agents.
    target = torch.tensor([[1.0, 0.0], [2.0, 0.0], [3.0, 1.0]])
    assert explained_variance(target, target).item() == pytest.approx(1.0)
    mean = target.mean(0, keepdim=True).expand_as(target)
    assert explained_variance(target, mean).item() == pytest.approx(0.0, abs=1e-5)
    assert explained_variance(target, -target).item() == pytest.approx(-3.0, abs=1e-5)  # Var(2 target) = 4 Var(target)
