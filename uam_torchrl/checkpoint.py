"""Checkpoints written atomically: a crash mid-write never leaves a truncated file behind."""

from __future__ import annotations

import csv
import gzip
import io
import os
import tempfile
from pathlib import Path
from typing import IO, Callable, Sequence

import torch

LATEST = "latest.pt"


def iteration_file(directory: str | Path, iteration: int) -> Path:
    """The checkpoint of ``iteration`` in ``directory``: iter_XXXXXX.pt."""
    return Path(directory) / f"iter_{iteration:06d}.pt"


def best_window_iteration(services: Sequence[float], window: int, directory: str | Path) -> int | None:
    """The iteration k that ends the ``window`` training iterations with the most services on
    average, among k = window, 2·window, … that have a checkpoint in ``directory`` (the first on a
    tie); None when none has. ``services``: one value per iteration, from the first."""
    ends = [k for k in range(window, len(services) + 1, window) if iteration_file(directory, k).is_file()]
    if not ends:
        return None
    return max(ends, key=lambda k: sum(services[k - window:k]) / window)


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
    _atomic_save({**state, **(latest_only or {})}, directory / LATEST)
    target = iteration_file(directory, iteration)
    _atomic_save(state, target)
    return target


def drop_resume_only(directory: str | Path, iteration: int) -> None:
    """A finished run needs no replay memory: latest.pt becomes a copy of its last iteration file."""
    directory = Path(directory)
    source = iteration_file(directory, iteration)
    atomic_write(directory / LATEST, lambda f: f.write(source.read_bytes()))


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


def write_rows_atomic(path: str | Path, header: list[str], rows, *, compress: bool = False) -> None:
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


def _atomic_save(state: dict, target: Path) -> None:
    atomic_write(target, lambda f: torch.save(state, f))


class CheckpointError(ValueError):
    """A checkpoint file that exists but cannot be read (truncated, corrupt, not a checkpoint)."""


def _load_file(path: Path) -> dict:
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as error:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for a bad file
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(error).__name__}: "
                              f"{str(error).splitlines()[0] if str(error) else 'empty'})") from None
    if not isinstance(state, dict) or "iteration" not in state:
        raise CheckpointError(f"{path}: not a checkpoint of this project (no 'iteration' entry)")
    return state


def checkpoint_candidates(directory: Path) -> list[Path]:
    """Where a run's state may be, best first: latest.pt, then iter_*.pt from the newest."""
    iterations = sorted(directory.glob("iter_*.pt"), key=lambda p: p.name, reverse=True)
    return [p for p in [directory / LATEST, *iterations] if p.is_file()]


def load_checkpoint(path: str | Path) -> dict:
    """Load a checkpoint file, or the newest complete one of a run directory or checkpoints directory:
    ``latest.pt``, else the newest ``iter_*.pt`` that loads (a run killed while writing its first
    ``latest.pt`` still resumes). A file given by name must load; its error names it."""
    path = Path(path)
    if path.is_file():
        return _load_file(path)
    directory = path / "checkpoints" if (path / "checkpoints").is_dir() else path
    unreadable = []
    for candidate in checkpoint_candidates(directory):
        try:
            return _load_file(candidate)
        except CheckpointError as error:
            unreadable.append(str(error))
    if unreadable:
        raise CheckpointError(f"no checkpoint in {directory} loads: " + "; ".join(unreadable))
    raise FileNotFoundError(f"no checkpoint at {path} (looked for the file, {LATEST} and iter_*.pt, also under "
                            "checkpoints/)")


def remove_interrupted_writes(directory: str | Path) -> list[Path]:
    """Delete the temporary files that writes killed midway left in ``directory`` (atomic_write's
    ``.<name>.*.tmp``); returns what was removed."""
    directory = Path(directory)
    stale = sorted(directory.glob(".*.tmp")) if directory.is_dir() else []
    for tmp in stale:
        tmp.unlink(missing_ok=True)
    return stale
