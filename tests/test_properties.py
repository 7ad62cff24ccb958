"""Invariants that hold for any valid action sequence, seed and demand (hypothesis)."""

import torch
from hypothesis import given
from hypothesis import strategies as st

from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.env import NUM_ACTIONS, EnvConfig, UAMEnv
from uam_torchrl.env.config import DemandConfig
from uam_torchrl.env.invariants import InvariantChecker


def biased_valid_action(mask, preference, generator):
    """Random valid action, with per-action preference weights so that rare events (landing) happen."""
    scores = torch.rand(mask.shape, generator=generator) * preference * mask
    return scores.argmax(-1)


@given(
    seed=st.integers(0, 2**31 - 1),
    policy_seed=st.integers(0, 2**31 - 1),
    demand_scale=st.sampled_from([0.0, 1.0, 8.0]),
    preference=st.lists(st.floats(0.05, 1.0), min_size=NUM_ACTIONS, max_size=NUM_ACTIONS),
    obs_mode=st.sampled_from(["pomdp", "fomdp"]),
    purposeful=st.sampled_from([0.0, 0.5, 0.9]),
)
def test_invariants_over_random_valid_rollouts(seed, policy_seed, demand_scale, preference, obs_mode, purposeful):
    """``purposeful`` is the share of agents following the greedy dispatcher each step; the rest act at random."""
    config = EnvConfig(
        obs_mode=obs_mode, demand=DemandConfig(demand_scale=demand_scale, queue_capacity=16), episode_length_s=1800.0
    )
    env = UAMEnv(config, num_envs=3, seed=seed)
    generator = torch.Generator().manual_seed(policy_seed)
    weights = torch.tensor(preference)
    dispatcher = fixed_policy("greedy", env)
    check = InvariantChecker(env)  # docs/environment.md Section 14
    td = env.reset()
    assert check.observation(td) == []
    served = 0.0
    for _ in range(70):  # crosses one automatic reset (60 steps per episode)
        action = biased_valid_action(td["agents", "action_mask"], weights, generator)
        chosen = torch.rand(action.shape, generator=generator) < purposeful
        td["agents", "action"] = torch.where(chosen, dispatcher(td.clone())["agents", "action"], action)
        out, td = env.step_and_maybe_reset(td)
        assert check.transition(out, out["next"]) == []
        assert check.observation(td) == []
        served = served + out["next", "info", "passengers_served"].sum()
    if purposeful > 0 and demand_scale > 0:
        assert served > 0, "the rollout delivered nobody: alighting went untested"
