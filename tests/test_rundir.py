"""The run-directory contract (uam_torchrl/rundir.py): the names a run writes, its states, the atomic
writer, and that the modules reading runs need nothing heavier."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from uam_torchrl import rundir


def _imported_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print('\\n'.join(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    return set(done.stdout.split())


def test_the_contract_module_imports_neither_torch_nor_torchrl():
    modules = _imported_after("import uam_torchrl.rundir")
    assert not {"torch", "torchrl", "tensordict"} & modules


@pytest.mark.slow
def test_the_report_does_not_import_training_evaluation_or_loggers_for_file_names():
    modules = _imported_after("import uam_torchrl.report")
    assert not {"uam_torchrl.train", "uam_torchrl.evaluate", "uam_torchrl.loggers", "torchrl.collectors"} & modules


def test_a_finished_run_holds_only_what_the_contract_names(finished_run):
    named = {
        rundir.HYDRA_DIR,
        rundir.RUN_LOG,
        rundir.CONFIG,
        rundir.TRAIN_LOG,
        rundir.CHECKPOINTS,
        rundir.EPISODES_CSV,
        rundir.STEPS_CSV,
        rundir.PASSENGERS_CSV,
        rundir.AGENTS_CSV,
        rundir.VIDEO_GIF,
        rundir.METRICS,
        rundir.ERROR,
        rundir.EVALUATIONS,
        rundir.TENSORBOARD,
        rundir.WANDB,
    }
    held = {p.name for p in finished_run.iterdir()}
    assert held <= named, held - named
    assert {
        rundir.CONFIG,
        rundir.TRAIN_LOG,
        rundir.CHECKPOINTS,
        rundir.METRICS,
        rundir.EPISODES_CSV,
        rundir.AGENTS_CSV,
    } <= held
    assert (finished_run / rundir.CHECKPOINTS / rundir.LATEST_CHECKPOINT).is_file()
    assert rundir.is_finished(finished_run) and rundir.is_run_dir(finished_run)
    assert rundir.saved_config(finished_run) == finished_run / rundir.CONFIG


def test_states_of_a_directory(tmp_path):
    assert not rundir.is_finished(tmp_path) and not rundir.is_run_dir(tmp_path)
    assert rundir.saved_config(tmp_path) is None
    (tmp_path / rundir.HYDRA_DIR).mkdir()
    assert rundir.is_run_dir(tmp_path) and not rundir.is_finished(tmp_path)  # a job that failed or still runs
    (tmp_path / rundir.HYDRA_DIR / rundir.CONFIG).write_text("seed: 1\n")
    assert rundir.saved_config(tmp_path) == tmp_path / rundir.HYDRA_DIR / rundir.CONFIG  # killed before its own
    (tmp_path / rundir.CONFIG).write_text("seed: 1\n")
    assert rundir.saved_config(tmp_path) == tmp_path / rundir.CONFIG
    (tmp_path / rundir.METRICS).write_text("{}")
    assert rundir.is_finished(tmp_path)

    resume_call = tmp_path / "resume_call"
    (resume_call / rundir.HYDRA_DIR).mkdir(parents=True)
    (resume_call / rundir.HYDRA_DIR / "overrides.yaml").write_text("- resume=outputs/x\n")
    assert not rundir.is_run_dir(resume_call)  # Hydra's directory for `run.py resume=...` holds no run


def test_paths_inside_a_run(tmp_path):
    checkpoints = tmp_path / rundir.CHECKPOINTS
    checkpoints.mkdir()
    file = rundir.iteration_file(checkpoints, 7)
    assert file.name == "iter_000007.pt"
    file.touch()
    assert rundir.checkpoints_dir(tmp_path) == checkpoints and rundir.checkpoints_dir(checkpoints) == checkpoints
    assert rundir.run_of(tmp_path) == rundir.run_of(checkpoints) == rundir.run_of(file) == tmp_path


def test_a_write_that_fails_midway_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / rundir.METRICS
    rundir.write_json_atomic(target, {"services_per_episode": 1.0})

    def fail(f):
        f.write(b'{"half')
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        rundir.atomic_write(target, fail)
    assert json.loads(target.read_text()) == {"services_per_episode": 1.0}
    assert [p.name for p in tmp_path.iterdir()] == [rundir.METRICS]


def test_temporaries_of_a_killed_write_are_removed(tmp_path):
    stale = tmp_path / f".{rundir.LATEST_CHECKPOINT}.abc123.tmp"
    stale.write_bytes(b"half a checkpoint")
    (tmp_path / "keep.txt").write_text("x")
    assert rundir.remove_interrupted_writes(tmp_path) == [stale]
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]
    assert rundir.remove_interrupted_writes(tmp_path / "absent") == []


def test_rows_written_compressed_read_back(tmp_path):
    import csv
    import gzip

    path = tmp_path / rundir.STEPS_CSV
    rundir.write_rows_atomic(path, ["episode", "value"], [[0, 1.5], [1, 2.5]], compress=True)
    with gzip.open(path, "rt", newline="") as f:
        assert list(csv.reader(f)) == [["episode", "value"], ["0", "1.5"], ["1", "2.5"]]
