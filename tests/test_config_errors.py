"""Each impossible value names its field, the value and what is allowed."""

import math

import pytest
import torch

from uam_torchrl.env import EnvConfig, MapError, UAMEnv
from uam_torchrl.env.config import DemandConfig, RewardWeights
from uam_torchrl.env.energy import AircraftParams, BatteryParams


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (
            {"obs_mode": "partial"},
            r"EnvConfig.obs_mode = 'partial' is not allowed; expected one of \('pomdp', 'fomdp'\)",
        ),
        ({"num_agents": 0}, r"EnvConfig.num_agents = 0 .*integer >= 1"),
        ({"num_agents": 2.5}, r"EnvConfig.num_agents = 2.5 .*integer"),
        ({"dt_s": -30.0}, r"EnvConfig.dt_s = -30.0 .*> 0"),
        ({"episode_length_s": 100.0}, r"EnvConfig.episode_length_s = 100.0 .*whole number .*dt_s = 30.0"),
        ({"observation_range_m": 0.0}, r"EnvConfig.observation_range_m = 0.0 .*> 0"),
        ({"collision_distance_m": -1.0}, r"EnvConfig.collision_distance_m = -1.0 .*>= 0"),
        ({"landing_radius_m": float("nan")}, r"EnvConfig.landing_radius_m = nan .*finite"),
        ({"initial_pads": "anywhere"}, r"EnvConfig.initial_pads = 'anywhere' .*'random', 'round_robin'"),
        ({"map_file": ""}, r"EnvConfig.map_file = '' "),
        ({"aircraft": AircraftParams(seats=0)}, r"EnvConfig.aircraft.seats = 0 .*integer >= 1"),
        ({"aircraft": AircraftParams(cruise_speed_m_s=-1.0)}, r"EnvConfig.aircraft.cruise_speed_m_s = -1.0"),
        ({"battery": BatteryParams(capacity_kwh=0.0)}, r"EnvConfig.battery.capacity_kwh = 0.0 .*> 0"),
        ({"battery": BatteryParams(initial_soc=1.5)}, r"EnvConfig.battery.initial_soc = 1.5 .*\(0, 1\]"),
        ({"demand": DemandConfig(queue_capacity=0)}, r"EnvConfig.demand.queue_capacity = 0 .*integer >= 1"),
        ({"demand": DemandConfig(patience_s=0.0)}, r"EnvConfig.demand.patience_s = 0.0 .*> 0"),
        ({"demand": DemandConfig(arrivals_per_h=[1.0, -2.0])}, r"EnvConfig.demand.arrivals_per_h\[1\] = -2.0"),
        ({"demand": DemandConfig(arrivals_per_h="lots")}, r"EnvConfig.demand.arrivals_per_h = 'lots'"),
        ({"reward": RewardWeights(service=math.inf)}, r"EnvConfig.reward.service = inf .*finite"),
        ({"reward": RewardWeights(shaping="dense")}, r"EnvConfig.reward.shaping = .dense. .*\(.paper., .potential.\)"),
        (
            {"reward": RewardWeights(vertiport_visit_limit=0)},
            r"EnvConfig.reward.vertiport_visit_limit = 0 .*integer >= 1",
        ),
        ({"reward": RewardWeights(shaping_gamma=1.5)}, r"EnvConfig.reward.shaping_gamma = 1.5 .*>= 0 <= 1"),
        (
            {"reward": RewardWeights(shaping="paper", shaping_gamma=0.98)},
            r"EnvConfig.reward.shaping_gamma = 0.98 is not allowed with "
            r"EnvConfig.reward.shaping = 'paper'.*expected 1.0",
        ),
        ({"demand": {"demand_scale": -1.0}}, r"EnvConfig.demand.demand_scale = -1.0 .*>= 0"),
    ],
)
def test_invalid_config_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EnvConfig(**kwargs)


def test_values_checked_against_the_map_and_a_mutated_config():
    with pytest.raises(ValueError, match=r"arrivals_per_h = \[1.0, 2.0\] .*5 vertiports \('A', 'B', 'C', 'D', 'E'\)"):
        UAMEnv(EnvConfig(demand=DemandConfig(arrivals_per_h=[1.0, 2.0])))
    config = EnvConfig()
    config.obs_mode = "full"  # changed after construction: caught when the env is built
    with pytest.raises(ValueError, match="EnvConfig.obs_mode = 'full'"):
        UAMEnv(config)
    with pytest.raises(MapError, match="not a packaged map"):
        UAMEnv(EnvConfig(map_file="atlantis"))
    with pytest.raises(TypeError, match="config must be an EnvConfig"):
        UAMEnv({"obs_mode": "pomdp"})
    with pytest.raises(ValueError, match="num_envs = 0 is not allowed"):
        UAMEnv(num_envs=0)


def test_bad_actions():
    env = UAMEnv(num_envs=2, seed=0)
    td = env.reset()
    td["agents", "action"] = torch.full((2, 10), 11)
    with pytest.raises(ValueError, match=r"holds 11; allowed action indices are 0..10"):
        env.step(td)
    bad = env.reset()
    bad["agents", "action"] = torch.zeros(2, 10, 3, dtype=torch.long)
    with pytest.raises(ValueError, match=r"has shape \(2, 10, 3\); expected \(2, 10\)"):
        env.step(bad)


@pytest.mark.parametrize(
    "override, match",
    [({"threads": 0}, "threads = 0 is not allowed"), ({"label": "  "}, "label = '  ' is not allowed")],
)
def test_run_level_values_are_checked(override, match):
    from uam_torchrl.config import to_run_config

    with pytest.raises(ValueError, match=match):
        dnn = {"trainer": {"name": "td_ac"}, "actor": {"name": "mlp"}, "critic": {"name": "centralized"}}
        to_run_config({"algo": {"name": "dnn"}, **dnn, **override})


def test_a_run_without_a_component_names_the_missing_group():
    from uam_torchrl.config import to_run_config

    with pytest.raises(ValueError, match=r"critic is missing: pick one with critic=<choice>"):
        to_run_config({"algo": {"name": "mine"}, "trainer": {"name": "ppo"}, "actor": {"name": "mlp"}})
    with pytest.raises(ValueError, match=r"actor.name = 'lstm' is not allowed; expected one of \('commnet'"):
        to_run_config({"algo": {"name": "mine"}, "trainer": {"name": "ppo"}, "actor": {"name": "lstm"}})


@pytest.mark.parametrize(
    "device,match",
    [
        ("tpu", r"device = 'tpu' is not allowed; expected 'cpu', 'cuda', 'cuda:<index>' or 'mps'"),
        ("gpu0", r"device = 'gpu0' is not allowed; expected"),
    ],
)
def test_an_unknown_device_is_named(device, match):
    from uam_torchrl.config import check_device

    with pytest.raises(ValueError, match=match):
        check_device(device)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_is_named():
    from uam_torchrl.config import check_device

    with pytest.raises(ValueError, match=r"device = 'cuda' is not allowed here: this torch .* sees no CUDA device"):
        check_device("cuda")
    check_device("cpu")
