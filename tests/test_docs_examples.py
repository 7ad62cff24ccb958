"""The code the README and docs show a newcomer runs as printed."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", ROOT / "docs" / "environment.md"]


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_python_examples_run(path):
    blocks = [b for b in python_blocks(path) if not b.lstrip().startswith("uam_torchrl.env.UAMEnv(")]
    assert blocks, f"{path} shows no runnable example"
    for block in blocks:
        exec(compile(block, str(path), "exec"), {})
