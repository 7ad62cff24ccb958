"""Checkpoints written atomically: a crash mid-write never leaves a truncated file behind."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import torch

from uam_torchrl.rundir import (
    CHECKPOINTS,
    ITERATION_GLOB,
    LATEST_CHECKPOINT,
    atomic_write,
    checkpoints_dir,
    iteration_file,
)


def best_window_iteration(services: Sequence[float], window: int, directory: str | Path) -> int | None:
    """The iteration k that ends the ``window`` training iterations with the most services on
    average, among k = window, 2·window, … that have a checkpoint in ``directory`` (the first on a
    tie); None when none has. ``services``: one value per iteration, from the first."""
    ends = window_ends(len(services), window, directory)
    if not ends:
        return None
    return max(ends, key=lambda k: sum(services[k - window : k]) / window)


def window_ends(iterations: int, window: int, directory: str | Path) -> list[int]:
    """The iterations window, 2·window, … up to ``iterations`` that have a checkpoint in ``directory``:
    the checkpoints ``train.keep_best`` chooses among."""
    return [k for k in range(window, iterations + 1, window) if iteration_file(directory, k).is_file()]


def save_checkpoint(directory: str | Path, state: dict, iteration: int, *, latest_only: dict | None = None) -> Path:
    """Write ``state`` and ``latest_only`` to ``directory/latest.pt``, then ``state`` alone to
    ``directory/iter_XXXXXX.pt``.

    ``latest_only`` holds what only a resume needs and is too large to keep for every iteration (the
    replay memory). latest.pt is written first: a run killed while writing it still has the previous
    latest.pt (each file is replaced atomically), and one killed while writing its first has nothing
    to lose, so an exact resume is always possible from latest.pt or from the start.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    _atomic_save({**state, **(latest_only or {})}, directory / LATEST_CHECKPOINT)
    target = iteration_file(directory, iteration)
    _atomic_save(state, target)
    return target


def drop_resume_only(directory: str | Path, iteration: int) -> None:
    """A finished run needs no replay memory: latest.pt becomes a copy of its last iteration file."""
    directory = Path(directory)
    source = iteration_file(directory, iteration)
    atomic_write(directory / LATEST_CHECKPOINT, lambda f: f.write(source.read_bytes()))


def _atomic_save(state: dict, target: Path) -> None:
    atomic_write(target, lambda f: torch.save(state, f))


class CheckpointError(ValueError):
    """A checkpoint file that exists but cannot be read (truncated, corrupt, not a checkpoint)."""


def _load_file(path: Path) -> dict:
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as error:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for a bad file
        raise CheckpointError(
            f"{path}: not a readable checkpoint ({type(error).__name__}: "
            f"{str(error).splitlines()[0] if str(error) else 'empty'})"
        ) from None
    if not isinstance(state, dict) or "iteration" not in state:
        raise CheckpointError(f"{path}: not a checkpoint of this project (no 'iteration' entry)")
    return state


def checkpoint_candidates(directory: Path) -> list[Path]:
    """Where a run's state may be, best first: latest.pt, then iter_*.pt from the newest."""
    iterations = sorted(directory.glob(ITERATION_GLOB), key=lambda p: p.name, reverse=True)
    return [p for p in [directory / LATEST_CHECKPOINT, *iterations] if p.is_file()]


def load_checkpoint(path: str | Path) -> dict:
    """Load a checkpoint file, or the newest complete one of a run directory or checkpoints directory:
    ``latest.pt``, else the newest ``iter_*.pt`` that loads (a run killed while writing its first
    ``latest.pt`` still resumes). A file given by name must load; its error names it."""
    path = Path(path)
    if path.is_file():
        return _load_file(path)
    directory = checkpoints_dir(path)
    unreadable = []
    for candidate in checkpoint_candidates(directory):
        try:
            return _load_file(candidate)
        except CheckpointError as error:
            unreadable.append(str(error))
    if unreadable:
        raise CheckpointError(f"no checkpoint in {directory} loads: " + "; ".join(unreadable))
    raise FileNotFoundError(
        f"no checkpoint at {path} (looked for the file, {LATEST_CHECKPOINT} and {ITERATION_GLOB}, also under "
        f"{CHECKPOINTS}/)"
    )
