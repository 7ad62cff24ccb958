"""bench/gpu_check.sh, the checks that need a GPU in one command: on a machine without CUDA it stops
before any check, saying so in its log, with exit status 2."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA: the script would run its checks")
def test_the_gpu_check_stops_without_cuda_and_says_why(tmp_path):
    out = tmp_path / "out"
    done = subprocess.run(
        ["bash", str(ROOT / "bench" / "gpu_check.sh"), str(out)],
        cwd=tmp_path,
        env={**os.environ, "PYTHON": sys.executable},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stdout[-2000:] + done.stderr[-2000:]
    log = (out / "gpu_check.log").read_text()
    assert f"torch {torch.__version__} sees no CUDA device" in log
    assert not (out / "summary.txt").exists()  # no check ran
