"""Resuming a run that was cut short: from latest.pt, else the newest iter_*.pt that loads, else from
the start; log rows after the checkpoint are not repeated; temp files of killed writes go away;
unreadable checkpoints are named."""

from __future__ import annotations

import csv
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from conftest import DEVICES, KILLABLE_RUN, ROOT, train_log_without_timing
from conftest import run_py as _run_py

from uam_torchrl.checkpoint import CheckpointError, load_checkpoint
from uam_torchrl.eval_agents import read_evaluation


@pytest.fixture
def cut_short(finished_run, tmp_path) -> Path:
    """A copy of the finished run without its metrics.json: as if killed after its last log row."""
    run_dir = tmp_path / "run"
    shutil.copytree(finished_run, run_dir)
    (run_dir / "metrics.json").unlink()
    return run_dir


def _iterations(run_dir: Path) -> list[int]:
    with open(run_dir / "train_log.csv") as f:
        return [int(row["iteration"]) for row in csv.DictReader(f)]


def _resume(run_dir: Path) -> subprocess.CompletedProcess:
    record = run_dir / ".hydra" / "config.yaml"
    recorded = record.read_bytes() if record.is_file() else None
    done = _run_py(run_dir.parent, f"resume={run_dir}")
    assert done.returncode == 0, done.stderr[-3000:]
    assert (run_dir / "metrics.json").is_file()
    # It ran in its own directory: no outputs/<date>/ one beside it, and Hydra's record of the run untouched.
    assert not (run_dir.parent / "outputs").exists()
    assert (record.read_bytes() if record.is_file() else None) == recorded
    return done


@pytest.mark.slow  # a resume: run.py trains and evaluates again
def test_rows_after_the_checkpoint_are_not_logged_twice(cut_short):
    checkpoints = cut_short / "checkpoints"
    shutil.copy(checkpoints / "iter_000002.pt", checkpoints / "latest.pt")  # killed after iteration 2's checkpoint
    assert _iterations(cut_short) == [1, 2, 3, 4]
    _resume(cut_short)
    assert _iterations(cut_short) == [1, 2, 3, 4]
    assert load_checkpoint(cut_short)["iteration"] == 4


@pytest.mark.slow  # a resume: run.py trains and evaluates again
def test_without_latest_pt_the_newest_iteration_checkpoint_is_used_and_temp_files_go(cut_short):
    checkpoints = cut_short / "checkpoints"
    (checkpoints / "latest.pt").unlink()  # killed while writing it: only its temporary file is left
    (checkpoints / "iter_000004.pt").unlink()
    stale = checkpoints / ".latest.pt.k1ll3d.tmp"
    stale.write_bytes(b"")
    _resume(cut_short)
    assert not stale.exists()
    assert _iterations(cut_short) == [1, 2, 3, 4]
    assert sorted(p.name for p in checkpoints.iterdir()) == ["iter_000002.pt", "iter_000004.pt", "latest.pt"]


@pytest.mark.slow  # a resume: run.py trains and evaluates again
def test_an_unreadable_latest_pt_falls_back_to_an_iteration_checkpoint(cut_short):
    checkpoints = cut_short / "checkpoints"
    (checkpoints / "latest.pt").write_bytes(b"\x80\x02truncated")
    (checkpoints / "iter_000004.pt").unlink()
    assert load_checkpoint(cut_short)["iteration"] == 2
    _resume(cut_short)
    assert _iterations(cut_short) == [1, 2, 3, 4]


@pytest.mark.slow  # a resume: run.py trains and evaluates again
def test_a_run_killed_before_its_first_checkpoint_starts_again(cut_short):
    shutil.rmtree(cut_short / "checkpoints")
    _resume(cut_short)
    assert _iterations(cut_short) == [1, 2, 3, 4]
    assert load_checkpoint(cut_short)["iteration"] == 4


def test_a_directory_that_is_no_run_is_refused(tmp_path):
    done = _run_py(tmp_path, f"resume={tmp_path}")
    assert done.returncode != 0 and f"resume={tmp_path}: no checkpoint and no config.yaml" in done.stderr


UNREADABLE = [(b"", "EOFError"), (b"not a checkpoint", "UnpicklingError"), (b"PK\x03\x04broken zip", "RuntimeError")]


@pytest.mark.parametrize("content,reason", UNREADABLE)
def test_an_unreadable_checkpoint_file_is_named(tmp_path, content, reason):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(content)
    with pytest.raises(CheckpointError, match=rf"{bad}: not a readable checkpoint \({reason}"):
        load_checkpoint(bad)
    (tmp_path / "latest.pt").write_bytes(content)
    with pytest.raises(CheckpointError, match=rf"no checkpoint in {tmp_path} loads: .*latest.pt: not a readable"):
        load_checkpoint(tmp_path)


def test_the_evaluate_cli_names_each_unreadable_checkpoint_in_one_line(tmp_path):
    """`python -m uam_torchrl.evaluate checkpoint=<bad>` for each kind of unreadable file, the three
    commands at once (one start-up's time on two cores): one line on stderr naming the file and why."""
    runs = []
    for k, (content, _) in enumerate(UNREADABLE):
        bad = tmp_path / f"bad{k}.pt"
        bad.write_bytes(content)
        command = [sys.executable, "-m", "uam_torchrl.evaluate", f"checkpoint={bad}"]
        runs.append((bad, subprocess.Popen(command, stderr=subprocess.PIPE, text=True, cwd=tmp_path)))
    for (bad, proc), (_, reason) in zip(runs, UNREADABLE):
        stderr = proc.communicate()[1]
        assert proc.returncode != 0 and stderr.strip().splitlines() == [
            f"python -m uam_torchrl.evaluate: error: {bad}: not a readable checkpoint "
            + stderr.strip().split("not a readable checkpoint ", 1)[1]
        ]
        assert f"not a readable checkpoint ({reason}" in stderr


def _newest_checkpoint(run_dir: Path) -> int:
    names = sorted((run_dir / "checkpoints").glob("iter_*.pt")) if (run_dir / "checkpoints").is_dir() else []
    return int(names[-1].stem[5:]) if names else 0


def _checkpoint_dirs(run_dir: Path) -> list[Path]:
    """Where a run (or each seed of a run of seeds) writes its checkpoints."""
    return [run_dir / "checkpoints", *sorted(run_dir.glob("seed_*/checkpoints"))]


def _writing(run_dir: Path, pattern: str) -> bool:
    return any(d.is_dir() and any(d.glob(pattern)) for d in _checkpoint_dirs(run_dir))


def _kill(proc: subprocess.Popen, run_dir: Path, rng: random.Random, mode: str) -> None:
    """SIGKILL ``proc``: at a random moment ("random"), while it writes a checkpoint ("write": a
    temporary file exists, in a run of seeds also a seed's staged checkpoint), or just after its next
    checkpoint ("after")."""
    start = time.monotonic()
    done_before = max(_newest_checkpoint(d.parent) for d in _checkpoint_dirs(run_dir))
    deadline = start + rng.uniform(0.3, 4.0)
    while proc.poll() is None and time.monotonic() < start + 25:  # then a kill at whatever moment
        if mode == "random" and time.monotonic() >= deadline:
            break
        if mode == "write" and _writing(run_dir, ".*.tmp"):
            break
        if mode == "after" and max(_newest_checkpoint(d.parent) for d in _checkpoint_dirs(run_dir)) > done_before:
            time.sleep(rng.uniform(0.0, 0.2))
            break
        time.sleep(0.002)
    proc.kill()
    proc.wait()


KILLS = 3  # one of each kind
# The killable smoke run, 8 iterations: a kill cycle (a process start) gets an iteration or two done.
EIGHT_ITERATIONS = [*(o for o in KILLABLE_RUN if not o.startswith("train.episodes=")), "train.episodes=16"]


def _killed_and_resumed(tmp_path: Path, args: list[str], modes: tuple[str, ...], kills_wanted: int):
    """The run of ``args`` killed ``kills_wanted`` times (cycling through ``modes``) and resumed after
    each, beside the same run uninterrupted; returns (the killed run's directory, the reference's)."""
    reference = tmp_path / "reference"
    with open(tmp_path / "reference_stderr.txt", "w") as stderr:
        uninterrupted = subprocess.Popen(
            [sys.executable, str(ROOT / "run.py"), *args, f"hydra.run.dir={reference}"],
            stdout=subprocess.DEVNULL,
            stderr=stderr,
            cwd=tmp_path,
        )
    run_dir, rng, kills = tmp_path / "killed", random.Random(0), 0
    command = [sys.executable, str(ROOT / "run.py"), *args, f"hydra.run.dir={run_dir}"]
    while kills < kills_wanted and not (run_dir / "metrics.json").exists() and not _seeds_finished(run_dir):
        with open(tmp_path / "stderr.txt", "w") as stderr:
            proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr, cwd=tmp_path)
            _kill(proc, run_dir, rng, modes[kills % len(modes)])
        assert proc.returncode in (0, -9), (tmp_path / "stderr.txt").read_text()[-3000:]
        kills += proc.returncode == -9
        if (run_dir / "config.yaml").is_file() or (run_dir / ".hydra" / "config.yaml").is_file():
            command = [sys.executable, str(ROOT / "run.py"), f"resume={run_dir}"]
    if not (run_dir / "metrics.json").exists() and not _seeds_finished(run_dir):
        done = _run_py(tmp_path, f"resume={run_dir}")
        assert done.returncode == 0, done.stderr[-3000:]
    assert uninterrupted.wait() == 0, (tmp_path / "reference_stderr.txt").read_text()[-3000:]
    assert kills == kills_wanted
    return run_dir, reference


def _seeds_finished(run_dir: Path) -> bool:
    seeds = sorted(run_dir.glob("seed_*"))
    return bool(seeds) and all((d / "metrics.json").is_file() for d in seeds)


@pytest.mark.slow
@pytest.mark.parametrize("device", DEVICES)
def test_a_run_of_seeds_killed_at_random_moments_resumes_to_the_uninterrupted_one(tmp_path, device):
    """Two seeds trained together (commnet_ctde, stacked updates), killed twice (while the seeds'
    checkpoints are staged, and just after a commit) and resumed after each: every
    seed's train_log.csv (timing aside), evaluation and final parameters are the uninterrupted run's,
    bit for bit (on CUDA too: the checkpoints hold the GPU generator). A kill between the commit and
    the last rename lasts microseconds: the next test makes that state by hand."""
    args = ["algo=commnet_ctde", *EIGHT_ITERATIONS, "env.episode_length_s=900", "seeds=[0,1]", f"device={device}"]
    run_dir, reference = _killed_and_resumed(tmp_path, args, ("write", "after"), 2)
    for seed in ("seed_0", "seed_1"):
        assert train_log_without_timing(run_dir / seed) == train_log_without_timing(reference / seed)
        assert read_evaluation(run_dir / seed) == read_evaluation(reference / seed)
        mine, theirs = load_checkpoint(run_dir / seed)["algo"], load_checkpoint(reference / seed)["algo"]
        assert all(torch.equal(mine["actor"][k], theirs["actor"][k]) for k in theirs["actor"])
        assert not list((run_dir / seed / "checkpoints").glob("latest.pt.staged"))


def test_a_kill_inside_a_commit_of_seeds_rolls_forward_after_it_and_back_before_it(tmp_path):
    """Seeds' checkpoints staged, then the commit file, then each renamed to latest.pt: killed after
    the commit, a seed whose staged file is of the committed iteration takes it as its latest.pt
    (and its iter_ file); a staged file of an iteration not committed is dropped."""
    from uam_torchrl.rundir import write_json_atomic
    from uam_torchrl.seeds import COMMIT, STAGED, commit_checkpoints, recover

    def state(iteration: int, **extra) -> dict:
        return {"iteration": iteration, "config": {}, "algo": {}, **extra}

    run_dir = tmp_path / "run"
    seeds = [run_dir / "seed_0", run_dir / "seed_1"]
    for seed in seeds:
        (seed / "checkpoints").mkdir(parents=True)
        torch.save(state(1, replay="r1"), seed / "checkpoints" / "latest.pt")
    commit_checkpoints(run_dir, seeds, [state(1), state(1)], 1)  # nothing staged: iter files only
    for seed in seeds:
        torch.save(state(2, replay="r2"), seed / "checkpoints" / STAGED)
    write_json_atomic(run_dir / "checkpoints" / COMMIT, {"iteration": 2})  # committed; killed before either rename
    recover(run_dir, seeds)
    for seed in seeds:
        assert load_checkpoint(seed / "checkpoints" / "latest.pt")["replay"] == "r2"
        assert load_checkpoint(seed / "checkpoints" / "iter_000002.pt")["iteration"] == 2
        assert not (seed / "checkpoints" / STAGED).exists()
    torch.save(state(3, replay="r3"), seeds[0] / "checkpoints" / STAGED)  # staged, killed before the commit
    recover(run_dir, seeds)
    assert load_checkpoint(seeds[0] / "checkpoints" / "latest.pt")["iteration"] == 2
    assert not (seeds[0] / "checkpoints" / STAGED).exists()
    assert not (seeds[0] / "checkpoints" / "iter_000003.pt").exists()


@pytest.mark.slow
def test_a_run_killed_at_random_moments_resumes_to_the_uninterrupted_run(tmp_path):
    """3 SIGKILLs, one of each kind (at a random moment, while a checkpoint is written, just after
    one), a resume after each: the same train_log.csv (timing columns aside) and the same metrics.json
    as the run that was never killed. Still proves each kind of kill resumes to the same bits and
    that kills in a row compose (was 12 kills of a 24-iteration run, then 6: each kill costs a
    process start, and the run of seeds' kill test covers the same kinds again). The
    uninterrupted reference runs beside the killed one, on the second core."""
    args = ["algo=commnet_ctde", *EIGHT_ITERATIONS, "env.episode_length_s=900"]
    run_dir, reference = _killed_and_resumed(tmp_path, args, ("random", "write", "after"), KILLS)
    assert train_log_without_timing(run_dir) == train_log_without_timing(reference)
    assert read_evaluation(run_dir) == read_evaluation(reference)  # metrics.json and eval_agents.csv
    assert not list((run_dir / "checkpoints").glob(".*.tmp"))


def test_a_resumed_logger_drops_what_was_logged_after_the_checkpoint(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from uam_torchrl.config import LoggerConfig
    from uam_torchrl.loggers import RunLogger

    first = RunLogger(tmp_path, LoggerConfig(tensorboard=True), experiment_name="run", hparams={})
    for iteration in (1, 2, 3, 4):  # killed after iteration 4, its checkpoint at 2
        first.log(iteration, {"iteration": iteration, "services": float(iteration)})
    first.close()
    resumed = RunLogger(tmp_path, LoggerConfig(tensorboard=True), experiment_name="run", hparams={}, resumed_at=2)
    for iteration in (3, 4, 5):
        resumed.log(iteration, {"iteration": iteration, "services": 10.0 * iteration})
    resumed.close()
    assert [int(row["iteration"]) for row in resumed.csv.read()] == [1, 2, 3, 4, 5]
    events = EventAccumulator(str(tmp_path / "tensorboard" / "run"))
    events.Reload()
    assert [(e.step, e.value) for e in events.Scalars("train/services")] == [
        (1, 1.0),
        (2, 2.0),
        (3, 30.0),
        (4, 40.0),
        (5, 50.0),
    ]


def test_a_resumed_wandb_run_holds_the_whole_history_once(tmp_path, monkeypatch):
    """An offline wandb run cannot be cut back: the resumed run starts a new one, given the rows kept
    up to the checkpoint again, and the interrupted one moves out of `wandb sync`'s way."""
    import torchrl.record.loggers as torchrl_loggers

    from uam_torchrl.config import LoggerConfig
    from uam_torchrl.loggers import RunLogger

    monkeypatch.setenv("WANDB_SILENT", "true")
    sent: list[list[tuple[int, float]]] = []

    class Recording(torchrl_loggers.WandbLogger):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            sent.append([])

        def log_metrics(self, metrics, step=None, **kwargs):
            if "train/services" in metrics:
                sent[-1].append((step, metrics["train/services"]))
            return super().log_metrics(metrics, step=step, **kwargs)

    monkeypatch.setattr(torchrl_loggers, "WandbLogger", Recording)
    config = LoggerConfig(wandb=True)
    first = RunLogger(tmp_path, config, experiment_name="run", hparams={})
    for iteration in (1, 2, 3, 4):  # killed after iteration 4, its checkpoint at 2
        first.log(iteration, {"iteration": iteration, "services": float(iteration)})
    first.close()
    interrupted = [p.name for p in (tmp_path / "wandb").glob("offline-run-*")]
    interrupted_record = {p.name: p.read_bytes() for p in (tmp_path / "wandb").glob("offline-run-*/run-*.wandb")}
    resumed = RunLogger(tmp_path, config, experiment_name="run", hparams={}, resumed_at=2)
    for iteration in (3, 4, 5):
        resumed.log(iteration, {"iteration": iteration, "services": 10.0 * iteration})
    resumed.close()
    assert sent[1] == [(1, 1.0), (2, 2.0), (3, 30.0), (4, 40.0), (5, 50.0)]
    current = list((tmp_path / "wandb").glob("offline-run-*"))
    # A new run, not the interrupted one continued. Its directory is named by the second it started
    # in, so within the same second as the interrupted one it has the same name: compare what it holds.
    assert len(current) == 1 and interrupted_record
    assert all(interrupted_record.get(p.name) != p.read_bytes() for p in current[0].glob("run-*.wandb"))
    run_id = (tmp_path / "wandb" / "run_id").read_text().strip()
    assert current[0].name.endswith(f"-{run_id}") and all(name.endswith(f"-{run_id}") for name in interrupted)
    assert list((current[0]).glob("run-*.wandb"))
    assert sorted(p.name for p in (tmp_path / "wandb" / "interrupted").iterdir()) == sorted(interrupted)
