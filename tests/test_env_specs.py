import pytest
import torch
from conftest import DEVICES
from torchrl.envs.utils import check_env_specs

from uam_torchrl.env import AGENT_COUNTERS, EPISODE_COUNTERS, NUM_ACTIONS, EnvConfig, UAMEnv


@pytest.mark.parametrize("num_envs", [1, 8])
@pytest.mark.parametrize("obs_mode", ["pomdp", "fomdp"])
def test_torchrl_check_env_specs(num_envs, obs_mode):
    env = UAMEnv(EnvConfig(obs_mode=obs_mode), num_envs=num_envs, seed=0)
    check_env_specs(env, seed=0)


def test_keys_and_shapes():
    b, j = 3, 10
    env = UAMEnv(num_envs=b, seed=0)
    assert env.batch_size == torch.Size([b])
    assert env.action_key == ("agents", "action")
    assert env.reward_key == ("agents", "reward")
    assert set(env.done_keys) == {"done", "terminated", "truncated"}
    td = env.rollout(3)
    assert td["agents", "observation"].shape == (b, 3, j, env.obs_layout.size)
    assert td["agents", "action_mask"].shape == (b, 3, j, NUM_ACTIONS)
    assert td["agents", "action_mask"].dtype == torch.bool
    assert td["agents", "action"].shape == (b, 3, j)
    assert td["next", "agents", "reward"].shape == (b, 3, j, 1)
    assert td["state"].shape == (b, 3, env.state_layout.size)
    for key in ("done", "terminated", "truncated"):
        assert td["next", key].shape == (b, 3, 1)
    for name in AGENT_COUNTERS:
        assert td["next", "agents", "info", name].shape == (b, 3, j)
    assert td["next", "agents", "info", "position_m"].shape == (b, 3, j, 3)
    for name in EPISODE_COUNTERS:
        assert td["next", "info", name].shape == (b, 3)
    # The paper's setting: 11 actions, 41 local observations, 166 state entries (docs/environment.md).
    assert (NUM_ACTIONS, env.obs_layout.size, env.state_layout.size) == (11, 41, 166)


def test_layout_follows_the_config():
    env = UAMEnv(EnvConfig(num_agents=4), num_envs=1, seed=0)
    assert env.obs_layout["aircraft_distance"] == slice(3, 6)
    assert env.obs_layout.size == 3 + 3 + 5 + 4 * 5 + 4
    assert env.state_layout.size == 4 + 4 * 5 + 4 * 4 + 4 * 3 + 4 * 3 + 5 + 1
    assert env.observation_spec["agents", "observation"].shape == (1, 4, env.obs_layout.size)


def test_episode_ends_after_T_and_resets():
    env = UAMEnv(EnvConfig(episode_length_s=300.0), num_envs=2, seed=0)  # 10 steps
    td = env.rollout(25, break_when_any_done=False)
    done = td["next", "done"][..., 0]
    assert done[:, 9].all() and done[:, 19].all()
    assert not done[:, :9].any() and not done[:, 10:19].any()
    assert td["next", "terminated"][..., 0].equal(done)
    assert not td["next", "truncated"].any()
    # After the automatic reset the counters start again from zero.
    assert (td["next", "agents", "info", "energy_used_kwh"][:, 9] > 0).any()
    assert (td["agents", "info", "energy_used_kwh"][:, 10] == 0).all()
    assert (td["info", "passengers_served"][:, 10] == 0).all()
    assert (td["agents", "observation"][:, 10, :, env.obs_layout["time_left"]] == 1.0).all()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_runs_on_cuda():
    env = UAMEnv(num_envs=4, device="cuda", seed=0)
    td = env.rollout(5)
    assert td.device.type == "cuda" and td["agents", "observation"].is_cuda
    check_env_specs(env, seed=0)


@pytest.mark.parametrize("compiled", [False, True], ids=["eager", "compiled"])
@pytest.mark.parametrize("device", DEVICES)
def test_every_operation_on_holds_every_invariant_on_each_device(device, compiled):
    """env=operations (reserve, vertiport capacity, charging curve, demand by time of day) on 64
    environments through two automatic resets, random valid actions: the specs hold, and every
    invariant of docs/environment.md §14 after every step, eager and compiled (Inductor: C++ on a
    CPU, Triton on a GPU). Batteries start half full, so that within the 10-minute episodes aircraft
    reach their reserve: the rules those invariants guard are met, not just off the path (diversions,
    emergency landings, charger queues and FATO waits are counted above zero; with full batteries
    random flight diverts no one in 20 steps)."""
    from uam_torchrl.cli import compose_config, composed_run
    from uam_torchrl.env import compile as step_compile
    from uam_torchrl.env.actions import random_valid_action
    from uam_torchrl.env.invariants import InvariantChecker

    if compiled and step_compile.unavailable_reason(torch.device(device)) is not None:
        pytest.skip(step_compile.unavailable_reason(torch.device(device)))
    overrides = ["env=operations", "env.episode_length_s=600", "env.battery.initial_soc=0.5", f"env.compile={compiled}"]
    config = composed_run(compose_config(overrides)).env
    env = UAMEnv(config, num_envs=64, device=device, seed=0)
    check_env_specs(env, seed=0)
    check = InvariantChecker(env)
    generator = torch.Generator(device=device).manual_seed(0)
    td, episodes_ended = env.reset(), 0
    engaged = dict.fromkeys(("diversions", "emergency_landings", "charger_wait_steps", "fato_waits"), 0.0)
    assert check.observation(td) == []
    for _ in range(2 * env.num_steps + 3):
        td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
        out, td = env.step_and_maybe_reset(td)
        assert check.transition(out, out["next"]) == []
        assert check.observation(td) == []  # after the automatic resets too
        ended = out["next", "done"].reshape(64, -1)[:, 0]
        episodes_ended += int(ended.sum())
        for name in engaged:  # each finished episode's totals
            engaged[name] += float(out["next", "agents", "info", name][ended].sum())
    assert episodes_ended == 2 * 64
    assert all(count > 0 for count in engaged.values()), engaged
    assert env.compiled == compiled  # a compile that fails falls back to eager: not this test's case
    assert td["agents", "observation"].device.type == torch.device(device).type
