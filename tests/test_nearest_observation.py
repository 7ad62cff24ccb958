"""The k-nearest observation (env.observation.nearest_aircraft / nearest_vertiports): a fixed size
whatever J and N are, the k smallest true distances in order, the paper's layout when unset."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from uam_torchrl.config import to_run_config
from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.actions import random_valid_action
from uam_torchrl.env.config import ObservationConfig
from uam_torchrl.env.invariants import InvariantChecker


def _rollout(env: UAMEnv, steps: int, seed: int = 0):
    generator = torch.Generator().manual_seed(seed)
    check = InvariantChecker(env)
    td = env.reset()
    frames = [td]
    for _ in range(steps):
        td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
        out, td = env.step_and_maybe_reset(td)
        assert check.transition(out, out["next"]) == []
        frames.append(out["next"])
    return frames


@pytest.mark.parametrize("obs_mode", ["pomdp", "fomdp"])
def test_the_layout_has_k_entries_and_the_specs_agree(obs_mode):
    config = EnvConfig(
        num_agents=12, obs_mode=obs_mode, observation=ObservationConfig(nearest_aircraft=4, nearest_vertiports=2)
    )
    env = UAMEnv(config, num_envs=3, seed=1)
    layout = env.obs_layout
    assert (
        layout["aircraft_distance"].stop - layout["aircraft_distance"].start,
        layout["vertiport_distance"].stop - layout["vertiport_distance"].start,
    ) == (4, 2)
    assert env.observation_spec["agents", "observation"].shape[-1] == layout.size == 3 + 4 + 2 + 4 * 5 + 4
    check_env_specs(env)
    frames = _rollout(env, 40)
    seen = torch.stack([f["agents", "observation"][..., layout["aircraft_distance"]] for f in frames])
    shown = seen >= 0
    assert shown.any() and (seen[~shown] == -1).all()
    # nearest first, and the padding only after the distances
    assert ((seen[..., 1:] >= seen[..., :-1]) | ~shown[..., 1:]).all()
    assert (shown[..., :-1] | ~shown[..., 1:]).all()


def test_with_k_at_least_j_the_fomdp_distances_are_the_full_layout_sorted():
    """Same seed and actions, so the same trajectory: the layout changes what is seen, not what happens."""
    full = UAMEnv(EnvConfig(num_agents=6, obs_mode="fomdp"), num_envs=2, seed=3)
    k = UAMEnv(
        EnvConfig(
            num_agents=6, obs_mode="fomdp", observation=ObservationConfig(nearest_aircraft=8, nearest_vertiports=5)
        ),
        num_envs=2,
        seed=3,
    )
    for a, b in zip(_rollout(full, 25, seed=4), _rollout(k, 25, seed=4)):
        assert torch.equal(a["state"], b["state"])
        for name, count in (("aircraft_distance", 5), ("vertiport_distance", 5)):
            every = a["agents", "observation"][..., full.obs_layout[name]].sort(-1).values
            nearest = b["agents", "observation"][..., k.obs_layout[name]]
            assert torch.allclose(nearest[..., :count], every)
            assert (nearest[..., count:] == -1).all()


def test_unset_is_the_papers_layout():
    paper = UAMEnv(EnvConfig(), num_envs=2, seed=0)
    explicit = UAMEnv(EnvConfig(observation=ObservationConfig()), num_envs=2, seed=0)
    assert paper.obs_layout.size == explicit.obs_layout.size == 41
    assert torch.equal(paper.reset()["agents", "observation"], explicit.reset()["agents", "observation"])


def test_hydra_keys_and_bad_values():
    dnn = {"trainer": {"name": "td_ac"}, "actor": {"name": "mlp"}, "critic": {"name": "centralized"}}
    run = to_run_config({"algo": {"name": "dnn"}, **dnn, "env": {"observation": {"nearest_aircraft": 8}}})
    assert run.env.observation.nearest_aircraft == 8 and run.env.observation.nearest_vertiports is None
    with pytest.raises(
        ValueError,
        match=r"EnvConfig.observation.nearest_vertiports = 0 is not allowed; expected an "
        r"integer >= 1",
    ):
        EnvConfig(observation=ObservationConfig(nearest_vertiports=0))


def test_a_fleet_of_300_on_the_metro_map_keeps_a_fixed_observation():
    config = EnvConfig(
        map_file="dfw_metro", num_agents=300, observation=ObservationConfig(nearest_aircraft=8, nearest_vertiports=6)
    )
    env = UAMEnv(config, num_envs=2, seed=0)
    small = UAMEnv(EnvConfig(map_file="dfw_metro", num_agents=10, observation=config.observation), num_envs=2, seed=0)
    assert env.obs_layout.size == small.obs_layout.size
    frames = _rollout(env, 12)
    assert frames[-1]["agents", "observation"].shape == (2, 300, env.obs_layout.size)


@pytest.mark.slow
def test_commnet_mappo_trains_on_the_k_nearest_observation(tmp_path):
    from uam_torchrl.train import train

    run = to_run_config(
        {
            "algo": {"name": "commnet_mappo"},
            "trainer": {"name": "ppo"},
            "actor": {"name": "commnet"},
            "critic": {"name": "centralized"},
            "train": {"episodes": 2, "num_envs": 2},
            "env": {
                "num_agents": 20,
                "episode_length_s": 600.0,
                "observation": {"nearest_aircraft": 4, "nearest_vertiports": 3},
            },
            "logger": {"wandb": False},
            "eval": {"episodes": 2, "num_envs": 2, "video": False},
        }
    )
    metrics = train(run, tmp_path)
    assert metrics["episodes"] == 2 and (tmp_path / "train_log.csv").is_file()
