"""The conf/ presets as typed configs, for the benchmark scripts (they train without Hydra's CLI)."""

from __future__ import annotations

from pathlib import Path

import yaml

from uam_torchrl.config import AlgoConfig

CONF = Path(__file__).resolve().parents[1] / "conf"


def algo_preset(name: str, **overrides) -> AlgoConfig:
    """conf/algo/<name>.yaml as an AlgoConfig, with ``overrides`` on top."""
    path = CONF / "algo" / f"{name}.yaml"
    if not path.is_file():
        available = sorted(p.stem for p in (CONF / "algo").glob("*.yaml"))
        raise SystemExit(f"unknown algorithm {name!r}; available: {available}")
    return AlgoConfig(**{**yaml.safe_load(path.read_text()), **overrides})
