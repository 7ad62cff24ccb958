"""bench/seeds_throughput.py end to end at a tiny size (S = 1 and 2 of dnn, two iterations of two
episodes, the profile with torch.compile's step), and its refusal of a device this machine lacks."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench" / "seeds_throughput.py"


def _bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BENCH), *args], cwd=ROOT, capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_the_seeds_bench_times_each_point_and_profiles_the_compiled_step(tmp_path):
    out = tmp_path / "seeds"
    done = _bench(
        *("--algos", "dnn", "--seeds", "1,2", "--iterations", "2", "--num-envs", "2", "--repeats", "1"),
        *("--profile", "dnn", "--compile-step", "--out", str(out)),
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["device"] == "cpu" and report["threads"] == 1
    one, two = report["algorithms"]["dnn"]
    assert (one["seeds"], one["update"]) == (1, "single run")
    assert (two["seeds"], two["update"]) == (2, "stacked")
    for point in (one, two):
        assert point["collect_s_per_iteration"] > 0 and point["update_s_per_iteration"] > 0
        assert point["updates_per_iteration"] > 0
    assert two["gain"] == pytest.approx(two["seed_iterations_per_s"] / one["seed_iterations_per_s"])
    phases = report["step_phases"]["dnn"]
    for name in ("whole stacked step", "stacked forward + backward, torch.compile", "one seed's whole step"):
        assert phases[name] > 0, name
    assert phases["stacked compile s"] > 0 and phases["one seed compile s"] > 0
    text = out.with_suffix(".md").read_text()
    assert "| dnn | 2 | stacked |" in text and "seeds per core-hour" in text
    assert "| stacked forward + backward, torch.compile |" in text and "the compile) took" in text


@pytest.mark.parametrize(
    "device, message",
    [
        ("tpu", r"--device: device = 'tpu' is not allowed; expected 'cpu', 'cuda'"),
        pytest.param(
            "cuda",
            r"--device: device = 'cuda' is not allowed here: this torch .* sees no CUDA device",
            marks=pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA"),
        ),
    ],
)
def test_the_seeds_bench_refuses_a_device_it_cannot_use(tmp_path, device, message):
    out = tmp_path / "seeds"
    done = _bench("--device", device, "--out", str(out))
    assert done.returncode != 0
    assert re.search(message, done.stderr.strip().splitlines()[-1]), done.stderr[-2000:]
    assert not list(tmp_path.iterdir())
