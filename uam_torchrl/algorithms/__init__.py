"""Algorithms by name: each module holds one, with its DEFAULTS and a `build(config, env)`."""

from __future__ import annotations

from importlib import import_module

from uam_torchrl.algorithms.base import Algorithm
from uam_torchrl.config import AlgoConfig
from uam_torchrl.env import UAMEnv

ALGORITHMS = (
    "commnet_ctde",
    "hybrid",
    "dnn",
    "iac",
    "dqn",
    "monte_carlo",
    "greedy",
    "commnet_mappo",
    "hybrid_mappo",
    "dnn_mappo",
    "commnet_ippo",
)


def algorithm_module(name: str):
    if name not in ALGORITHMS:
        raise ValueError(f"algo.name = {name!r} is not allowed; expected one of {ALGORITHMS}")
    return import_module(f"uam_torchrl.algorithms.{name}")


def build_algorithm(config: AlgoConfig, env: UAMEnv) -> Algorithm:
    module = algorithm_module(config.name)
    for key, value in module.DEFAULTS.items():
        # The actor and the critic make the algorithm what it is; the reward mode stays free for ablations.
        if key in ("actor", "critic") and getattr(config, key) != value:
            raise ValueError(
                f"algo.{key} = {getattr(config, key)!r} contradicts algo.name = {config.name!r}, "
                f"which uses {key} = {value!r}"
            )
    return module.build(config, env)


__all__ = ["ALGORITHMS", "Algorithm", "algorithm_module", "build_algorithm"]
