"""A seeded smoke run of `run.py` against a stored reference: its metrics.json and the per-episode
columns of its train_log.csv. Refactors of training, evaluation and logging must leave them as they
are; a deliberate change of what a run computes regenerates the reference with

    python tests/test_run_fingerprint.py

and says so in its commit. Integers, booleans and strings compare exactly, floats to ``RTOL``
(relative; the last bits of a float may differ with a CPU's vector width or BLAS, never a count).
The reference (tests/data/run_reference.json) was taken from the same values the earlier hash of
floats rounded to 6 digits covered. tests/test_cpu_independence.py runs this file again with
torch's and MKL's narrowest kernels.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import tempfile
from pathlib import Path

from uam_torchrl import rundir
from uam_torchrl.eval_agents import read_evaluation

REFERENCE = Path(__file__).parent / "data" / "run_reference.json"
RTOL = 1e-5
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


def run_values(run_dir: Path) -> dict:
    """What the reference holds of a run: its evaluation and its train_log's episode columns."""
    metrics = read_evaluation(run_dir)  # metrics.json with eval_agents.csv's per-agent arrays
    with open(run_dir / rundir.TRAIN_LOG) as f:
        log = [{name: float(row[name]) for name in EPISODE_COLUMNS} for row in csv.DictReader(f)]
    return {"metrics": metrics, "train_log": log}


def differences(found, expected, where: str = "", *, rtol: float = RTOL) -> list[str]:
    """Where two values differ, one line each (empty: they match)."""
    if isinstance(expected, dict) and isinstance(found, dict):
        if set(found) != set(expected):
            return [f"{where or '<root>'}: keys differ by {sorted(set(found) ^ set(expected))}"]
        return [line for key in sorted(expected) for line in differences(found[key], expected[key], f"{where}.{key}")]
    if isinstance(expected, list) and isinstance(found, list):
        if len(found) != len(expected):
            return [f"{where}: {len(found)} items, expected {len(expected)}"]
        return [line for i, (f, e) in enumerate(zip(found, expected)) for line in differences(f, e, f"{where}[{i}]")]
    if isinstance(expected, float) and isinstance(found, (int, float)) and not isinstance(found, bool):
        if math.isclose(found, expected, rel_tol=rtol, abs_tol=1e-9) or (math.isnan(found) and math.isnan(expected)):
            return []
    elif type(found) is type(expected) and found == expected:
        return []
    return [f"{where}: {found!r} != {expected!r}"]


def test_a_changed_value_is_found():
    expected = {"services": 3, "reward": [1.5, 2.0], "name": "commnet_ctde"}
    assert differences({"services": 3, "reward": [1.5 * (1 + 1e-7), 2.0], "name": "commnet_ctde"}, expected) == []
    assert differences({"services": 4, "reward": [1.5, 2.0], "name": "commnet_ctde"}, expected) == [".services: 4 != 3"]
    assert len(differences({"services": 3, "reward": [1.5, 2.1], "name": "commnet_ctde"}, expected)) == 1
    assert len(differences({"services": 3, "reward": [1.5], "name": "commnet_ctde"}, expected)) == 1
    assert len(differences({"services": 3, "reward": [1.5, 2.0]}, expected)) == 1


def test_a_seeded_smoke_run_matches_its_reference(finished_run):
    assert differences(run_values(finished_run), json.loads(REFERENCE.read_text())) == []


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import FOUR_ITERATIONS, run_py

    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        done = run_py(Path(tmp), *FOUR_ITERATIONS, f"hydra.run.dir={run_dir}")
        assert done.returncode == 0, done.stderr[-3000:]
        REFERENCE.write_text(json.dumps(run_values(run_dir), indent=1, sort_keys=True) + "\n")
        print(f"wrote {REFERENCE}")
