"""The names of components and algorithms come from one place, and the package's imports go one way.

Components (trainers, actors, critics, fixed policies) are registered once, in
uam_torchrl/components.py; algorithms are the presets of conf/algo/. Every other list of their names
(the sweeps of conf/experiment/, the paper's rows in the report, the Makefile) is checked here
against those, so a renamed or misspelt name fails instead of silently dropping a row or a job.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
import yaml

from uam_torchrl.cli import algorithm_presets, preset_components, untrained_presets
from uam_torchrl.components import REGISTRY, choices

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "uam_torchrl"
PRESETS = set(algorithm_presets())
IDENTIFIER = re.compile(r"[a-z][a-z0-9]*(_[a-z0-9]+)*")
# Words the report's modules write that are not algorithms: metrics, observabilities, verdicts.
NOT_ALGORITHMS = {
    "aircraft_lost_per_episode",
    "final_reward",
    "fomdp",
    "g",
    "holds",
    "inconclusive",
    "landings",
    "landings_incl_start",
    "per_agent_variance",
    "pomdp",
    "services",
    "services_per_episode",
    "types",
    "vertiport_types",
    "vertiport_types_incl_start",
}


def test_every_preset_is_three_registered_components():
    for name in PRESETS:
        for group, choice in preset_components(name).items():
            assert choice in choices(group), f"conf/algo/{name}.yaml picks {group}={choice}, not registered"


def test_every_registered_choice_has_its_conf_free_of_copies():
    """conf/ holds no file per component: the choices are the registry's (Hydra's ConfigStore)."""
    for group in REGISTRY:
        assert not (ROOT / "conf" / group).exists(), f"conf/{group}/ would shadow the registry's {group} choices"


@pytest.mark.parametrize("path", sorted((ROOT / "conf" / "experiment").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_sweep_names_presets(path):
    raw = yaml.safe_load(path.read_text())
    params = ((raw.get("hydra") or {}).get("sweeper") or {}).get("params") or {}
    names = [name.strip() for name in str(params.get("algo", "")).split(",") if name.strip()]
    names += [
        value
        for entry in raw.get("defaults", [])
        if isinstance(entry, dict)
        for key, value in entry.items()
        if key.lstrip("/") == "algo"
    ]
    unknown = sorted(set(names) - PRESETS)
    assert not unknown, f"{path.name} sweeps {unknown}, which are not presets (conf/algo/)"


@pytest.mark.parametrize("module", ["paper", "claims"])
def test_every_algorithm_the_report_names_is_a_preset(module):
    tree = ast.parse((PACKAGE / "report" / f"{module}.py").read_text())
    words = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    unknown = sorted(w for w in words if IDENTIFIER.fullmatch(w) and w not in PRESETS | NOT_ALGORITHMS)
    assert not unknown, f"report/{module}.py names {unknown}: neither presets nor known metric words"


def test_the_paper_gives_every_preset_it_names_a_display_name():
    from uam_torchrl.report import paper

    assert set(paper.NAMES) <= PRESETS
    for group in (paper.COMMNET_GROUP, paper.CTDE_GROUP, paper.PAPER_ORDER, paper.FAIRNESS_GROUP):
        assert set(group) <= set(paper.NAMES)


def test_the_makefile_names_only_presets():
    text = (ROOT / "Makefile").read_text()
    named = set(re.findall(r"algo=(\w+)", text))
    assert named <= PRESETS


def test_the_baselines_are_the_presets_that_train_nothing():
    assert set(untrained_presets()) == {"monte_carlo", "greedy", "greedy_local", "oracle_plan"}


def test_a_misspelt_name_is_found():
    assert "comnet_ctde" not in PRESETS | NOT_ALGORITHMS and IDENTIFIER.fullmatch("comnet_ctde")


# --- imports ---------------------------------------------------------------------------------------


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, name: str) -> set[str]:
    """Every project module ``path`` imports, at the top or inside a function."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            found.add(base)
            found |= {f"{base}.{alias.name}" for alias in node.names}
    return {m for m in found if m == "uam_torchrl" or m.startswith("uam_torchrl.")}


def import_graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        targets = {m for m in _imports(path, name) if m in modules}
        graph[name] = {m for m in targets if m != name and not name.startswith(m + ".")} - {"uam_torchrl"}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in graph.get(node, ()):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_package_has_no_import_cycle():
    assert cycles(import_graph()) == []


def test_a_cycle_is_found():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


# Layers, lowest first: a module imports only from its own layer or below.
LAYERS = [
    ("uam_torchrl.rundir", "uam_torchrl.env"),
    ("uam_torchrl.models", "uam_torchrl.components", "uam_torchrl.config", "uam_torchrl.metrics"),
    ("uam_torchrl.algorithms", "uam_torchrl.checkpoint", "uam_torchrl.loggers"),
]


def _layer(module: str) -> int:
    for level, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return level
    return len(LAYERS)  # training, evaluation, the CLI and the report: the top


def test_no_module_imports_from_a_layer_above_its_own():
    upward = [
        f"{name} -> {target}"
        for name, targets in import_graph().items()
        for target in targets
        if _layer(target) > _layer(name)
    ]
    assert upward == []
