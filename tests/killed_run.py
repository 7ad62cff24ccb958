"""``python tests/killed_run.py WHEN NAME NTH run.py-arguments...``: run.py, SIGKILLed by itself at
one chosen point of its file writes, for the kill-and-resume tests (tests/test_resume.py).

Every checkpoint a run writes goes through :func:`uam_torchrl.rundir.atomic_write` (latest.pt,
iter_*.pt, a run of seeds' staged checkpoints and its commit file; also config.yaml, metrics.json
and the evaluation's files). This wrapper replaces that function before anything else of the
project is imported, so every module's ``from uam_torchrl.rundir import atomic_write`` gets the
replacement, and at the NTH write (1-based, counted in this process) of a file named NAME the
process kills itself with SIGKILL, which no handler or ``finally`` sees, as a power cut or the OOM
killer would:

    before  before the write starts: no temporary file, the old file in place
    inside  the temporary file written in full and flushed, not yet renamed over NAME
    after   just after the rename: NAME is the new file, nothing after it ran

A kill at a chosen write instead of at a moment measured by a clock: the same state on any
machine, however fast. A run that never reaches the point finishes with exit code 0, which the
tests refuse (they expect -9).
"""

from __future__ import annotations

import os
import runpy
import signal
import sys
from pathlib import Path

KILL_POINTS = ("before", "inside", "after")


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def install(when: str, name: str, nth: int) -> None:
    """Replace rundir.atomic_write by one that kills this process at the ``nth`` write of ``name``."""
    if when not in KILL_POINTS:
        raise SystemExit(f"killed_run.py: WHEN is one of {', '.join(KILL_POINTS)}, not {when!r}")
    from uam_torchrl import rundir

    if "uam_torchrl.checkpoint" in sys.modules:  # it would hold the original function
        raise SystemExit("killed_run.py: uam_torchrl.checkpoint was imported before the patch")
    original = rundir.atomic_write
    seen = 0

    def atomic_write(target, write):
        nonlocal seen
        if Path(target).name != name:
            return original(target, write)
        seen += 1
        if seen != nth:
            return original(target, write)
        if when == "before":
            _die()

        def write_then_die(f):
            write(f)
            f.flush()
            _die()

        original(target, write_then_die if when == "inside" else write)
        _die()  # "after"

    rundir.atomic_write = atomic_write


if __name__ == "__main__":
    when, name, nth, script, *args = sys.argv[1:]
    install(when, name, int(nth))
    sys.argv = [script, *args]
    runpy.run_path(script, run_name="__main__")
