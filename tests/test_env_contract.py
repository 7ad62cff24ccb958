"""What UAMEnv accepts as actions and resets, and what it refuses with a message that names it."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from uam_torchrl.env import GROUP, NUM_ACTIONS, Action, EnvConfig, UAMEnv
from uam_torchrl.env.actions import random_valid_action

SHORT = EnvConfig(episode_length_s=300.0)  # 10 steps


def _env_and_td(num_envs: int = 3):
    env = UAMEnv(SHORT, num_envs=num_envs, seed=0)
    return env, env.reset()


def _with_action(td, action):
    td = td.clone()
    td.set((GROUP, "action"), action)
    return td


def test_one_hots_of_any_dtype_act_like_their_indices():
    env, td = _env_and_td()
    index = random_valid_action(td[GROUP, "action_mask"], torch.Generator().manual_seed(1))
    expected = UAMEnv(SHORT, num_envs=3, seed=0)
    expected.reset()
    reference = expected.step(_with_action(td, index))["next", GROUP, "observation"]
    for dtype in (torch.bool, torch.long, torch.float32):
        again = UAMEnv(SHORT, num_envs=3, seed=0)
        again.reset()
        one_hot = torch.nn.functional.one_hot(index, NUM_ACTIONS).to(dtype)
        assert torch.equal(again.step(_with_action(td, one_hot))["next", GROUP, "observation"], reference), dtype


@pytest.mark.parametrize(
    "make,error,message",
    [
        (lambda b, j: torch.full((b, j), 3.7), TypeError, r"dtype torch.float32; action indices must be integers"),
        (
            lambda b, j: torch.zeros(b, j, dtype=torch.bool),
            TypeError,
            r"dtype torch.bool; action indices must be integers",
        ),
        (lambda b, j: torch.full((b, j, NUM_ACTIONS), float("nan")), ValueError, r"holds NaN"),
        (lambda b, j: torch.full((b, j, NUM_ACTIONS), 0.5), ValueError, r"is not a one-hot"),
        (lambda b, j: torch.ones(b, j, NUM_ACTIONS, dtype=torch.long), ValueError, r"is not a one-hot"),
        (
            lambda b, j: torch.full((b, j), NUM_ACTIONS),
            ValueError,
            rf"holds {NUM_ACTIONS}; allowed action indices are 0..10",
        ),
    ],
)
def test_bad_actions_are_refused_by_name(make, error, message):
    env, td = _env_and_td()
    with pytest.raises(error, match=message):
        env.step(_with_action(td, make(env.num_envs, env.num_agents)))


def test_a_missing_action_is_named():
    env, td = _env_and_td()
    with pytest.raises(KeyError, match=r"step\(\) needs \('agents', 'action'\)"):
        env.step(td.exclude((GROUP, "action")))


def test_stepping_a_finished_environment_raises_and_step_and_maybe_reset_goes_on():
    env, td = _env_and_td(2)
    hold = torch.zeros(2, env.num_agents, dtype=torch.long)
    for _ in range(env.num_steps):
        td = env.step(_with_action(td, hold))["next"]
    assert td["done"].all()
    with pytest.raises(RuntimeError, match=r"finished sub-environments \[0, 1\]: reset them first"):
        env.step(_with_action(td, hold))
    env, td = _env_and_td(2)
    for _ in range(env.num_steps + 3):  # TorchRL's way across the boundary: step, then reset what finished
        out, td = env.step_and_maybe_reset(_with_action(td, hold))
    assert torch.equal(td["state"][:, env.state_layout["time_left"]], torch.full((2, 1), 1 - 3 / env.num_steps))


def test_a_reset_only_tensordict_for_a_partial_reset_is_refused_with_the_right_call():
    env, td = _env_and_td(2)
    td = env.step(_with_action(td, torch.zeros(2, env.num_agents, dtype=torch.long)))["next"]
    with pytest.raises(ValueError, match=r"a partial reset .* needs the current tensordict: td.set\(\"_reset\""):
        env.reset(TensorDict({"_reset": torch.tensor([[True], [False]])}, [2]))
    td.set("_reset", torch.tensor([[True], [False]]))
    out = env.reset(td)  # the right call: the env not reset keeps its observation and mask
    assert torch.equal(out[GROUP, "observation"][1], td[GROUP, "observation"][1])
    assert torch.equal(out[GROUP, "action_mask"][1], td[GROUP, "action_mask"][1])
    assert env.reset(TensorDict({"_reset": torch.tensor([[True], [True]])}, [2]))[GROUP, "action_mask"].any()


def test_a_step_takes_its_mask_from_its_input():
    env, td = _env_and_td(2)
    take_off = torch.full((2, env.num_agents), int(Action.TAKE_OFF))
    assert td[GROUP, "action_mask"][..., Action.TAKE_OFF].all()  # every aircraft starts on a pad, charged
    narrowed = td.clone()
    narrowed[GROUP, "action_mask"][0, :, Action.TAKE_OFF] = False  # env 0 forbids take-off
    out = env.step(_with_action(narrowed, take_off))["next"]
    assert (out[GROUP, "info", "position_m"][0, :, 2] == 0).all()  # carried out as HOLD: still on the pads
    assert (out[GROUP, "info", "position_m"][1, :, 2] > 0).all()  # env 1 took off


def test_a_given_mask_cannot_allow_what_the_state_forbids_and_a_missing_one_is_the_envs_own():
    env, td = _env_and_td(2)
    land = torch.full((2, env.num_agents), int(Action.LAND))  # on a pad: landing is not allowed
    widened = _with_action(td, land)
    widened[GROUP, "action_mask"] = torch.ones_like(widened[GROUP, "action_mask"])
    reference = UAMEnv(SHORT, num_envs=2, seed=0)
    reference.reset()
    hold = reference.step(_with_action(td, torch.zeros_like(land)))["next"]
    assert (env.step(widened)["next"] == hold).all()  # the invalid landing became HOLD
    without = UAMEnv(SHORT, num_envs=2, seed=0)
    without.reset()
    assert (without.step(_with_action(td, land).exclude((GROUP, "action_mask")))["next"] == hold).all()


@pytest.mark.parametrize(
    "mask,message",
    [
        (lambda b, j: torch.ones(b, j, NUM_ACTIONS - 1, dtype=torch.bool), r"has shape \(3, 10, 10\)"),
        (
            lambda b, j: torch.ones(b, j, NUM_ACTIONS),
            r"has shape \(3, 10, 11\) and dtype torch.float32; expected \(3, 10, 11\) torch.bool",
        ),
    ],
)
def test_a_bad_mask_in_the_input_is_refused_by_name(mask, message):
    env, td = _env_and_td()
    td = _with_action(td, torch.zeros(3, env.num_agents, dtype=torch.long))
    td = td.exclude((GROUP, "action_mask"))
    td[GROUP].set("action_mask", mask(3, env.num_agents))
    with pytest.raises(ValueError, match=r"\('agents', 'action_mask'\) " + message):
        env.step(td)


def test_the_random_stream_can_be_saved_and_restored():
    env = UAMEnv(num_envs=3, seed=4)
    state = env.rng_state()
    first = env.reset()
    env.set_rng_state(state)
    again = env.reset()
    assert torch.equal(first["info", "passengers_arrived"], again["info", "passengers_arrived"])
    assert torch.equal(first[GROUP, "info", "position_m"], again[GROUP, "info", "position_m"])
    assert torch.equal(env.rng_state_before_last_reset, state)
