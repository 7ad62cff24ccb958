"""Checkpoints written atomically: a crash mid-write never leaves a truncated file behind."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import IO, Callable

import torch

LATEST = "latest.pt"


def save_checkpoint(directory: str | Path, state: dict, iteration: int) -> Path:
    """Write ``state`` to ``directory/iter_XXXXXX.pt`` and point ``latest.pt`` at the same content."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    target = directory / f"iter_{iteration:06d}.pt"
    _atomic_save(state, target)
    _atomic_save(state, directory / LATEST)
    return target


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


def _atomic_save(state: dict, target: Path) -> None:
    atomic_write(target, lambda f: torch.save(state, f))


def load_checkpoint(path: str | Path) -> dict:
    """Load a checkpoint file, or the latest one of a run directory or checkpoints directory."""
    path = Path(path)
    for candidate in (path, path / LATEST, path / "checkpoints" / LATEST):
        if candidate.is_file():
            return torch.load(candidate, map_location="cpu", weights_only=False)
    raise FileNotFoundError(f"no checkpoint at {path} (looked for the file, {LATEST} and checkpoints/{LATEST})")
