"""The package's structure rules that import-linter cannot see (docs/architecture.md).

- One name per concept: no two module-level classes or functions of the package share a name, except the
  sub-command protocol of :mod:`flowdrive_planner.cli` (every module's ``register``) and the ``main`` entry points.
- The devkit's planner names keep their devkit meaning: the package defines no class of that name outside the
  adapters that subclass the devkit's own.
- ``feature_builders/`` (installed as ``flowdrive_planner.feature_builders``, outside the import-linter graph) depends
  only on the core and the devkit adapters, and nothing below the adapters imports it.
- The formatter owns the layout: at most 20 ``fmt: skip`` / ``fmt: off`` markers in the repository.
"""

from __future__ import annotations

import ast
import subprocess
from collections import defaultdict
from pathlib import Path
from typing import Dict, Iterator, List, Set, Tuple

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE_ROOTS = {
    "flowdrive_planner": REPO / "flowdrive_planner",
    "flowdrive_planner.feature_builders": REPO / "feature_builders",
}

# name -> the modules that may each define it (one protocol, one meaning)
SHARED_PROTOCOL_NAMES = {
    "register": "flowdrive_planner.cli.",  # every sub-command module's registration function
    "main": (  # command entry points
        "flowdrive_planner.cli",
        "flowdrive_planner.training.launch",
        "flowdrive_planner.nuplan.train",
    ),
}
DEVKIT_NAMES = {"AbstractPlanner", "PlannerInput", "PlannerInitialization", "Trajectory", "AbstractTrajectory"}
FEATURE_BUILDER_MAY_IMPORT = (
    "flowdrive_planner.feature_builders",
    "flowdrive_planner.features",
    "flowdrive_planner.scene",
    "flowdrive_planner.map_view",
    "flowdrive_planner.geometry",
    "flowdrive_planner.validation",
    "flowdrive_planner.nuplan.simulation",
)
MAY_IMPORT_FEATURE_BUILDERS = (
    "flowdrive_planner.nuplan.training",
    "flowdrive_planner.cli",
    "flowdrive_planner.feature_builders",
)


def _modules() -> Iterator[Tuple[str, Path, ast.Module]]:
    for package, root in PACKAGE_ROOTS.items():
        for path in sorted(root.rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            yield ".".join([package, *parts]), path, ast.parse(path.read_text(encoding="utf-8"), str(path))


def _imports(tree: ast.Module) -> Iterator[str]:
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)


def _within(module: str, prefixes: Tuple[str, ...]) -> bool:
    return any(module == prefix or module.startswith(prefix + ".") for prefix in prefixes)


def test_no_two_module_level_definitions_share_a_name() -> None:
    where: Dict[str, List[str]] = defaultdict(list)
    for module, _, tree in _modules():
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                where[node.name].append(module)
    repeated = {name: modules for name, modules in where.items() if len(modules) > 1}
    for name, allowed in SHARED_PROTOCOL_NAMES.items():
        modules = repeated.get(name, [])
        if modules and all(m.startswith(allowed) if isinstance(allowed, str) else m in allowed for m in modules):
            del repeated[name]
    assert not repeated, f"one name per concept: {repeated}"


def test_the_devkit_planner_names_are_not_redefined() -> None:
    offenders = [
        f"{module}.{node.name}"
        for module, _, tree in _modules()
        for node in tree.body
        if isinstance(node, ast.ClassDef) and node.name in DEVKIT_NAMES
    ]
    assert not offenders, f"these names are the devkit's: {offenders}"


def test_feature_builders_sit_between_the_simulation_and_training_adapters() -> None:
    seen: Set[str] = set()
    for module, path, tree in _modules():
        for imported in _imports(tree):
            if not imported.startswith("flowdrive_planner"):
                continue
            if module.startswith("flowdrive_planner.feature_builders"):
                seen.add(module)
                assert _within(imported, FEATURE_BUILDER_MAY_IMPORT), f"{path}: imports {imported}"
            elif _within(imported, ("flowdrive_planner.feature_builders",)):
                assert _within(module, MAY_IMPORT_FEATURE_BUILDERS), f"{path}: imports {imported}"
    assert seen, "no feature builder module found"


def test_the_formatter_owns_the_layout() -> None:
    try:
        listed = subprocess.run(["git", "ls-files", "*.py"], cwd=REPO, capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    markers = [
        f"{name}:{number}"
        for name in listed.stdout.split()
        if (REPO / name).is_file()
        for number, line in enumerate((REPO / name).read_text(encoding="utf-8").splitlines(), 1)
        if "fmt: skip" in line or "fmt: off" in line
    ]
    markers = [m for m in markers if not m.startswith("tests/test_structure.py:")]
    assert len(markers) <= 20, f"{len(markers)} formatter switches: {markers[:30]}"
