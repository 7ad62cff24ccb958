"""The run directory: every file a run writes, where it goes, and what its presence means.

    <run dir>/
      .hydra/, run.log         Hydra's record of the job (written before the run starts)
      config.yaml              the run's whole config, written before training starts
      train_log.csv            one row per training iteration
      checkpoints/             latest.pt (with what a resume needs) and iter_XXXXXX.pt
      eval_episodes.csv        one row per (evaluation episode, agent)
      eval_steps.csv.gz        one row per (episode, step, agent)
      eval_passengers.csv.gz   one row per (episode, passenger): its trip and its fate
      eval_episode0.gif        evaluation episode 0, drawn
      eval_agents.csv          one row per agent: its per-agent means, spreads and battery energy over time
      metrics.json             the evaluation's summary, written last: a run that has it is finished
      error.txt                the traceback of a run that failed
      evaluations/<name>/      later evaluations of its checkpoints (the same files as above)
      tensorboard/, wandb/     the logger backends' files (wandb/run_id: the run's wandb id)

    A run of seeds=[...] (seeds trained together) holds .hydra/, run.log, config.yaml (with its
    seeds), checkpoints/seeds_commit.json (the iteration its seeds' checkpoints were committed at)
    and one run directory per seed, seed_<k>/, laid out as above; error.txt when one did not finish.

Every module that reads or writes one of these asks this one, which imports neither torch nor
TorchRL (a script that only needs a run's file names stays light). Files are written through
:func:`atomic_write`: a kill mid-write leaves the old file or the new one, never half of one.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import os
import tempfile
from pathlib import Path
from typing import IO, Callable, Iterable

import yaml

HYDRA_DIR = ".hydra"
RUN_LOG = "run.log"
CONFIG = "config.yaml"
TRAIN_LOG = "train_log.csv"
CHECKPOINTS = "checkpoints"
LATEST_CHECKPOINT = "latest.pt"
EPISODES_CSV = "eval_episodes.csv"
STEPS_CSV = "eval_steps.csv.gz"
PASSENGERS_CSV = "eval_passengers.csv.gz"
AGENTS_CSV = "eval_agents.csv"
VIDEO_GIF = "eval_episode0.gif"
METRICS = "metrics.json"
ERROR = "error.txt"
EVALUATIONS = "evaluations"
IMITATION_DIR = "imitation"  # train.imitate's evaluation of the policy after imitation alone
IMITATION_LOG = "imitation_log.csv"
TENSORBOARD = "tensorboard"
WANDB = "wandb"
WANDB_RUN_ID = "wandb/run_id"  # the wandb id every attempt of the run logs under

# What Hydra writes into a job's directory before the task starts.
MADE_BY_HYDRA = (HYDRA_DIR, RUN_LOG)
# Any of these in a directory means a run used it: a new run never starts there.
RUN_RECORDS = (CHECKPOINTS, METRICS, TRAIN_LOG, CONFIG, HYDRA_DIR)
# Folders inside a run directory that never hold another run.
NOT_RUNS = frozenset({CHECKPOINTS, WANDB, TENSORBOARD, EVALUATIONS, IMITATION_DIR, ".submitit", HYDRA_DIR, "report"})


SEED_DIR_PREFIX = "seed_"  # a run of seeds=[...] holds one run directory per seed: seed_<k>/


def seed_dir(run_dir: str | Path, seed: int) -> Path:
    """The run directory of seed ``seed`` in a run of seeds."""
    return Path(run_dir) / f"{SEED_DIR_PREFIX}{seed}"


def run_seeds(run_dir: str | Path) -> list[int] | None:
    """The seeds of a run of seeds=[...] in ``run_dir`` (its config says), None for any other."""
    saved = saved_config(run_dir)
    if saved is None:
        return None
    seeds = (yaml.safe_load(saved.read_text()) or {}).get("seeds")
    return list(seeds) if seeds else None


def is_finished(run_dir: str | Path) -> bool:
    """Whether the run in ``run_dir`` finished: its evaluation wrote metrics.json (always last); a
    run of seeds, when every seed's run has."""
    run_dir = Path(run_dir)
    if (run_dir / METRICS).is_file():
        return True
    seeds = run_seeds(run_dir)
    return bool(seeds) and all((seed_dir(run_dir, seed) / METRICS).is_file() for seed in seeds)


def is_run_dir(path: str | Path) -> bool:
    """A directory Hydra made for a job (it has .hydra/), one holding a metrics.json, or a seed's
    directory in a run of seeds; not a run of seeds itself (its seeds' are the runs), nor the
    directory Hydra made for a ``run.py resume=<dir>`` call, which continues in <dir>."""
    path = Path(path)
    if (path / METRICS).is_file():
        return True
    if run_seeds(path):  # its seeds' directories are the runs
        return False
    if path.name.startswith(SEED_DIR_PREFIX) and run_seeds(path.parent):
        return (path / CONFIG).is_file()
    if not (path / HYDRA_DIR).is_dir():
        return False
    overrides = path / HYDRA_DIR / "overrides.yaml"
    return not (
        overrides.is_file()
        and any(str(item).startswith("resume=") for item in (yaml.safe_load(overrides.read_text()) or []))
    )


def run_records(run_dir: str | Path, names: Iterable[str]) -> set[str]:
    """Which of ``names`` (entries of ``run_dir``) show that a run used it (RUN_RECORDS); Hydra's
    .hydra/ counts only with its config.yaml: without it, the job was killed before anything of a
    run was written, and a new run may start there."""
    records = set(names) & set(RUN_RECORDS)
    if HYDRA_DIR in records and not (Path(run_dir) / HYDRA_DIR / CONFIG).is_file():
        records.discard(HYDRA_DIR)
    return records


def saved_config(run_dir: str | Path) -> Path | None:
    """The file holding the run's config: config.yaml, else Hydra's record of it (a run killed
    before it wrote its own); None when there is neither."""
    for candidate in (Path(run_dir) / CONFIG, Path(run_dir) / HYDRA_DIR / CONFIG):
        if candidate.is_file():
            return candidate
    return None


def checkpoints_dir(path: str | Path) -> Path:
    """The checkpoints folder of a run directory, or ``path`` itself when it is one already."""
    path = Path(path)
    return path / CHECKPOINTS if (path / CHECKPOINTS).is_dir() else path


ITERATION_GLOB = "iter_*.pt"  # every iteration's checkpoint in a checkpoints folder


def iteration_file(directory: str | Path, iteration: int) -> Path:
    """The checkpoint of ``iteration`` in a checkpoints folder: iter_XXXXXX.pt."""
    return Path(directory) / f"iter_{iteration:06d}.pt"


def iteration_of(path: str | Path) -> int | None:
    """The iteration an :func:`iteration_file` name holds; None for any other name."""
    name = Path(path).name
    digits = name[len("iter_") : -len(".pt")]
    return int(digits) if name.startswith("iter_") and name.endswith(".pt") and digits.isdigit() else None


def run_of(path: str | Path) -> Path:
    """The run directory of a run directory, its checkpoints folder or a checkpoint file in it."""
    path = Path(path)
    run_dir = path if path.is_dir() else path.parent
    return run_dir.parent if run_dir.name == CHECKPOINTS else run_dir


def atomic_write(target: str | Path, write: Callable[[IO[bytes]], None]) -> None:
    """Call ``write`` on a temporary file beside ``target``, then rename it over ``target``.

    A crash mid-write never leaves a truncated file: readers see the old file or the new one.
    """
    target = Path(target)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes files private; results are meant to be shared
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    atomic_write(path, lambda f: f.write(text.encode()))


def write_json_atomic(path: str | Path, data: dict) -> None:
    write_text_atomic(path, json.dumps(data, indent=2) + "\n")


def write_rows_atomic(path: str | Path, header: list[str], rows: Iterable, *, compress: bool = False) -> None:
    """A CSV file (gzip-compressed with ``compress``) of ``header`` and ``rows``, written atomically."""

    def write(f):
        binary = gzip.GzipFile(fileobj=f, mode="wb", compresslevel=6, mtime=0) if compress else f
        text = io.TextIOWrapper(binary, encoding="utf-8", newline="")
        writer = csv.writer(text)
        writer.writerow(header)
        writer.writerows(rows)
        text.flush()
        text.detach()
        if compress:
            binary.close()  # writes gzip's trailer; the file itself stays open for atomic_write

    atomic_write(path, write)


def remove_interrupted_writes(directory: str | Path) -> list[Path]:
    """Delete the temporary files that writes killed midway left in ``directory`` (atomic_write's
    ``.<name>.*.tmp``); returns what was removed."""
    directory = Path(directory)
    stale = sorted(directory.glob(".*.tmp")) if directory.is_dir() else []
    for tmp in stale:
        tmp.unlink(missing_ok=True)
    return stale
