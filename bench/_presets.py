"""The conf/ presets as typed configs, for the benchmark scripts (they train without Hydra's CLI)."""

from __future__ import annotations

from pathlib import Path

from uam_torchrl.config import AlgoConfig, RunConfig

CONF = Path(__file__).resolve().parents[1] / "conf"


def run_preset(overrides: list[str]) -> RunConfig:
    """What `python run.py <overrides>` would run, composed by Hydra from conf/ (interpolations resolved)."""
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return to_run_config(compose("config", overrides=overrides))


def algo_preset(name: str, **overrides) -> AlgoConfig:
    """conf/algo/<name>.yaml as an AlgoConfig, with ``overrides`` on top."""
    available = sorted(p.stem for p in (CONF / "algo").glob("*.yaml"))
    if name not in available:
        raise SystemExit(f"unknown algorithm {name!r}; available: {available}")
    return run_preset([f"algo={name}", *(f"algo.{key}={value}" for key, value in overrides.items())]).algo
