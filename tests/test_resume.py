"""Resuming a run that was cut short: from latest.pt, else the newest iter_*.pt that loads, else from
the start; log rows after the checkpoint are not repeated; temp files of killed writes go away;
unreadable checkpoints are named; a run (and a run of seeds) SIGKILLed at chosen writes
(tests/killed_run.py) resumes to the uninterrupted run's bits."""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from conftest import DEVICES, FOUR_ITERATIONS, KILLABLE_RUN, ROOT, killed_run_py, train_log_without_timing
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


# The killable smoke run with 4 iterations, each checkpointed: a run of seeds killed at two of them.
FOUR_CHECKPOINTS = [*(o for o in KILLABLE_RUN if not o.startswith("train.episodes=")), "train.episodes=8"]


def _start_reference(tmp_path: Path, args: list[str]) -> tuple[Path, subprocess.Popen]:
    """The run of ``args`` never interrupted, started beside the killed one (on the second core)."""
    reference = tmp_path / "reference"
    with open(tmp_path / "reference_stderr.txt", "w") as stderr:
        command = [sys.executable, str(ROOT / "run.py"), *args, f"hydra.run.dir={reference}"]
        return reference, subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr, cwd=tmp_path)


def _wait(tmp_path: Path, uninterrupted: subprocess.Popen) -> None:
    assert uninterrupted.wait() == 0, (tmp_path / "reference_stderr.txt").read_text()[-3000:]


def _resume_to_the_end(run_dir: Path) -> None:
    done = _run_py(run_dir.parent, f"resume={run_dir}")
    assert done.returncode == 0, done.stderr[-3000:]


def _assert_same(mine, theirs, where: str) -> None:
    """``mine`` holds what ``theirs`` holds, every tensor bit for bit (dtype too)."""
    if isinstance(theirs, torch.Tensor):
        assert isinstance(mine, torch.Tensor) and mine.dtype == theirs.dtype, where
        assert torch.equal(mine, theirs), where
    elif isinstance(theirs, dict):
        assert isinstance(mine, dict) and mine.keys() == theirs.keys(), where
        for key, value in theirs.items():
            _assert_same(mine[key], value, f"{where}[{key!r}]")
    elif isinstance(theirs, (list, tuple)):
        assert type(mine) is type(theirs) and len(mine) == len(theirs), where
        for k, (a, b) in enumerate(zip(mine, theirs)):
            _assert_same(a, b, f"{where}[{k}]")
    else:
        assert mine == theirs, where


def _assert_resumed_to(run_dir: Path, reference: Path) -> None:
    """The killed and resumed run is the uninterrupted one: its train_log.csv (timing aside), its
    evaluation (metrics.json, eval_agents.csv), and every iteration's checkpoint (config, parameters,
    Adam's state, counters, random states), tensors bit for bit; no temporary file left."""
    assert train_log_without_timing(run_dir) == train_log_without_timing(reference)
    assert read_evaluation(run_dir) == read_evaluation(reference)
    names = sorted(p.name for p in (reference / "checkpoints").glob("iter_*.pt"))
    assert names and sorted(p.name for p in (run_dir / "checkpoints").glob("iter_*.pt")) == names
    for name in names:
        _assert_same(*(load_checkpoint(d / "checkpoints" / name) for d in (run_dir, reference)), name)
    assert not list((run_dir / "checkpoints").glob(".*.tmp"))


@pytest.mark.slow
def test_a_run_killed_before_inside_and_after_a_checkpoint_write_resumes_to_the_uninterrupted_run(
    tmp_path, finished_run
):
    """The finished FOUR_ITERATIONS run again (checkpoints at iterations 2 and 4), SIGKILLed three times
    at chosen writes (tests/killed_run.py) and resumed after each: before a checkpoint's write starts
    (the state just after the previous checkpoint, plus log rows past it), inside one (its temporary
    file written in full, not renamed), and just after latest.pt's rename (its iteration file not yet
    written); in a row, so they compose. The resumed run is the
    uninterrupted one (the session's finished_run, no run of its own): train_log.csv (timing aside,
    no row twice), evaluation, and every iteration's checkpoint, bit for bit."""
    run_dir = tmp_path / "killed"
    checkpoints = run_dir / "checkpoints"
    # Before iteration 4's latest.pt (the 2nd of this process): rows 3 and 4 logged past checkpoint 2.
    killed_run_py(tmp_path, ("before", "latest.pt", 2), *FOUR_ITERATIONS, f"hydra.run.dir={run_dir}")
    assert _iterations(run_dir) == [1, 2, 3, 4] and load_checkpoint(run_dir)["iteration"] == 2
    assert not list(checkpoints.glob(".*.tmp"))
    # Resumed at 2 (rows 3 and 4 dropped, logged again), killed inside iteration 4's latest.pt: a
    # whole temporary file beside the previous latest.pt, which the next resume removes.
    killed_run_py(tmp_path, ("inside", "latest.pt", 1), f"resume={run_dir}")
    assert _iterations(run_dir) == [1, 2, 3, 4] and load_checkpoint(run_dir)["iteration"] == 2
    assert len(list(checkpoints.glob(".latest.pt.*.tmp"))) == 1
    # Resumed at 2 again, killed just after iteration 4's latest.pt is renamed: its iteration file
    # was never written, and nothing is left to train. The resume writes iter_000004.pt from
    # latest.pt and evaluates, without saving iteration 4 again (with this process's env generators).
    killed_run_py(tmp_path, ("after", "latest.pt", 1), f"resume={run_dir}")
    assert load_checkpoint(run_dir)["iteration"] == 4 and not (checkpoints / "iter_000004.pt").exists()
    _resume_to_the_end(run_dir)
    _assert_resumed_to(run_dir, finished_run)


@pytest.mark.slow
@pytest.mark.parametrize("device", DEVICES)
def test_a_run_of_seeds_killed_in_its_commit_resumes_to_the_uninterrupted_one(tmp_path, device):
    """Two seeds trained together (commnet_ctde, stacked updates), SIGKILLed at chosen writes of the
    seeds' commit (seeds.py: each seed's staged checkpoint, then the commit file, then seed by seed
    the rename to latest.pt and the iteration file), resumed after each: inside seed 1's staged
    checkpoint (seed 0's staged whole, not committed: rolled back), and after the commit file,
    between the seeds' renames, just after seed 0's iteration file is renamed (rolled forward).
    Every seed is the uninterrupted run's: train_log.csv (timing aside), evaluation and every
    iteration's checkpoint, bit for bit (on CUDA too: the checkpoints hold the GPU generator)."""
    from uam_torchrl.seeds import STAGED, committed_iteration

    args = ["algo=commnet_ctde", *FOUR_CHECKPOINTS, "env.episode_length_s=900", "seeds=[0,1]", f"device={device}"]
    reference, uninterrupted = _start_reference(tmp_path, args)
    run_dir = tmp_path / "killed"
    seeds = [run_dir / "seed_0" / "checkpoints", run_dir / "seed_1" / "checkpoints"]
    # Two staged writes an iteration, seed 0's first: the 4th is seed 1's of iteration 2.
    killed_run_py(tmp_path, ("inside", STAGED, 4), *args, f"hydra.run.dir={run_dir}")
    assert committed_iteration(run_dir) == 1 and load_checkpoint(seeds[0] / STAGED)["iteration"] == 2
    assert not (seeds[1] / STAGED).exists() and len(list(seeds[1].glob(f".{STAGED}.*.tmp"))) == 1
    # Resumed at 1, killed inside iteration 3's commit, between its renames: the commit file written,
    # seed 0's staged checkpoint its latest.pt and its iteration file whole, seed 1's still staged.
    # Rolled back, seed 1 would resume at 2 and seed 0 at 3, each in a stack of its own: not the
    # uninterrupted run's bits.
    killed_run_py(tmp_path, ("after", "iter_000003.pt", 1), f"resume={run_dir}")
    assert committed_iteration(run_dir) == 3
    assert load_checkpoint(seeds[0] / "latest.pt")["iteration"] == 3 and not (seeds[0] / STAGED).exists()
    assert load_checkpoint(seeds[1] / STAGED)["iteration"] == 3 and not (seeds[1] / "iter_000003.pt").exists()
    assert load_checkpoint(seeds[1] / "latest.pt")["iteration"] == 2
    _resume_to_the_end(run_dir)
    _wait(tmp_path, uninterrupted)
    for seed in ("seed_0", "seed_1"):
        _assert_resumed_to(run_dir / seed, reference / seed)
        assert not (run_dir / seed / "checkpoints" / STAGED).exists()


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
