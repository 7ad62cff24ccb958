"""A seeded smoke run of `run.py`, fingerprinted: its metrics.json and the per-episode columns of its
train_log.csv. Refactors of training, evaluation and logging (issue #11) must leave them as they
are; a deliberate change of what a run computes regenerates the fingerprint with

    python tests/test_run_fingerprint.py

and says so in its commit. Floats are rounded to 6 significant digits (a run's own bits are fixed
on one machine; the rounding keeps the fingerprint from hanging on the last bit of a printed float).
"""

from __future__ import annotations

import csv
import hashlib
import json
import sys
import tempfile
from pathlib import Path

from uam_torchrl import rundir

# Taken on the code before training's and evaluation's episode metrics became one function.
FINGERPRINT = "fc81d024579bb6dafa82c306a502e00c669c0de5cfce06d52b8bfa07bcff0889"
# train_log.csv columns that describe the collected episodes (not losses, not timings).
EPISODE_COLUMNS = (
    "iteration",
    "episode_reward",
    "services",
    "landings",
    "vertiport_types",
    "landings_incl_start",
    "vertiport_types_incl_start",
    "aircraft_lost",
    "passengers_served",
    "passengers_lost",
    *(f"agent{j}_reward" for j in range(10)),
    "episodes",
    "env_frames",
    "updates",
)


def _canonical(value):
    if isinstance(value, float):
        return float(f"{value:.6g}")
    if isinstance(value, dict):
        return {k: _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, list):
        return [_canonical(v) for v in value]
    return value


def fingerprint(run_dir: Path) -> str:
    metrics = json.loads((run_dir / rundir.METRICS).read_text())
    with open(run_dir / rundir.TRAIN_LOG) as f:
        log = [[_canonical(float(row[name])) for name in EPISODE_COLUMNS] for row in csv.DictReader(f)]
    text = json.dumps({"metrics": _canonical(metrics), "train_log": log}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def test_a_seeded_smoke_run_keeps_its_fingerprint(finished_run):
    assert fingerprint(finished_run) == FINGERPRINT


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import FOUR_ITERATIONS, run_py

    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        done = run_py(Path(tmp), *FOUR_ITERATIONS, f"hydra.run.dir={run_dir}")
        assert done.returncode == 0, done.stderr[-3000:]
        print(fingerprint(run_dir))
