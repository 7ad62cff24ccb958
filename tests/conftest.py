from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from hypothesis import HealthCheck, settings

from uam_torchrl.env import EnvConfig, UAMEnv

settings.register_profile(
    "uam", deadline=None, max_examples=12, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.load_profile("uam")
# `make test` runs the files on one pytest-xdist worker per core: each worker and the run.py processes
# it starts keep to one torch thread, as jobs side by side do (threads=1), since two threads against
# a busy core are many times slower, not faster.
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ["OMP_NUM_THREADS"] = "1"
    torch.set_num_threads(1)
else:
    torch.set_num_threads(min(2, torch.get_num_threads()))

# The devices a device-dependent test runs on: the CPU, and CUDA where this machine has it
# (`pytest -k cuda` selects those; bench/gpu_check.sh runs them on a GPU machine).
CUDA = pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA"))
DEVICES = ["cpu", CUDA]

DALLAS_SITES = {
    "A": {"id": "A", "name": "DFW Airport", "latitude": 32.8998, "longitude": -97.0403},
    "B": {"id": "B", "name": "Fort Worth", "latitude": 32.7555, "longitude": -97.3308},
    "C": {"id": "C", "name": "Downtown Dallas", "latitude": 32.7767, "longitude": -96.7970},
    "D": {"id": "D", "name": "Dallas Love Field", "latitude": 32.8471, "longitude": -96.8518},
    "E": {"id": "E", "name": "Frisco", "latitude": 33.1507, "longitude": -96.8236},
}


def write_map(directory: Path, rates: dict[str, float], *, half_width_m: float = 32_000.0, name: str = "test") -> str:
    """A map file holding the Dallas sites named in ``rates`` (id -> arrivals per hour)."""
    sites = [dict(DALLAS_SITES[k], arrivals_per_h=float(r)) for k, r in rates.items()]
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"name": name, "area_half_width_m": half_width_m, "vertiports": sites}))
    return str(path)


@pytest.fixture
def dfw_love_map(tmp_path) -> str:
    """DFW (busy) and Love Field (no demand): every passenger at DFW flies to Love Field."""
    return write_map(tmp_path, {"A": 120.0, "D": 0.0}, name="dfw_love")


def make_env(num_envs: int = 2, seed: int = 0, **overrides) -> UAMEnv:
    return UAMEnv(EnvConfig(**overrides), num_envs=num_envs, seed=seed)


ROOT = Path(__file__).resolve().parents[1]
# 16 smoke iterations with a checkpoint after each: long enough to be killed mid-training, with the
# smallest evaluation (tests/test_resume.py, tests/test_sweep_continuation.py).
KILLABLE_RUN = [
    "train=smoke",
    "train.episodes=32",
    "train.num_envs=2",
    "train.checkpoint_every=1",
    "logger=csv",
    "eval.episodes=2",
    "eval.num_envs=2",
    "eval.video=false",
]
# A 4-iteration commnet_ctde run with checkpoints at iterations 2 and 4: a few seconds.
FOUR_ITERATIONS = [
    "algo=commnet_ctde",
    "train=smoke",
    "train.episodes=8",
    "train.num_envs=2",
    "train.checkpoint_every=2",
    "logger=csv",
    "eval.episodes=2",
    "eval.num_envs=2",
    "eval.video=false",
]


def train_log_without_timing(run_dir: Path) -> list[dict]:
    """A run's train_log.csv rows without the columns that time it (they differ run to run), nor
    ``seeds_together`` (what a seed of a run of seeds logs beside them)."""
    from uam_torchrl.loggers import TIME_COLUMNS

    with open(run_dir / "train_log.csv") as f:
        return [
            {k: v for k, v in row.items() if k not in (*TIME_COLUMNS, "seeds_together")} for row in csv.DictReader(f)
        ]


def run_py(cwd: Path, *args: str, **kwargs) -> subprocess.CompletedProcess:
    """``python run.py args`` in ``cwd``, as a user runs it."""
    return subprocess.run(
        [sys.executable, str(ROOT / "run.py"), *args], capture_output=True, text=True, cwd=cwd, **kwargs
    )


KILLED_RUN = ROOT / "tests" / "killed_run.py"


def killed_run_py(cwd: Path, kill: tuple[str, str, int], *args: str, **kwargs) -> subprocess.CompletedProcess:
    """``python run.py args`` in ``cwd``, SIGKILLed by itself at ``kill`` = (when, file name, nth write
    of it in the process) through tests/killed_run.py; fails unless the kill happened."""
    when, name, nth = kill
    command = [sys.executable, str(KILLED_RUN), when, name, str(nth), str(ROOT / "run.py"), *args]
    done = subprocess.run(command, capture_output=True, text=True, cwd=cwd, **kwargs)
    assert done.returncode == -9, f"not killed at {kill} (exit code {done.returncode}):\n{done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="session")
def finished_run(tmp_path_factory) -> Path:
    """A finished FOUR_ITERATIONS run; copy it before changing anything in it."""
    run_dir = tmp_path_factory.mktemp("resume") / "finished"
    done = run_py(run_dir.parent, *FOUR_ITERATIONS, f"hydra.run.dir={run_dir}")
    assert done.returncode == 0, done.stderr[-3000:]
    return run_dir


# `make test-quick` is `pytest -m "not slow"`: the inner loop, without whole runs, sweeps and
# subprocess benches (`make test` and CI run everything). A test is slow when marked so in its file
# (@pytest.mark.slow: it trains, sweeps or compiles for seconds), or when it uses a module fixture
# that trains runs for its tests alone (below: the report's sweep of 8 runs, test_render's run).
# finished_run is not slow: one short run, shared by the quick loop's CLI refusals (test_cli_errors)
# and run-directory checks.
WHOLE_RUN_FIXTURES = {"trained_run", "smoke_sweep"}


def assert_stacked_step_is_each_seeds_own(stacked, singles, columns, *, entropy_bonus: bool = False) -> None:
    """One step of ``stacked`` (a StackedTD) on every seed's first mini-batch of ``columns`` (each
    seed's ``draws``) gives each seed the losses, diagnostics and gradients of its own step with
    ``singles`` (the same seeds' algorithms), to 1e-6: a seed computing with another's parameters
    or batch, or reducing over another's, fails it."""
    from uam_torchrl.algorithms.stacked_td import _Nets

    out = stacked.losses({key: torch.stack([c[key][0] for c in columns]) for key in columns[0]})
    (out["loss_objective"] + out["loss_critic"] + out.get("loss_entropy", 0.0)).sum().backward()
    for k, single in enumerate(singles):
        own = single.losses({key: c[0] for key, c in columns[k].items()})
        assert ("loss_entropy" in own) == entropy_bonus
        for name in ("loss_objective", "loss_critic", "loss_entropy"):
            if name in own:
                assert out[name][k].item() == pytest.approx(own[name].item(), rel=1e-6, abs=1e-9), name
        for name in ("entropy", "explained_variance"):  # diagnostics, logged: each seed's own
            assert out[name][k].item() == pytest.approx(own[name].item(), abs=1e-6), name
        (own["loss_objective"] + own["loss_critic"] + own.get("loss_entropy", 0.0)).backward()
        theirs = dict(_Nets(single).named_parameters())  # the seed's parameters under the stack's names
        for name in stacked.names:
            grad = stacked._seed_view(name, stacked.params[name].grad)[k]
            assert torch.allclose(grad, theirs[name].grad, rtol=1e-6, atol=1e-6), name


def pytest_collection_modifyitems(config, items):
    for item in items:
        if WHOLE_RUN_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
