"""bench/scale.py end to end on a tiny grid: each point measured in its own process, the fits and
the figure written."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_scale_bench_measures_fits_and_plots(tmp_path):
    out = tmp_path / "scale.json"
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "bench" / "scale.py"),
            "--agents",
            "2",
            "6",
            "12",
            "--vertiports",
            "5",
            "12",
            "--agent-slots",
            "48",
            "--seconds",
            "0.05",
            "--train-agents",
            "4",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(out.read_text())
    assert len(report["points"]) == 3 * 2 * 2 and all("error" not in p for p in report["points"])
    for point in report["points"]:
        assert point["agent_steps_per_s"] > 0 and point["num_envs"] == max(1, 48 // point["agents"])
        assert point["obs_size"] == (
            3 + 8 + 6 + 4 * point["vertiports"] + 4
            if point["nearest"]
            else 3 + point["agents"] - 1 + 5 * point["vertiports"] + 4
        )
    assert report["training"][0]["agent_frames_per_s"] > 0
    assert report["fits"]["paper_step_ms"]["max_relative_error"] >= 0
    assert (tmp_path / "scale.png").stat().st_size > 0 and "| commnet_mappo J |" in (tmp_path / "scale.md").read_text()
    bad = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "scale.py"), "--agents", "0"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "--agents = [0] is not allowed" in bad.stderr
