"""The fingerprint tests again, under the narrowest kernels torch and MKL have on this CPU
(``ATEN_CPU_CAPABILITY=default``: ATen's scalar kernels; ``MKL_ENABLE_INSTRUCTIONS=SSE4_2``: MKL's
oldest code path), so a result that depends on the CPU's vector width or BLAS fails on every
machine, CI's included, and not only on the one CPU that differs from where the reference was taken.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from conftest import ROOT

NARROW = {"ATEN_CPU_CAPABILITY": "default", "MKL_ENABLE_INSTRUCTIONS": "SSE4_2"}


@pytest.mark.slow
def test_the_fingerprints_hold_with_the_narrowest_kernels():
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            str(ROOT / "tests" / "test_step_fingerprint.py"),
            str(ROOT / "tests" / "test_run_fingerprint.py"),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, **NARROW},
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert " passed" in done.stdout and "failed" not in done.stdout
