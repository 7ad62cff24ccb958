"""A checkpoint is read by torch's weights-only unpickler at every entry point that loads one: a file
whose unpickling would run code is refused unread, in one line with exit 2, and runs nothing; every
malformed checkpoint is one line naming the file and what is wrong; the layout written before the
replay became plain tensors still loads, and `python -m uam_torchrl.checkpoint upgrade` converts it.

The entry points that load a checkpoint file: run.py resume= (cli.resume_config), a resumed training
and its keep_best choice (train: load_checkpoint), a run of seeds' staged checkpoints (seeds.recover),
python -m uam_torchrl.evaluate and python -m uam_torchrl.render (policy.load_policy), and
uam_torchrl.policy.load_policy itself. All of them read files through checkpoint.load_checkpoint,
which is tested here through each of them. The report reads no checkpoint (metrics.json and CSV only).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from conftest import ROOT
from tensordict import TensorDict

from uam_torchrl.checkpoint import (
    CheckpointError,
    load_checkpoint,
    plain_to_tensordict,
    tensordict_to_plain,
)
from uam_torchrl.checkpoint import main as checkpoint_main

PYTHON = sys.executable


class Payload:
    """What a hostile checkpoint holds: unpickling it runs a shell command that leaves ``marker``."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def _payload_state(genuine: dict, marker: Path) -> dict:
    return {**genuine, "notes": Payload(marker)}


@pytest.fixture
def payload_files(finished_run, tmp_path) -> tuple[Path, Path, Path]:
    """(a lone payload .pt, a cut-short run whose every checkpoint carries the payload, the marker a
    payload would create): genuine checkpoints of the finished run with one hostile entry added."""
    marker = tmp_path / "code_ran"
    run_dir = tmp_path / "run"
    shutil.copytree(finished_run, run_dir)
    (run_dir / "metrics.json").unlink()
    for file in (run_dir / "checkpoints").glob("*.pt"):
        torch.save(_payload_state(load_checkpoint(file), marker), file)
    lone = tmp_path / "payload.pt"
    shutil.copy(run_dir / "checkpoints" / "latest.pt", lone)
    return lone, run_dir, marker


def _one_line(proc: subprocess.Popen) -> tuple[int, list[str]]:
    _, stderr = proc.communicate(timeout=300)
    return proc.returncode, [line for line in stderr.strip().splitlines() if "frame/s" not in line]


def test_a_payload_checkpoint_runs_nothing_and_each_command_refuses_it_in_one_line(payload_files, tmp_path):
    """evaluate, render and run.py resume= on payload files, the three at once (one start-up's time
    on two cores): exit 2, one line naming the file and the refused global, nothing executed."""
    lone, run_dir, marker = payload_files
    commands = {
        "python -m uam_torchrl.evaluate": [PYTHON, "-m", "uam_torchrl.evaluate", f"checkpoint={lone}"],
        "python -m uam_torchrl.render": [
            PYTHON,
            "-m",
            "uam_torchrl.render",
            f"checkpoint={lone}",
            f"out={tmp_path / 'episode.gif'}",
        ],
        "run.py": [PYTHON, str(ROOT / "run.py"), f"resume={run_dir}"],
    }
    procs = {
        name: subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        for name, command in commands.items()
    }
    for name, proc in procs.items():
        code, lines = _one_line(proc)
        assert code == 2 and len(lines) == 1, (name, code, lines)
        assert lines[0].startswith(f"{name}: error: ") and "refused unread: it holds posix.system" in lines[0], lines
        assert "python -m uam_torchrl.checkpoint upgrade" in lines[0]
    assert not marker.exists()
    assert not (tmp_path / "episode.gif").exists() and not (run_dir / "metrics.json").exists()


def test_a_payload_is_refused_by_the_python_entry_points(payload_files, tmp_path):
    from uam_torchrl.policy import load_policy
    from uam_torchrl.seeds import STAGED, recover

    lone, run_dir, marker = payload_files
    with pytest.raises(CheckpointError, match=rf"{lone}: refused unread: it holds posix.system"):
        load_policy(lone)
    with pytest.raises(CheckpointError, match=r"no checkpoint in .* loads: .*latest.pt: refused unread"):
        load_checkpoint(run_dir)  # what a resumed training and keep_best read
    with pytest.raises(CheckpointError, match=r"iter_000002.pt: refused unread"):
        load_policy(run_dir, iteration=2)
    seed_dir = tmp_path / "seeds" / "seed_0"
    (seed_dir / "checkpoints").mkdir(parents=True)
    shutil.copy(lone, seed_dir / "checkpoints" / STAGED)  # a run of seeds killed after staging
    with pytest.raises(CheckpointError, match=rf"{STAGED}: refused unread"):
        recover(tmp_path / "seeds", [seed_dir])
    assert not marker.exists()


def _write(path: Path, state) -> Path:
    torch.save(state, path)
    return path


def test_every_malformed_checkpoint_is_one_line_naming_it(finished_run, tmp_path):
    """What python -m uam_torchrl.evaluate refuses before it plays anything: a missing config, a config
    this version refuses, weights that do not fit the config's networks, a truncated file, a folder
    with no checkpoint, a file of numbers, each naming the file and what is wrong."""
    genuine = load_checkpoint(finished_run / "checkpoints" / "latest.pt")
    bad_config = {**genuine["config"], "env": {**genuine["config"]["env"], "reserve": {"soc": 1.5}}}
    actor = genuine["algo"]["actor"]
    name, weight = next((k, v) for k, v in actor.items() if torch.is_tensor(v) and v.dim() == 2)
    wrong_weights = {**genuine["algo"], "actor": {**actor, name: torch.zeros(weight.shape[0] + 1, weight.shape[1])}}
    whole = (finished_run / "checkpoints" / "latest.pt").read_bytes()
    (tmp_path / "truncated.pt").write_bytes(whole[: len(whole) // 2])
    (tmp_path / "empty_run").mkdir()
    cases = {
        _write(tmp_path / "no_config.pt", {k: v for k, v in genuine.items() if k != "config"}): (
            r"no_config.pt: not a checkpoint of a run of this project: its 'config' entry is missing, expected a dict"
        ),
        _write(tmp_path / "old_config.pt", {**genuine, "config": bad_config}): (
            r"old_config.pt: its saved config no longer validates: env.reserve.soc = 1.5 is not allowed"
        ),
        _write(tmp_path / "wrong_weights.pt", {**genuine, "algo": wrong_weights}): (
            r"wrong_weights.pt: its 'algo' weights do not fit the networks its config builds \(.*does not fit the"
        ),
        tmp_path / "truncated.pt": r"truncated.pt: not a readable checkpoint \(RuntimeError: PytorchStreamReader",
        tmp_path / "empty_run": r"no checkpoint at .*empty_run \(looked for the file, latest.pt and iter_\*.pt",
        _write(tmp_path / "numbers.pt", [1, 2, 3]): r"numbers.pt: not a checkpoint of this project",
    }
    from uam_torchrl.evaluate import prepare_evaluation

    for path, message in cases.items():  # in this process: what the command line catches and prints
        with pytest.raises((CheckpointError, FileNotFoundError), match=message):
            prepare_evaluation(path, [], tmp_path / "out" / path.name)
    # Two through the command line, at once: one line, exit 2.
    shown = [tmp_path / "no_config.pt", tmp_path / "truncated.pt"]
    procs = {
        path: subprocess.Popen(
            [PYTHON, "-m", "uam_torchrl.evaluate", f"checkpoint={path}", f"out={tmp_path / 'out' / path.name}"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
        )
        for path in shown
    }
    for path, proc in procs.items():
        code, lines = _one_line(proc)
        assert code == 2 and len(lines) == 1, (path.name, lines)
        assert lines[0].startswith("python -m uam_torchrl.evaluate: error: ") and re.search(cases[path], lines[0])
    assert not (tmp_path / "out").exists()


def test_an_iteration_that_does_not_exist_lists_those_that_do(finished_run):
    from uam_torchrl.policy import load_policy

    with pytest.raises(
        FileNotFoundError, match=r"iteration = 3: no checkpoint .*iter_000003.pt; the run has iterations \[2, 4\]"
    ):
        load_policy(finished_run, iteration=3)


def _old_layout_replay_state() -> dict:
    """A replay as checkpoints before 2026-12-25 held it: the TensorDict itself, nested batch sizes."""
    transitions = TensorDict(
        {"agents": TensorDict({"observation": torch.randn(6, 3, 4)}, batch_size=[6, 3]), "done": torch.zeros(6, 1)},
        batch_size=[6],
    )
    return {"transitions": transitions, "cursor": 6, "write_count": 6}


def test_the_replay_is_stored_as_plain_tensors_with_its_nested_batch_sizes():
    old = _old_layout_replay_state()["transitions"]
    plain = tensordict_to_plain(old)
    assert plain["batch_size"] == [6] and plain["fields"]["agents"]["batch_size"] == [6, 3]
    back = plain_to_tensordict(plain)
    assert back.batch_size == old.batch_size and back["agents"].batch_size == old["agents"].batch_size
    assert (back == old).all()
    assert plain_to_tensordict(old) is old  # an old checkpoint's tensordict is taken as it is
    with pytest.raises(CheckpointError, match=r"a stored tensordict holds \['rows'\], expected"):
        plain_to_tensordict({"rows": 1})


def test_an_old_layout_checkpoint_loads_and_upgrade_makes_it_plain(tmp_path, capsys):
    """The layout before 2026-12-25 (its replay a pickled TensorDict) passes the safe loader through
    the globals tensordict allowlists; upgrade rewrites it as plain tensors, which torch alone reads
    with weights_only=True, and leaves a file already plain as it is."""
    state = {"iteration": 1, "config": {}, "algo": {}, "replay": _old_layout_replay_state()}
    old = _write(tmp_path / "old.pt", state)
    assert load_checkpoint(old)["replay"]["transitions"].batch_size == torch.Size([6])
    upgrade = [PYTHON, "-m", "uam_torchrl.checkpoint", "upgrade"]
    done = subprocess.run([*upgrade, str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 0 and f"{old}: converted" in done.stdout, done.stderr
    alone = "import sys, torch; torch.load(sys.argv[1], weights_only=True); print('tensordict' in sys.modules)"
    plain = subprocess.run([PYTHON, "-c", alone, str(old)], capture_output=True, text=True)
    assert plain.returncode == 0 and plain.stdout.strip() == "False", plain.stderr[-2000:]
    # The command's other answers in this process (`python -m` was run above): one start-up less each.
    assert checkpoint_main(["upgrade", str(old)]) == 0
    assert "in today's layout already; left as it is" in capsys.readouterr().out
    assert checkpoint_main(["upgrade", str(tmp_path / "nowhere")]) == 2
    assert "nowhere: no such file or directory" in capsys.readouterr().err


def test_upgrade_says_it_unpickles_a_file_the_safe_loader_refuses(tmp_path, capsys):
    marker = tmp_path / "code_ran"
    hostile = _write(tmp_path / "hostile.pt", {"iteration": 1, "config": {}, "algo": {}, "x": Payload(marker)})
    assert checkpoint_main(["upgrade", str(hostile)]) == 0
    # The user asked for it knowingly: the file is unpickled (its code runs), after a warning naming it.
    assert f"warning: {hostile}: the safe loader refuses it; unpickling it" in capsys.readouterr().err
    assert marker.exists()
    assert load_checkpoint(hostile)["x"] == 0  # os.system's exit status, all that is left of it


@pytest.mark.slow  # four smoke trainings
@pytest.mark.parametrize("algo", ["commnet_ctde", "dqn", "commnet_mappo", "greedy_local"])
def test_every_trainer_writes_checkpoints_torch_alone_loads_safely(algo, tmp_path, monkeypatch):
    """A run of each trainer (TD actor-critic with replay, DQN with replay, PPO, a rule), its
    latest.pt kept with the replay a resume needs: every file loads with weights_only=True in a
    process that never imports tensordict, and the checkpoint evaluates."""
    import uam_torchrl.train as train_module
    from uam_torchrl import cli
    from uam_torchrl.evaluate import evaluate_checkpoint

    monkeypatch.setattr(train_module, "drop_resume_only", lambda *args, **kwargs: None)
    monkeypatch.chdir(tmp_path)
    run_dir = tmp_path / algo
    smoke = ["train=smoke", "logger=csv", "eval.episodes=2", "eval.num_envs=2", "eval.video=false"]
    assert cli.main([f"algo={algo}", *smoke, f"hydra.run.dir={run_dir}"]) == 0
    files = sorted(str(p) for p in (run_dir / "checkpoints").glob("*.pt"))
    alone = (
        "import sys, torch\n"
        "for f in sys.argv[1:]:\n"
        "    s = torch.load(f, weights_only=True)\n"
        "    print(f.rsplit('/', 1)[1], s.get('replay') is not None)\n"
        "assert 'tensordict' not in sys.modules\n"
    )
    loaded = subprocess.run([PYTHON, "-c", alone, *files], capture_output=True, text=True)
    assert loaded.returncode == 0, loaded.stderr[-3000:]
    replay_kept = dict(line.split() for line in loaded.stdout.splitlines())
    assert replay_kept["latest.pt"] == str(algo in ("commnet_ctde", "dqn"))  # what an exact resume needs
    metrics, _ = evaluate_checkpoint(run_dir, ["eval.episodes=1", "eval.num_envs=1"], tmp_path / "evaluated")
    assert metrics["episodes"] == 1
