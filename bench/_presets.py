"""The conf/ presets as typed configs, for the benchmark scripts (they train without Hydra's CLI)."""

from __future__ import annotations

from pathlib import Path

from uam_torchrl.config import RunConfig

CONF = Path(__file__).resolve().parents[1] / "conf"


def run_preset(overrides: list[str]) -> RunConfig:
    """What `python run.py <overrides>` would run, composed by Hydra from conf/ (interpolations resolved)."""
    from hydra import compose, initialize_config_dir

    from uam_torchrl.config import register_configs, to_run_config

    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return to_run_config(compose("config", overrides=overrides))


def algo_preset(name: str, *overrides: str) -> RunConfig:
    """conf/algo/<name>.yaml (its trainer, actor and critic: build_algorithm takes the result), with
    ``overrides`` (``"trainer.lr_actor=3e-4"``) on top."""
    from uam_torchrl.cli import algorithm_presets

    available = algorithm_presets()
    if name not in available:
        raise SystemExit(f"unknown algorithm {name!r}; available: {available}")
    return run_preset([f"algo={name}", *overrides])
