"""Every script `make bench` and `make soak` run still runs: each command of the two targets, read from
the Makefile itself, at a tiny size in its own process, its report written into tmp_path (never into
bench/results/) and read back. A command added to either target that this file does not know fails
here by name, so a new bench script cannot go unchecked (issue #45 item 7: `make bench` had stopped
at its second script, profile_env.py wrapping a method the env no longer had)."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from uam_torchrl.env import compile as step_compile

ROOT = Path(__file__).resolve().parents[1]
TARGETS = ("bench", "soak")
TINY_ENVS = "2"


def make_commands(targets=TARGETS) -> list[tuple[str, tuple[str, ...]]]:
    """(target, the command's words after the interpreter) for each recipe line of ``targets``."""
    commands, target = [], None
    # A recipe line continued with a backslash is one command.
    for line in (ROOT / "Makefile").read_text().replace("\\\n", " ").splitlines():
        if not line.startswith("\t"):
            rule = re.match(r"^([\w.-]+)\s*:(?!=)", line)
            target = rule.group(1) if rule else None
            continue
        if target in targets and line.strip():
            words = shlex.split(line.strip().lstrip("@-"))
            # Not `$(BIN)/python <script>`: kept whole, so the test names it as unknown.
            commands.append((target, tuple(words[1:]) if words[0] == "$(BIN)/python" else tuple(words)))
    return commands


def _env_throughput(out: Path) -> tuple[list[str], Path]:
    # Eager only: its compile (10-30 s) is the one profile_env.py --compile below already runs through a bench.
    options = ["--num-envs", TINY_ENVS, "--steps", "3", "--repeats", "1", "--compile", "false", "--output"]
    return options, out / "env_throughput.json"


def _profile(out: Path) -> tuple[list[str], Path]:
    return ["--num-envs", TINY_ENVS, "--steps", "3", "--output"], out / "profile.txt"


def _scale(out: Path) -> tuple[list[str], Path]:
    # Its smallest grid: one fleet on the Dallas map (2 point processes: paper and k-nearest). No training
    # row: its process took 12 s more, and tests/test_scale_bench.py runs one.
    grid = ["--agents", "2", "--vertiports", "5", "--agent-slots", TINY_ENVS, "--seconds", "0.01", "--train-agents"]
    return [*grid, "--threads", "1", "--out"], out / "scale.json"


def _soak(out: Path) -> tuple[list[str], Path]:
    # It runs at least one whole config however few agent-steps are asked for (about 2·10^4 here).
    return ["--agent-steps", "1000", "--threads", "1", "--out"], out / "soak.json"


def _rollout_memory(out: Path) -> tuple[list[str], Path]:
    return ["--points", "4x2", "--out"], out / "rollout_memory"


def _check_rollout_memory(out: Path) -> None:
    (point,) = json.loads(out.with_suffix(".json").read_text())["points"]
    assert point["num_agents"] == 4 and point["estimate_bytes"] == point["rollout_bytes"] > 0, point
    assert out.with_suffix(".md").read_text().startswith("| aircraft | envs |")


def _check_env_throughput(report_file: Path) -> None:
    report = json.loads(report_file.read_text())
    assert report["benchmark"] == "env_throughput" and {"date", "torch", "threads", "cpu", "targets"} <= set(report)
    (row,) = report["results"]
    assert row["num_envs"] == int(TINY_ENVS) and row["compiled"] is False and row["agent_steps_per_s"] > 0


def _check_profile(compiled: bool):
    def check(report_file: Path) -> None:
        text = report_file.read_text()
        # Without a C++ compiler the env warns and runs eager, and the profile says so.
        step = "compiled" if compiled and step_compile.unavailable_reason(torch.device("cpu")) is None else "eager"
        assert text.startswith(f"UAMEnv profile: num_envs={TINY_ENVS}, 3 steps, {step} step"), text[:200]
        table = text.split("phase (wall clock)", 1)[1].split("\n\n", 1)[0].splitlines()[1:]
        rows = {line.rsplit(maxsplit=2)[0].strip(): line for line in table}
        assert list(rows)[0] == "UAMEnv._step" and rows["UAMEnv._step"].endswith("100%"), table
        assert {"phase _fly", "phase _finish", "PassengerQueues.arrive", "observation.pack"} <= set(rows), table
        # The parts inside the phases only when eager (a clock in a compiled phase would break its graph).
        assert ("UAMEnv._observation" in rows) is (step == "eager"), table
        assert "Operators (torch.profiler" in text

    return check


def _check_scale(report_file: Path) -> None:
    report = json.loads(report_file.read_text())
    assert {"points", "training", "fits", "slopes", "memory_limit", "agent_slots"} <= set(report)
    # A failed point is recorded, not raised: the bench still exits 0, so its error is looked for here.
    assert [(p["nearest"], "error" in p) for p in report["points"]] == [(False, False), (True, False)], report
    assert all(p["agent_steps_per_s"] > 0 for p in report["points"]) and report["training"] == []
    assert report_file.with_suffix(".md").read_text().startswith("| J | N |")
    assert report_file.with_suffix(".png").stat().st_size > 0


def _check_soak(report_file: Path) -> None:
    report = json.loads(report_file.read_text())
    assert report["violation_count"] == 0, report["violations"]
    assert report["agent_steps"] >= 1000 and report["configs"] >= 1 and report["refused_inputs"] > 0


# Each known command of the two targets: its tiny options (ending in the output flag, the report's
# path follows), and the check of its report.
TINY = {
    ("bench/env_throughput.py",): (_env_throughput, _check_env_throughput),
    ("bench/profile_env.py",): (_profile, _check_profile(compiled=False)),
    ("bench/profile_env.py", "--compile"): (_profile, _check_profile(compiled=True)),
    ("bench/scale.py",): (_scale, _check_scale),
    ("bench/soak.py",): (_soak, _check_soak),
    ("bench/rollout_memory.py",): (_rollout_memory, _check_rollout_memory),
}


def test_the_makefile_targets_run_only_known_commands():
    commands = make_commands()
    assert {target for target, _ in commands} == set(TARGETS), f"no recipe read for a target: {commands}"
    unknown = [f"make {target}: {shlex.join(words)}" for target, words in commands if words not in TINY]
    assert not unknown, f"commands tests/test_bench_scripts.py has no tiny size for (add them to TINY): {unknown}"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("target", "words"), [pytest.param(t, w, id=f"{t}: {shlex.join(w)}") for t, w in make_commands()]
)
def test_each_command_runs_at_a_tiny_size(target, words, tmp_path):
    if words not in TINY:
        pytest.fail(f"make {target} runs `{shlex.join(words)}`, which has no tiny size in TINY")
    tiny, check = TINY[words]
    options, report_file = tiny(tmp_path)
    # One torch thread, as the suite's jobs keep to (tests/conftest.py): the cores are shared.
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    committed = _results()
    done = subprocess.run(
        [sys.executable, *words, *options, str(report_file)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, f"make {target}: {shlex.join(words)}\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    written = report_file if report_file.suffix else report_file.with_suffix(".json")
    assert written.exists(), f"{shlex.join(words)} wrote no {written.name}:\n{done.stdout[-2000:]}"
    check(report_file)
    assert _results() == committed, "it wrote into bench/results/ besides its --output"


def _results() -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in (ROOT / "bench" / "results").iterdir()}


def _profile_env():
    spec = importlib.util.spec_from_file_location("profile_env_bench", ROOT / "bench" / "profile_env.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_profile_env_names_a_step_part_the_env_no_longer_has(monkeypatch):
    """A renamed method stops the profile with one line naming it, before anything is wrapped."""
    from uam_torchrl.env import UAMEnv

    profile_env = _profile_env()
    step = UAMEnv._step
    monkeypatch.setattr(profile_env, "STEP_PARTS", (*profile_env.STEP_PARTS, (UAMEnv, "_pack", False)))
    with pytest.raises(SystemExit, match=r"uam_torchrl\.env\.uam_env\.UAMEnv\._pack no longer exists; .*STEP_PARTS"):
        profile_env._instrument(profile_env.Timings(), compiled=False)
    assert UAMEnv._step is step  # nothing was wrapped


def test_profile_env_names_a_step_part_that_never_ran():
    profile_env = _profile_env()
    with pytest.raises(SystemExit, match=r"UAMEnv\._step, UAMEnv\._reset, .* never ran"):
        profile_env._check_called(profile_env.Timings(), compiled=True)
