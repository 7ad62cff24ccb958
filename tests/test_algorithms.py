import warnings

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from uam_torchrl.algorithms import build_algorithm
from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.components import (
    Components,
    DQNConfig,
    GreedyActorConfig,
    MLPActorConfig,
    NoCriticConfig,
    NoTrainerConfig,
    RandomActorConfig,
)
from uam_torchrl.config import EvalConfig
from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.config import SPEC_V1_RULES
from uam_torchrl.evaluate import run_episodes, summarize


def test_greedy_dispatcher_serves_passengers_and_keeps_the_fleet():
    env = UAMEnv(num_envs=1, seed=0)
    results = {}
    for name, actor in (("greedy", GreedyActorConfig()), ("monte_carlo", RandomActorConfig())):
        policy = build_algorithm(Components(NoTrainerConfig(), actor, NoCriticConfig()), env).policy
        assert type(policy.module) is type(fixed_policy(actor.name, env).module)
        raw = run_episodes(policy, EnvConfig(), EvalConfig(episodes=8, num_envs=8))
        results[name] = summarize(raw, algo=name, obs="pomdp", seed=0)
    assert results["greedy"]["services_per_episode"] > 10 * max(1.0, results["monte_carlo"]["services_per_episode"])
    assert results["greedy"]["min_soc"] > 0  # it never runs a battery empty
    # Random flying drains the batteries: to 0 kWh by default (nothing is lost at 0 kWh, the paper's
    # equation), and under the first rules that loses the aircraft.
    assert results["monte_carlo"]["min_soc"] < 0.05
    raw = run_episodes(policy, EnvConfig(**SPEC_V1_RULES), EvalConfig(episodes=8, num_envs=8))
    assert summarize(raw, algo="monte_carlo", obs="pomdp", seed=0)["aircraft_lost_per_episode"] > 5


# Services per episode of the rules on one fixed small evaluation: the default rules (POMDP), the 8
# episodes of eval.seed 2023 in 8 environments, measured (the same with ATen's scalar and AVX2
# kernels). Across these episodes services vary by sigma = 6.5 (greedy) and 9.0 (greedy_local) an
# episode. A decision that another CPU's float rounding flipped would change the rest of its episode,
# as much as drawing another episode: 2 sigma / 8 = 2.2 % and 2.7 % of the mean. 3 % allows that for
# one episode of the eight; a broken rule moves them all (to 0 with the destination by argmin, to
# 41 and 65 with no charging threshold). The clauses one at a time: tests/test_rules_greedy.py.
RULE_SERVICES = {"greedy": 74.625, "greedy_local": 83.75}
SERVICES_RTOL = 0.03


@pytest.mark.parametrize("rule", sorted(RULE_SERVICES))
def test_the_rules_serve_as_measured_on_a_fixed_evaluation(rule):
    config = EnvConfig()
    policy = fixed_policy(rule, UAMEnv(config, num_envs=1, seed=0))
    raw = run_episodes(policy, config, EvalConfig(episodes=8, num_envs=8))
    services = raw["services"].sum(-1).mean().item()
    assert services == pytest.approx(RULE_SERVICES[rule], rel=SERVICES_RTOL)


def test_dqn_explores_only_valid_actions_and_anneals_epsilon():
    env = UAMEnv(num_envs=4, seed=0)
    config = Components(
        DQNConfig(epsilon_init=0.9, epsilon_end=0.1, epsilon_decay=0.1, updates_per_batch=3, replay_batch_size=8),
        MLPActorConfig(share_params=False),
        NoCriticConfig(),
    )
    algo = build_algorithm(config, env)
    with set_exploration_type(ExplorationType.RANDOM):
        rollout = env.rollout(60, policy=algo.policy, break_when_any_done=False)
    mask, action = rollout["agents", "action_mask"], rollout["agents", "action"]
    assert mask.gather(-1, action[..., None]).all()
    logs = algo.update(rollout)
    assert logs["epsilon"] == pytest.approx(0.9 - 3 * 0.1, abs=1e-6)
    with set_exploration_type(ExplorationType.DETERMINISTIC):  # greedy: the masked argmax of Q
        td = algo.policy(env.reset())
    q = td["agents", "action_value"].masked_fill(~td["agents", "action_mask"], -torch.inf)
    assert torch.equal(td["agents", "action"], q.argmax(-1))


def _one_batch(algo, env):
    with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():  # as the collector gathers it
        return env.rollout(env.num_steps, policy=algo.policy, break_when_any_done=False)


def test_ppo_logs_approx_kl_clip_fraction_and_explained_variance():
    from uam_torchrl.components import CentralizedCriticConfig, CommNetActorConfig, PPOConfig

    torch.manual_seed(0)
    env = UAMEnv(EnvConfig(episode_length_s=600.0), num_envs=2, seed=0)
    algo = build_algorithm(Components(PPOConfig(ppo_epochs=2), CommNetActorConfig(), CentralizedCriticConfig()), env)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        logs = algo.update(_one_batch(algo, env))
    # the advantage is standardised over the agents too, on purpose: TorchRL's warning is not shown
    assert not [w for w in caught if "advantage normalization" in str(w.message)]
    assert {"approx_kl", "clip_fraction", "explained_variance", "loss_actor", "loss_critic"} <= logs.keys()
    assert all(isinstance(logs[name], float) for name in ("approx_kl", "clip_fraction", "explained_variance"))
    assert torch.isfinite(torch.tensor(logs["approx_kl"]))
    assert 0.0 <= logs["clip_fraction"] <= 1.0
    assert logs["explained_variance"] <= 1.0
