"""A sweep run again on its directory continues where it stopped: finished jobs are skipped with
their files untouched, a job killed mid-training resumes to exactly the uninterrupted sweep's
result, and a job directory holding another config is refused (issue #27, item 3)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import KILLABLE_RUN, ROOT, killed_run_py
from test_run_fingerprint import EPISODE_COLUMNS

from uam_torchrl.checkpoint import load_checkpoint
from uam_torchrl.eval_agents import read_evaluation
from uam_torchrl.loggers import CSVLog

SWEEP = ["-m", "algo=monte_carlo,commnet_ctde", *KILLABLE_RUN, "threads=1"]
CUT_JOB = "1_commnet_ctde_pomdp_seed0"


def _sweep(directory: Path, *extra: str, **kwargs):
    command = [sys.executable, str(ROOT / "run.py"), *SWEEP, f"hydra.sweep.dir={directory}", *extra]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def _episode_columns(run_dir: Path) -> list[dict]:
    return [{k: row[k] for k in EPISODE_COLUMNS if k in row} for row in CSVLog(run_dir / "train_log.csv").read()]


def _files(run_dir: Path) -> dict[str, int]:
    """Every file and folder of a job directory, Hydra's .hydra/ record and run.log included."""
    return {str(p.relative_to(run_dir)): p.stat().st_mtime_ns for p in run_dir.rglob("*")}


@pytest.mark.slow
def test_a_killed_sweep_run_again_skips_finished_jobs_and_resumes_the_cut_one(tmp_path):
    reference, cut = tmp_path / "reference", tmp_path / "cut"
    uninterrupted = _sweep(reference)  # beside the cut sweep, on the other core
    # The sweep SIGKILLs itself just after the cut job's iteration-4 checkpoint is whole, at that
    # write on any machine (tests/killed_run.py; Hydra's basic launcher runs the jobs in its process).
    killed_run_py(tmp_path, ("after", "iter_000004.pt", 1), *SWEEP, f"hydra.sweep.dir={cut}")
    assert load_checkpoint(cut / CUT_JOB)["iteration"] == 4
    assert not (cut / CUT_JOB / "metrics.json").exists()
    finished_job = cut / "0_monte_carlo_pomdp_seed0"
    before = _files(finished_job)

    out, err = _sweep(cut).communicate(timeout=600)
    assert "finished in" in out and "skipped" in out, out[-2000:] + err[-2000:]
    assert "resuming commnet_ctde" in out, out[-2000:]
    assert _files(finished_job) == before  # its results untouched
    assert uninterrupted.wait(timeout=600) == 0, uninterrupted.stderr.read()[-2000:]
    assert read_evaluation(cut / CUT_JOB) == read_evaluation(reference / CUT_JOB)
    assert _episode_columns(cut / CUT_JOB) == _episode_columns(reference / CUT_JOB)

    # Once more: every job finished, nothing runs or changes.
    everything = {job.name: _files(job) for job in cut.iterdir() if job.is_dir()}
    again = _sweep(cut)
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0 and out.count("skipped") == 2, out[-2000:] + err[-2000:]
    assert {job.name: _files(job) for job in cut.iterdir() if job.is_dir()} == everything

    # Another config on the same directory: refused by job, the runs left as they were.
    other = _sweep(cut, "train.episodes=16")
    out, err = other.communicate(timeout=300)
    assert other.returncode == 1 and "holds a run of another config than this job's" in err.strip().splitlines()[-1]
    assert {job.name: _files(job) for job in cut.iterdir() if job.is_dir()} == everything


@pytest.mark.slow
def test_a_job_refused_at_its_check_runs_when_the_sweep_is_continued_with_a_value_that_fits(tmp_path):
    def sweep(soc: str) -> subprocess.CompletedProcess:
        command = [sys.executable, str(ROOT / "run.py"), "-m", "algo=monte_carlo", f"env.battery.initial_soc={soc}"]
        command += [
            "logger=csv",
            "eval.episodes=2",
            "eval.num_envs=2",
            "eval.video=false",
            f"hydra.sweep.dir={tmp_path}",
        ]
        return subprocess.run(command, capture_output=True, text=True)

    job = tmp_path / "0_monte_carlo_pomdp_seed0"
    refused = sweep("1.5")
    assert refused.returncode == 1 and "initial_soc = 1.5 is not allowed" in refused.stderr.strip().splitlines()[-1]
    assert (job / "error.txt").is_file() and not (job / "metrics.json").exists()
    done = sweep("1.0")
    assert done.returncode == 0, done.stderr[-2000:]
    assert (job / "metrics.json").is_file() and not (job / "error.txt").exists()
