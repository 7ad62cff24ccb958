"""Every `from uam_torchrl... import name` in the repository names something that exists, the lazy
ones inside functions included (a module that moves a name breaks those only when they run)."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_project_import_resolves():
    missing = []
    for path in sorted(
        {
            *ROOT.glob("uam_torchrl/**/*.py"),
            *ROOT.glob("bench/*.py"),
            *ROOT.glob("docs/experiments/scripts/*.py"),
            *ROOT.glob("tests/*.py"),
            ROOT / "run.py",
        }
    ):
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.ImportFrom) and (node.module or "").startswith("uam_torchrl")):
                continue
            module = importlib.import_module(node.module)
            for alias in node.names:
                if not hasattr(module, alias.name):
                    try:
                        importlib.import_module(f"{node.module}.{alias.name}")
                    except ModuleNotFoundError:
                        missing.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.module}.{alias.name}")
    assert not missing, missing
