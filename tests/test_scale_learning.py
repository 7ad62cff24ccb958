"""+experiment=scale as a tiny real sweep, and bench/scale_learning.py's summary of it."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_scale_sweep_runs_and_is_summarised_against_monte_carlo(tmp_path):
    sweep = tmp_path / "scale"
    done = subprocess.run([sys.executable, str(ROOT / "run.py"), "-m", "+experiment=scale", "seed=0",
                           "env.num_agents=12", "env.episode_length_s=600", "train.episodes=4", "train.num_envs=2",
                           "eval.episodes=2", "eval.num_envs=2", "eval.video=false", "logger=csv",
                           f"hydra.sweep.dir={sweep}"], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    out = tmp_path / "summary.json"
    summary = subprocess.run([sys.executable, str(ROOT / "bench" / "scale_learning.py"), str(sweep), "--out",
                              str(out), "--best-window", "1"], capture_output=True, text=True)
    assert summary.returncode == 0, summary.stderr[-3000:]
    report = json.loads(out.read_text())
    assert sorted(r["algo"] for r in report["runs"]) == ["commnet_mappo", "greedy", "monte_carlo"]
    learner = next(r for r in report["runs"] if r["algo"] == "commnet_mappo")
    assert learner["minutes"] > 0 and "services_sampled" in learner
    # Two iterations, a checkpoint only at the last: the best 1-iteration window that has one is it.
    assert learner["best_window"]["iteration"] == 2 and learner["best_window"]["services"] >= 0
    assert (sweep / learner["run"] / "evaluations" / "best_window1_iter2" / "metrics.json").is_file()
    if report["monte_carlo_mean"]:
        assert learner["x_monte_carlo"] == learner["services"] / report["monte_carlo_mean"]
    assert report["target_met"] is False  # one seed cannot meet a three-seed target
    assert "| commnet_mappo | 0 |" in out.with_suffix(".md").read_text()
