"""Command-line refusals as one line, for every entry point (run.py's front door ``uam_torchrl.cli``,
``python -m uam_torchrl.evaluate``): below all of them in the import graph (it imports no project
module), so none has to import another's command line for it."""

from __future__ import annotations

import os
import sys
from typing import NoReturn

from hydra.errors import HydraException
from omegaconf.errors import OmegaConfBaseException

# Exit codes of every entry point: a refused input (nothing was run or written), a failure while running.
REFUSED, FAILED = 2, 1


def refuse(program: str, error: BaseException) -> NoReturn:
    """Exit as every entry point refuses a bad input: one line on stderr, ``program: error: ...``, and
    exit code 2; with HYDRA_FULL_ERROR=1 the traceback instead."""
    if full_errors():
        raise error
    print(f"{program}: error: {one_line(error)}", file=sys.stderr)
    raise SystemExit(REFUSED)


def full_errors() -> bool:
    """Whether HYDRA_FULL_ERROR asks for tracebacks instead of one-line refusals: as Hydra reads it
    (hydra/_internal/utils.py), only the exact value "1" does, so `HYDRA_FULL_ERROR=0`, `=true` or
    `= 1` leave every entry point as Hydra's own errors are."""
    return os.environ.get("HYDRA_FULL_ERROR") == "1"


def one_line(error: BaseException) -> str:
    """An exception as one line: its message (a Hydra/OmegaConf error with its cause), lists that
    Hydra prints one per line joined by commas, OmegaConf's ``object_type=`` lines dropped."""
    parts = [error.args[0] if isinstance(error, KeyError) and error.args else str(error)]
    cause = error.__cause__
    if cause is not None and type(cause).__module__.startswith("omegaconf") and str(cause) not in parts[0]:
        parts.append(str(cause))
    parts.extend(getattr(error, "__notes__", []))
    pieces: list[str] = []
    listing = False
    for line in "\n".join(parts).splitlines():
        text = line.strip()
        if text.startswith("Config search path:"):  # Hydra's own search path: not the user's mistake
            break
        if not text or text.startswith("object_type="):
            continue
        if listing and " " not in text:
            if text != "schema":  # each group's schema is stored as an option; it is not a choice
                pieces[-1] += (" " if pieces[-1].endswith(":") else ", ") + text
            continue
        listing = text.endswith(":")
        pieces.append(text)
    message = " ".join(pieces) or type(error).__name__
    if not isinstance(error, (ValueError, TypeError, KeyError, OSError, HydraException, OmegaConfBaseException)):
        message = f"{type(error).__name__}: {message} (HYDRA_FULL_ERROR=1 shows the traceback)"
    return message
