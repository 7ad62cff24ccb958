"""Finding and reading a sweep's run directories: the report's only input.

A run directory is one that Hydra made for a job (it has ``.hydra/``) or one that holds a
``metrics.json``. A run with ``metrics.json`` is finished; one without is failed (``error.txt``,
written by ``run.py``, says why) or still running.
"""

from __future__ import annotations

import csv
import gzip
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import yaml

from uam_torchrl.components import is_trainable
from uam_torchrl.eval_agents import read_agents_csv
from uam_torchrl.rundir import (
    AGENTS_CSV,
    EPISODES_CSV,
    ERROR,
    IMITATION_DIR,
    METRICS,
    NOT_RUNS,
    STEPS_CSV,
    TRAIN_LOG,
    is_run_dir,
    saved_config,
)

# Config keys that may differ between runs of one table row: the seed, and what does not change results.
_NOT_SETTING = ("seed", "threads", "device", "resume", "hydra", "logger", "eval.num_envs", "train.checkpoint_every")
REQUIRED_METRICS = (
    "algo",
    "obs",
    "seed",
    "episodes",
    "services_per_episode",
    "reward_per_episode",
    "landings_per_agent",
    "vertiport_types_per_agent",
    "per_agent",
    "per_agent_variance",
)
# What the tables and figures beside the paper's numbers read: the paper's counting, the start pad
# included. metrics.json files written before it was added lack these.
PAPER_COUNTING_METRICS = (
    "landings_per_agent_incl_start",
    "vertiport_types_per_agent_incl_start",
    "per_agent.landings_incl_start",
    "per_agent.vertiport_types_incl_start",
    "per_agent_variance.landings_incl_start",
    "per_agent_variance.vertiport_types_incl_start",
)


class ReportError(ValueError):
    """Input the report cannot use; the message names the file."""


@dataclass
class FailedRun:
    path: Path
    name: str
    reason: str


@dataclass
class Run:
    path: Path
    name: str  # relative to the sweep root
    metrics: dict
    _steps: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def algo(self) -> str:
        return self.metrics["algo"]

    @property
    def label(self) -> str:
        return self.metrics.get("label") or self.algo

    @property
    def obs(self) -> str:
        return self.metrics["obs"]

    @property
    def seed(self) -> int:
        return int(self.metrics["seed"])

    @cached_property
    def config(self) -> dict:
        path = saved_config(self.path)
        return (yaml.safe_load(path.read_text()) or {}) if path is not None else {}

    @cached_property
    def train_log(self) -> dict[str, np.ndarray]:
        """Columns of train_log.csv (empty for algorithms that do not train)."""
        path = self.path / TRAIN_LOG
        if not path.is_file():
            return {}
        with path.open() as f:
            rows = list(csv.DictReader(f))
        if not rows:
            return {}
        # A resumed run repeats the iterations after its last checkpoint: the later rows win.
        by_iteration = {row.get("iteration"): row for row in rows}
        rows = sorted(by_iteration.values(), key=lambda row: _number(row.get("iteration")))
        return {name: np.array([_number(row.get(name)) for row in rows]) for name in rows[0]}

    @cached_property
    def imitation(self) -> dict | None:
        """The evaluation of its policy after imitation alone (``train.imitate``), or None."""
        path = self.path / IMITATION_DIR / METRICS
        return json.loads(path.read_text()) if path.is_file() else None

    @property
    def trains(self) -> bool:
        trainer = self.config.get("trainer", {}).get("name")
        return trainer is None or is_trainable(trainer)

    @cached_property
    def episodes(self) -> dict[str, np.ndarray]:
        """eval_episodes.csv as arrays of (E, J); per-episode values are repeated over the agents."""
        path = self.path / EPISODES_CSV
        if not path.is_file():
            raise ReportError(f"{path} is missing: the run's per-episode values are needed for box plots")
        with path.open() as f:
            rows = list(csv.DictReader(f))
        if not rows:
            raise ReportError(f"{path} has no rows")
        episodes = 1 + max(int(r["episode"]) for r in rows)
        agents = 1 + max(int(r["agent"]) for r in rows)
        out = {}
        for name in rows[0]:
            if name in ("episode", "agent"):
                continue
            grid = np.full((episodes, agents), np.nan)
            for r in rows:
                grid[int(r["episode"]), int(r["agent"])] = _number(r[name])
            out[name] = grid
        return out

    def steps(self, episode: int = 0) -> dict[str, np.ndarray]:
        """One evaluation episode from eval_steps.csv.gz: each column as (T + 1, J); read once."""
        if episode not in self._steps:
            self._steps[episode] = self._read_steps(episode)
        return self._steps[episode]

    def _read_steps(self, episode: int) -> dict[str, np.ndarray]:
        path = self.path / STEPS_CSV
        if not path.is_file():
            raise ReportError(f"{path} is missing: trajectories and energy curves are drawn from it")
        rows = []
        try:
            with gzip.open(path, "rt", newline="") as f:
                reader = csv.reader(f)
                header = next(reader)
                for row in reader:
                    e = int(row[0])
                    if e == episode:
                        rows.append(row)
                    elif e > episode:
                        break
        except (OSError, EOFError, ValueError, StopIteration) as error:
            raise ReportError(f"{path} cannot be read ({error})") from None
        if not rows:
            raise ReportError(f"{path} has no rows for episode {episode}")
        try:
            table = np.array(rows, dtype=float)
            steps, agents = int(table[:, 1].max()) + 1, int(table[:, 2].max()) + 1
            return {name: table[:, 3 + k].reshape(steps, agents) for k, name in enumerate(header[3:])}
        except ValueError as error:
            raise ReportError(f"{path} is malformed for episode {episode} ({error})") from None


def _number(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float("nan")


def _read_metrics(path: Path) -> dict:
    try:
        metrics = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ReportError(
            f"{path} is not valid JSON ({error}); rerun the evaluation "
            "(python -m uam_torchrl.evaluate checkpoint=<run dir>) or remove the run"
        ) from None
    if not isinstance(metrics, dict):
        raise ReportError(f"{path} holds {type(metrics).__name__}, expected a JSON object of metrics")
    agents_csv = path.parent / AGENTS_CSV  # the per-agent arrays (an earlier evaluation kept them in metrics.json)
    if agents_csv.is_file():
        try:
            metrics.update(read_agents_csv(agents_csv))
        except (OSError, UnicodeDecodeError, ValueError) as error:
            raise ReportError(f"{error}; evaluate the run again or remove it") from None
    missing = [key for key in REQUIRED_METRICS if key not in metrics]
    if missing:
        raise ReportError(f"{path} lacks {', '.join(missing)}; it was not written by uam_torchrl.evaluate")
    missing = [key for key in PAPER_COUNTING_METRICS if not _has(metrics, key)]
    if missing:
        raise ReportError(
            f"{path} lacks {', '.join(missing)} (the paper's counting, start pad included): it was "
            "written by an earlier uam_torchrl.evaluate. Evaluate the run again (move this file aside, "
            f"then python -m uam_torchrl.evaluate checkpoint={path.parent} out={path.parent}) "
            "or remove the run"
        )
    return metrics


def _has(metrics: dict, dotted_key: str) -> bool:
    """Whether ``metrics`` holds ``dotted_key``; "per_agent.landings_incl_start" looks inside per_agent."""
    value = metrics
    for part in dotted_key.split("."):
        if not isinstance(value, dict) or part not in value:
            return False
        value = value[part]
    return True


def _failure_reason(run_dir: Path) -> str:
    error = run_dir / ERROR
    if error.is_file():
        lines = [line for line in error.read_text(errors="replace").strip().splitlines() if line.strip()]
        return lines[-1] if lines else "error.txt is empty"
    return "no metrics.json and no error.txt: the job died without a Python error or is still running"


def discover(root: str | Path, name_from: Path | None = None) -> tuple[list[Run], list[FailedRun]]:
    """Every run under ``root`` (a multirun directory, several of them, or one run), named by its
    path relative to ``name_from`` (default: ``root``)."""
    root = Path(root)
    if not root.exists():
        raise ReportError(f"{root} does not exist")
    if not root.is_dir():
        raise ReportError(f"{root} is not a directory; give a multirun directory (or a run directory)")
    runs, failed = [], []
    candidates = [root] if is_run_dir(root) else []
    candidates += sorted(
        p for p in root.rglob("*") if p.is_dir() and not (NOT_RUNS & set(p.relative_to(root).parts)) and is_run_dir(p)
    )
    base = name_from or root
    for run_dir in candidates:
        # resolved: several sources are named from their common (absolute) parent
        name = str(run_dir.resolve().relative_to(base.resolve())) if run_dir != base else run_dir.name
        metrics_path = run_dir / METRICS
        if metrics_path.is_file():
            runs.append(Run(run_dir, name, _read_metrics(metrics_path)))
        else:
            failed.append(FailedRun(run_dir, name, _failure_reason(run_dir)))
    if not runs:
        what = f"; {len(failed)} run directories have no metrics.json" if failed else ""
        raise ReportError(
            f"no finished runs under {root} (no metrics.json found){what}. "
            "Give the directory a sweep wrote, e.g. multirun/paper/<date>"
        )
    return runs, failed


@dataclass
class Setting:
    """All seeds of one (label, observability)."""

    label: str
    obs: str
    runs: list[Run] = field(default_factory=list)

    @property
    def algo(self) -> str:
        return self.runs[0].algo

    def values(self, key: str) -> np.ndarray:
        return np.array([float(run.metrics[key]) if run.metrics.get(key) is not None else np.nan for run in self.runs])

    def nested(self, group: str, key: str) -> np.ndarray:
        return np.array(
            [float(v) if (v := run.metrics.get(group, {}).get(key)) is not None else np.nan for run in self.runs]
        )


def _flatten(mapping: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def setting_difference(a: Run, b: Run) -> str:
    """The first configuration key (other than the seed and bookkeeping) on which two runs differ."""
    if not a.config or not b.config:
        return ""  # runs without a saved configuration cannot be compared; their metrics still can
    fa, fb = _flatten(a.config), _flatten(b.config)
    for key in sorted(set(fa) | set(fb)):
        if any(key == skip or key.startswith(skip + ".") for skip in _NOT_SETTING):
            continue
        if fa.get(key) != fb.get(key):
            return f"{key} ({fa.get(key)!r} vs {fb.get(key)!r})"
    return ""


def group_settings(runs: list[Run]) -> tuple[dict[tuple[str, str], Setting], list[str]]:
    """Runs by (label, obs); a second run of the same seed (two sweeps that share a job) is left
    out, and said so in the returned notes."""
    out: dict[tuple[str, str], Setting] = {}
    notes = []
    for run in sorted(runs, key=lambda r: (r.label, r.obs, r.seed, r.name)):
        setting = out.setdefault((run.label, run.obs), Setting(run.label, run.obs))
        if setting.runs:
            difference = setting_difference(setting.runs[0], run)
            if difference:
                raise ReportError(
                    f"{setting.runs[0].name} and {run.name} are both {run.label!r} ({run.obs}) but differ "
                    f"in {difference}: report them separately, or give one a label= of its own"
                )
        twin = next((other for other in setting.runs if other.seed == run.seed), None)
        if twin is not None:
            notes.append(
                f"{run.name} repeats seed {run.seed} of {run.label} ({run.obs}) already read from "
                f"{twin.name}; it is left out"
            )
            continue
        if setting.runs and setting.runs[0].algo != run.algo:
            raise ReportError(
                f"runs labelled {run.label!r} ({run.obs}) come from different algorithms: "
                f"{setting.runs[0].name} is {setting.runs[0].algo}, {run.name} is {run.algo}"
            )
        setting.runs.append(run)
    return out, notes
