"""The like-for-like dispatcher (algo=greedy_local) and the queue observation
(env.observation.vertiport_queues): what each reads, and that the same information gives the
same decisions."""

from __future__ import annotations

import pytest
import torch

from uam_torchrl.algorithms.fixed import fixed_policy
from uam_torchrl.algorithms.greedy import LocalGreedyDispatcher
from uam_torchrl.config import to_run_config
from uam_torchrl.env import GROUP, Action, EnvConfig, UAMEnv
from uam_torchrl.env.config import ObservationConfig
from uam_torchrl.env.invariants import InvariantChecker


def _env(obs_mode="pomdp", queues=False, nearest_vertiports=None, num_envs=4, seed=0):
    observation = ObservationConfig(vertiport_queues=queues, nearest_vertiports=nearest_vertiports)
    return UAMEnv(EnvConfig(obs_mode=obs_mode, observation=observation), num_envs=num_envs, seed=seed)


def _play(env, policy, steps=None):
    """The rollout of ``policy`` with, per step, every fixed rule's action on the same input."""
    with torch.no_grad():
        return env.rollout(steps or env.num_steps, policy=policy, break_when_any_done=False)


def test_greedy_local_reads_only_what_an_actor_reads():
    policy = fixed_policy("greedy_local", _env())
    assert set(policy.in_keys) == {(GROUP, "observation"), (GROUP, "action_mask")}
    assert set(fixed_policy("greedy", _env()).in_keys) > set(policy.in_keys)  # the centralized one reads more


def test_with_every_queue_seen_the_local_rule_decides_as_greedy():
    """FOMDP with vertiport_queues: an agent sees every pad's queue, which is all greedy reads of the
    state, so both rules take the same action on every step of greedy's own episodes. Both run one
    ``dispatch``: what this proves is that the local rule rebuilds greedy's inputs (positions, queues)
    from the observation alone, on episodes that take every kind of decision. What each clause of
    ``dispatch`` decides: tests/test_rules_greedy.py."""
    env = _env("fomdp", queues=True)
    greedy, local = fixed_policy("greedy", env), fixed_policy("greedy_local", env)
    rollout = _play(env, greedy)
    replayed = local(rollout.exclude((GROUP, "action")).clone())
    assert torch.equal(replayed[GROUP, "action"], rollout[GROUP, "action"])
    taken = set(rollout[GROUP, "action"].unique().tolist())
    assert {Action.HOLD, Action.TAKE_OFF, Action.LAND} < taken and len(taken) > 5  # and several moves
    assert rollout["next", GROUP, "info", "services"][:, -1].sum() > 0


def test_without_the_queues_an_empty_aircraft_waits_on_its_pad():
    """The local rule knows no other pad's queue: an empty aircraft on a pad with nobody waiting
    holds (and charges) there instead of chasing a queue it cannot see; greedy does chase."""
    env = _env("pomdp")
    layout = env.obs_layout
    local, greedy = fixed_policy("greedy_local", env), fixed_policy("greedy", env)
    rollout = _play(env, local)
    obs = rollout[GROUP, "observation"]
    empty = obs[..., layout["seat_destination"]].sum(-1) == 0
    idle = empty & (obs[..., layout["airborne"]][..., 0] == 0) & (obs[..., layout["pad_queue"]][..., 0] == 0)
    assert idle.any()
    assert (rollout[GROUP, "action"][idle] == Action.HOLD).all()
    chased = greedy(rollout.exclude((GROUP, "action")).clone())[GROUP, "action"][idle]
    assert (chased == Action.TAKE_OFF).any()


def test_seen_queues_are_the_true_queues_within_range():
    """POMDP: a pad's queue is seen exactly where its distance is (within D_th), −1 elsewhere; the
    invariant checker holds on every step, and catches a wrong entry."""
    for nearest in (None, 3):
        env = _env("pomdp", queues=True, nearest_vertiports=nearest)
        n = nearest or env.num_vertiports
        assert env.obs_layout.size == _env("pomdp").obs_layout.size - env.num_vertiports + 2 * n
        check = InvariantChecker(env)
        rollout = _play(env, fixed_policy("random", env), steps=40)
        for t in range(0, 40, 5):
            assert check.observation(rollout["next"][:, t]) == []
        seen = rollout["next", GROUP, "observation"][..., env.obs_layout["vertiport_queue"]]
        distance = rollout["next", GROUP, "observation"][..., env.obs_layout["vertiport_distance"]]
        assert ((seen == -1) == (distance < 0)).all() and (seen > 0).any() and (seen == -1).any()
        wrong = rollout["next"][:, 39].clone()
        observation = wrong[GROUP, "observation"]
        visible = (observation[..., env.obs_layout["vertiport_queue"]] >= 0).nonzero()[0]
        observation[(*visible[:2], env.obs_layout["vertiport_queue"].start + visible[2])] += 0.5
        assert any("vertiport_queue" in failure for failure in check.observation(wrong))


def test_the_queue_observation_is_off_by_default_and_leaves_the_papers_layout():
    paper, queues = _env(), _env(queues=True)
    assert "vertiport_queue" not in paper.obs_layout.slices and paper.obs_layout.size == 41
    size = paper.obs_layout.size
    a, b = paper.reset(), queues.reset()
    assert torch.equal(a[GROUP, "observation"], b[GROUP, "observation"][..., :size])
    assert queues.observation_spec[GROUP, "observation"].shape[-1] == size + paper.num_vertiports


def test_refusals_name_the_bad_value():
    with pytest.raises(ValueError, match=r"actor greedy_local needs every pad .*nearest_vertiports = 3"):
        LocalGreedyDispatcher(_env(nearest_vertiports=3))
    dnn = {"trainer": {"name": "none"}, "actor": {"name": "greedy_local"}, "critic": {"name": "none"}}
    run = to_run_config({"algo": {"name": "greedy_local"}, **dnn, "env": {"observation": {"vertiport_queues": True}}})
    assert run.env.observation.vertiport_queues is True
    with pytest.raises(ValueError, match=r"EnvConfig.observation.vertiport_queues = 'yes' is not allowed"):
        ObservationConfig(vertiport_queues="yes").validate()
