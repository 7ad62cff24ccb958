"""The city-wide UAM simulator: map, aircraft energy, passengers and the batched TorchRL env."""

from uam_torchrl.env.actions import NUM_ACTIONS, Action
from uam_torchrl.env.config import DemandConfig, EnvConfig, RewardWeights
from uam_torchrl.env.energy import AircraftParams, BatteryParams, cruise_power_w, hover_power_w
from uam_torchrl.env.map import MapError, VertiportMap, load_map
from uam_torchrl.env.uam_env import AGENT_COUNTERS, EPISODE_COUNTERS, GROUP, UAMEnv

__all__ = [
    "AGENT_COUNTERS",
    "Action",
    "AircraftParams",
    "BatteryParams",
    "DemandConfig",
    "EPISODE_COUNTERS",
    "EnvConfig",
    "GROUP",
    "MapError",
    "NUM_ACTIONS",
    "RewardWeights",
    "UAMEnv",
    "VertiportMap",
    "cruise_power_w",
    "hover_power_w",
    "load_map",
]
