"""Checkpoints written atomically: a crash mid-write never leaves a truncated file behind."""

from __future__ import annotations

import io
import re
import sys
from pathlib import Path
from typing import Sequence

import torch
from tensordict import TensorDict, TensorDictBase, is_tensor_collection

from uam_torchrl.rundir import (
    CHECKPOINTS,
    ITERATION_GLOB,
    LATEST_CHECKPOINT,
    atomic_write,
    checkpoints_dir,
    iteration_file,
    iteration_of,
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


def complete_iteration_file(directory: str | Path, state: dict) -> None:
    """Write ``state``'s iter_XXXXXX.pt (``state`` without its replay) if it is missing: what a kill
    after latest.pt's rename and before the iteration file's write leaves out (save_checkpoint)."""
    target = iteration_file(Path(directory), state["iteration"])
    if not target.is_file():
        _atomic_save({k: v for k, v in state.items() if k != "replay"}, target)


def drop_resume_only(directory: str | Path, iteration: int) -> None:
    """A finished run needs no replay memory: latest.pt becomes a copy of its last iteration file."""
    directory = Path(directory)
    source = iteration_file(directory, iteration)
    atomic_write(directory / LATEST_CHECKPOINT, lambda f: f.write(source.read_bytes()))


def _atomic_save(state: dict, target: Path) -> None:
    atomic_write(target, lambda f: torch.save(state, f))


class CheckpointError(ValueError):
    """A checkpoint file that exists but cannot be used: truncated, corrupt, not a checkpoint of this
    project, or holding objects the safe loader refuses."""


# What every checkpoint this project writes holds (train._checkpoint_state), with its type: a file
# without one of them is no checkpoint of a run, whatever else it holds.
REQUIRED_ENTRIES = {"iteration": int, "config": dict, "algo": dict}
UPGRADE_COMMAND = "python -m uam_torchrl.checkpoint upgrade"
_REFUSED_GLOBAL = re.compile(r"GLOBAL ([\w.]+)")


def _load_file(path: Path) -> dict:
    """``path`` through torch's weights-only unpickler: tensors, containers and numbers, never an
    object whose unpickling calls code. A checkpoint of this project is nothing else (its replay is
    stored as plain tensors, :func:`tensordict_to_plain`)."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for a bad file
        reason = _load_failure(error)
        refused = _REFUSED_GLOBAL.search(reason)
        if refused is not None:
            raise CheckpointError(
                f"{path}: refused unread: it holds {refused.group(1)}, which the safe loader does not run "
                "(unpickling it could execute code); a checkpoint of this project holds only tensors, numbers "
                f"and containers: if you trust the file, `{UPGRADE_COMMAND} {path}` converts it (that command "
                "unpickles it)"
            ) from None
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(error).__name__}: {reason})") from None
    if not isinstance(state, dict) or "iteration" not in state:
        raise CheckpointError(f"{path}: not a checkpoint of this project (no 'iteration' entry)")
    for entry, kind in REQUIRED_ENTRIES.items():
        if not isinstance(state.get(entry), kind) or (kind is int and isinstance(state[entry], bool)):
            found = "missing" if entry not in state else f"a {type(state[entry]).__name__}"
            raise CheckpointError(
                f"{path}: not a checkpoint of a run of this project: its {entry!r} entry is {found}, "
                f"expected a {kind.__name__} (every checkpoint holds {', '.join(REQUIRED_ENTRIES)})"
            )
    return state


def _load_failure(error: Exception) -> str:
    """The one line that says why torch.load failed: for the weights-only unpickler its own reason
    (the refused global or opcode), not torch's paragraph about ``weights_only``."""
    text = str(error)
    if "WeightsUnpickler error:" in text:
        text = text.split("WeightsUnpickler error:", 1)[1].split("Check the documentation of torch.load", 1)[0]
    elif "Weights only load failed" in text:
        text = " ".join(line for line in text.splitlines() if "GLOBAL" in line) or text
    return " ".join(text.split()) or "empty"


def checkpoint_candidates(directory: Path) -> list[Path]:
    """Where a run's state may be, best first: latest.pt, then iter_*.pt from the newest."""
    iterations = sorted(directory.glob(ITERATION_GLOB), key=lambda p: p.name, reverse=True)
    return [p for p in [directory / LATEST_CHECKPOINT, *iterations] if p.is_file()]


def load_checkpoint(path: str | Path) -> dict:
    """Load a checkpoint file, or the newest complete one of a run directory or checkpoints directory:
    ``latest.pt``, else the newest ``iter_*.pt`` that loads (a run killed while writing its first
    ``latest.pt`` still resumes). A file given by name must load; its error names it. Every file is
    read by torch's weights-only unpickler: a file that would run code is refused unread."""
    path = Path(path)
    if path.is_file():
        return _load_file(path)
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}: no such file or directory")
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


def saved_iterations(directory: str | Path) -> list[int]:
    """The iterations with an iter_XXXXXX.pt in the checkpoints folder of ``directory``, in order."""
    iterations = (iteration_of(p) for p in checkpoints_dir(Path(directory)).glob(ITERATION_GLOB))
    return sorted(k for k in iterations if k is not None)


# The replay memory is a TensorDict, which torch's weights-only unpickler refuses (it is rebuilt by
# calling tensordict code): a checkpoint holds it as its batch size and its fields, nested the same way.
def tensordict_to_plain(data: TensorDictBase) -> dict:
    """``data`` as plain containers of tensors: {"batch_size": [...], "fields": {name: tensor or the
    same for a nested tensordict}}, which :func:`plain_to_tensordict` turns back into ``data``."""
    fields = {
        name: tensordict_to_plain(value) if is_tensor_collection(value) else value for name, value in data.items()
    }
    return {"batch_size": list(data.batch_size), "fields": fields}


def plain_to_tensordict(plain: dict | TensorDictBase) -> TensorDictBase:
    """The tensordict :func:`tensordict_to_plain` wrote, with its nested batch sizes. A checkpoint
    written before 2026-12-25 holds the tensordict itself (torch's safe loader rebuilds it through the
    globals tensordict allowlists): returned as it is."""
    if is_tensor_collection(plain):
        return plain
    if not isinstance(plain, dict) or set(plain) != {"batch_size", "fields"}:
        found = sorted(plain) if isinstance(plain, dict) else type(plain).__name__
        raise CheckpointError(f"a stored tensordict holds {found}, expected the entries ['batch_size', 'fields']")
    fields = {
        name: value if torch.is_tensor(value) else plain_to_tensordict(value) for name, value in plain["fields"].items()
    }
    return TensorDict(fields, batch_size=plain["batch_size"])


def _upgraded(state: object) -> tuple[object, int]:
    """(``state`` with every tensordict in it as :func:`tensordict_to_plain` stores it, how many)."""
    if is_tensor_collection(state):
        return tensordict_to_plain(state), 1
    if isinstance(state, dict):
        pairs = {key: _upgraded(value) for key, value in state.items()}
        return {key: value for key, (value, _) in pairs.items()}, sum(count for _, count in pairs.values())
    if isinstance(state, (list, tuple)):
        pairs = [_upgraded(value) for value in state]
        return type(state)(value for value, _ in pairs), sum(count for _, count in pairs)
    return state, 0


def upgrade(path: Path) -> str:
    """Rewrite checkpoint file ``path`` in today's layout: plain tensors and containers, which
    ``torch.load(weights_only=True)`` reads without tensordict's allowlist (a checkpoint from before
    2026-12-25 holds its replay as a TensorDict). A file the safe loader refuses is UNPICKLED
    (``weights_only=False``), which runs whatever code it holds, with a warning: only for files the
    user trusts. The result must pass the safe loader before it replaces the file (atomically)."""
    try:
        state = _load_file(path)
    except CheckpointError as error:
        if "refused unread" not in str(error):
            raise
        print(
            f"warning: {path}: the safe loader refuses it; unpickling it (torch.load with weights_only=False), "
            "which runs any code it holds",
            file=sys.stderr,
        )
        state = torch.load(path, map_location="cpu", weights_only=False)
        upgraded, _ = _upgraded(state)
    else:
        upgraded, converted = _upgraded(state)
        if not converted:
            return f"{path}: in today's layout already; left as it is"
    buffer = io.BytesIO()
    torch.save(upgraded, buffer)
    try:
        torch.load(io.BytesIO(buffer.getvalue()), map_location="cpu", weights_only=True)
    except Exception as error:
        raise CheckpointError(
            f"{path}: not converted: after its tensordicts it still holds what the safe loader refuses "
            f"({_load_failure(error)}); a checkpoint of this project never does"
        ) from None
    atomic_write(path, lambda f: f.write(buffer.getvalue()))
    return f"{path}: converted (its tensordicts as plain tensors); it loads with weights_only=True"


def _checkpoint_files(path: Path) -> list[Path]:
    """``path`` itself, or every checkpoint file under the folder ``path`` (a run, a run of seeds, a
    sweep): the .pt files and the seeds' staged ones."""
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such file or directory")
    return sorted(p for p in path.rglob("*") if p.is_file() and p.name.endswith((".pt", ".pt.staged")))


def main(argv: list[str]) -> int:
    usage = f"usage: {UPGRADE_COMMAND} <checkpoint file or run directory> [...]"
    if len(argv) < 2 or argv[0] != "upgrade":
        print(usage, file=sys.stderr)
        return 2
    try:
        files = [file for argument in argv[1:] for file in _checkpoint_files(Path(argument))]
    except FileNotFoundError as error:
        print(f"{UPGRADE_COMMAND}: error: {error}", file=sys.stderr)
        return 2
    if not files:
        print(f"{UPGRADE_COMMAND}: error: no checkpoint file under {' '.join(argv[1:])}", file=sys.stderr)
        return 2
    status = 0
    for file in files:
        try:
            print(upgrade(file))
        except Exception as error:  # one file's failure is named, the others are still converted
            print(f"{UPGRADE_COMMAND}: error: {error}".splitlines()[0], file=sys.stderr)
            status = 2
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
