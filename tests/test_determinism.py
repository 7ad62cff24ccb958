import torch

from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.actions import random_valid_action


def rollout(seed, steps=40, num_envs=4, policy_seed=0, **config):
    env = UAMEnv(EnvConfig(**config), num_envs=num_envs, seed=seed)
    generator = torch.Generator().manual_seed(policy_seed)

    def policy(td):
        td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
        return td

    return env.rollout(steps, policy=policy, break_when_any_done=False)


def test_seeded_rollouts_are_reproducible_and_seeds_differ():
    a, b = rollout(seed=7), rollout(seed=7)
    assert (a == b).all()
    c = rollout(seed=8)
    assert not torch.equal(a["next", "info", "passengers_arrived"], c["next", "info", "passengers_arrived"])


def test_set_seed_restarts_the_random_stream():
    env = UAMEnv(num_envs=3, seed=1)
    first = env.reset()["info", "passengers_arrived"].clone()
    env.set_seed(1)
    again = env.reset()["info", "passengers_arrived"]
    assert torch.equal(first, again)
    other = UAMEnv(num_envs=3, seed=2).reset()["info", "passengers_arrived"]
    assert not torch.equal(first, other)


def test_random_initial_pads_depend_on_the_seed():
    a = UAMEnv(EnvConfig(initial_pads="random"), num_envs=8, seed=0).reset()
    b = UAMEnv(EnvConfig(initial_pads="random"), num_envs=8, seed=0).reset()
    c = UAMEnv(EnvConfig(initial_pads="random"), num_envs=8, seed=5).reset()
    pos = ("agents", "info", "position_m")
    assert torch.equal(a[pos], b[pos]) and not torch.equal(a[pos], c[pos])


def test_partial_reset_touches_only_the_masked_environments():
    env = UAMEnv(num_envs=4, seed=0)
    generator = torch.Generator().manual_seed(0)
    td = env.reset()
    for _ in range(15):
        td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
        _, td = env.step_and_maybe_reset(td)
    before = td.clone()
    queue_before = env.queues.count.clone()
    td["_reset"] = torch.tensor([[True], [False], [True], [False]])
    after = env.reset(td)
    keep = torch.tensor([1, 3])
    fresh = torch.tensor([0, 2])
    for key in (
        ("agents", "observation"),
        ("agents", "action_mask"),
        "state",
        ("agents", "info", "position_m"),
        ("agents", "info", "energy_used_kwh"),
        ("info", "passengers_arrived"),
    ):
        assert torch.equal(after[key][keep], before[key][keep]), key
    assert torch.equal(env.queues.count[keep], queue_before[keep])
    assert (after["agents", "observation"][fresh][..., env.obs_layout["time_left"]] == 1.0).all()
    assert (after["agents", "info", "energy_used_kwh"][fresh] == 0).all()
    assert (after["agents", "info", "energy_kwh"][fresh] == 150.0).all()
    assert (before["agents", "info", "energy_used_kwh"][fresh] > 0).any()
    # The untouched environments step on from where they were.
    assert (env.t[keep] == 15).all() and (env.t[fresh] == 0).all()


def test_returned_tensordicts_are_not_modified_by_later_steps():
    """The env keeps no view into what it handed out (replay buffers store these tensors)."""
    env = UAMEnv(num_envs=2, seed=0)
    generator = torch.Generator().manual_seed(0)
    handed_out = [env.reset()]
    copies = [handed_out[0].clone()]
    td = handed_out[0].clone()
    for _ in range(5):
        td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
        _, td = env.step_and_maybe_reset(td)
        handed_out.append(td)
        copies.append(td.clone())
    td["_reset"] = torch.tensor([[True], [False]])
    env.reset(td.clone())
    env.reset()
    for original, copy in zip(handed_out, copies):
        # TorchRL itself writes the next action and "next" into the input tensordict; nothing else changes.
        keys = [k for k in copy.keys(True, True) if k != ("agents", "action") and k[0] != "next"]
        for key in keys:
            assert torch.equal(original[key], copy[key]), key
