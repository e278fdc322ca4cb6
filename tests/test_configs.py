"""Every YAML under config/ is covered: our own configs load through our loaders with every value arriving; the
devkit group configs have the structure the devkit's builders need and name classes that exist (the devkit itself
composes and instantiates them in tests/nuplan/test_all_configs.py)."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path
from typing import Any, Dict, List

import pytest
from omegaconf import OmegaConf

from flowdrive_planner.planning import PLANNER_MODES, CoreConfig
from flowdrive_planner.planning.presets import compose_core_mapping, load_core_config
from flowdrive_planner.training.config import TrainingConfig, load_training_config
from flowdrive_planner.world.simulation.suite import load_suite, suite_path
from tests.config_catalog import (
    CORE,
    DEVKIT_GROUP,
    DEVKIT_KINDS,
    ENTRY_GROUPS,
    SIMULATION_GROUP,
    SUITE,
    TRAINING,
    TRAINING_EXPERIMENT,
    TRAINING_GROUP,
    ConfigFile,
    classify,
    config_files,
    package_dirs,
)

FILES = config_files()
REPO_ROOT = Path(__file__).resolve().parents[1]


def _of_kind(*kinds: str) -> List[ConfigFile]:
    return [f for f in FILES if f.kind in kinds]


def _ids(files: List[ConfigFile]) -> List[str]:
    return [f.relative for f in files]


def _leaves(node: Any, prefix: str = "") -> Dict[str, Any]:
    """Flat ``{dotted.key: value}`` of a nested mapping (tuples as lists)."""
    if isinstance(node, dict):
        leaves: Dict[str, Any] = {}
        for key, value in node.items():
            leaves.update(_leaves(value, f"{prefix}{key}."))
        return leaves
    return {prefix[:-1]: [*node] if isinstance(node, (list, tuple)) else node}


def _yaml(file: ConfigFile, resolve: bool = False) -> Any:
    node = OmegaConf.to_container(OmegaConf.load(file.path), resolve=resolve)
    return {} if node is None else node


def _targets(node: Any) -> List[str]:
    """Every ``_target_`` value in a nested container."""
    if isinstance(node, dict):
        found = [node["_target_"]] if "_target_" in node else []
        return found + [t for value in node.values() for t in _targets(value)]
    if isinstance(node, list):
        return [t for value in node for t in _targets(value)]
    return []


def _module_source(module: str) -> Path:
    """The source file of one of our modules, through the package-dir mapping of pyproject.toml."""
    mapping = package_dirs()
    for package in sorted(mapping, key=len, reverse=True):
        if module == package or module.startswith(package + "."):
            base = REPO_ROOT / mapping[package] / Path(*module[len(package) :].strip(".").split("."))
            return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")
    raise AssertionError(f"{module}: not in a package of pyproject.toml ({sorted(mapping)})")


def test_every_config_file_is_covered_by_a_check() -> None:
    uncovered = [f.relative for f in FILES if f.kind is None]
    assert uncovered == [], f"config files no test covers (add a rule in tests/config_catalog.py): {uncovered}"


def test_the_catalog_sees_the_shipped_files_with_their_kinds() -> None:
    kinds = {f.relative: f.kind for f in FILES}
    expected = {
        "core/default.yaml": CORE,
        "core/official.yaml": CORE,
        "suite/synthetic_val.yaml": SUITE,
        "suite/synthetic_test.yaml": SUITE,
        "training/paper.yaml": TRAINING,
        "training/small_cpu.yaml": TRAINING,
        "planner/flow_drive.yaml": SIMULATION_GROUP,
        "planner/flow_drive_star.yaml": SIMULATION_GROUP,
        "scenario_builder/synthetic.yaml": SIMULATION_GROUP,
        "scenario_filter/synthetic.yaml": SIMULATION_GROUP,
    }
    assert {name: kinds.get(name) for name in expected} == expected


def test_the_classification_rules() -> None:
    assert classify(Path("core/fast.yaml"), "") == CORE
    assert classify(Path("training/training_x.yaml"), "") == TRAINING_EXPERIMENT
    assert classify(Path("training/x.yaml"), "") == TRAINING
    assert classify(Path("model/x.yaml"), "") == TRAINING_GROUP
    assert classify(Path("observation/x.yaml"), "_target_: nuplan.planning.Foo\n") == DEVKIT_GROUP
    assert classify(Path("callback/x.yaml"), "x:\n  _target_: flowdrive_planner.nuplan.cb.Cb\n") == DEVKIT_GROUP
    assert classify(Path("observation/x.yaml"), "_target_: flowdrive_planner.model.Net\n") is None
    assert classify(Path("misc/x.yaml"), "speed: 1.0\n") is None
    assert classify(Path("top.yaml"), "_target_: nuplan.X\n") is None
    assert classify(Path("planner/nested/x.yaml"), "_target_: nuplan.X\n") is None


@pytest.mark.parametrize("file", _of_kind(CORE), ids=_ids(_of_kind(CORE)))
def test_core_configs_load_with_every_value(file: ConfigFile) -> None:
    # a preset with a defaults list is composed first; postprocess.dt_s and forecast.dt interpolate dt_s
    node = compose_core_mapping(str(file.path))
    config = load_core_config(str(file.path))
    assert config == CoreConfig.from_dict(node)
    assert config.mode in PLANNER_MODES
    loaded = _leaves(dataclasses.asdict(config))
    assert {key: loaded.get(key, "<missing>") for key in _leaves(node)} == _leaves(node)


@pytest.mark.parametrize("file", _of_kind(SUITE), ids=_ids(_of_kind(SUITE)))
def test_suite_configs_load_by_their_name(file: ConfigFile) -> None:
    node = _yaml(file)
    assert suite_path(node["name"]).samefile(file.path)
    cases, reactive = load_suite(node["name"])
    assert len(cases) == len(node["types"]) * node["scenarios_per_type"]
    assert len({case.seed for case in cases}) == len(cases)
    assert [case.scenario_type for case in cases[:: node["scenarios_per_type"]]] == node["types"]
    assert reactive is bool(node.get("simulation", {}).get("reactive", False))
    assert {case.map_style for case in cases} == {node.get("map_style", "standard")}


def test_suites_share_no_seed_with_each_other_or_with_training_data() -> None:
    training_limit = int(_yaml(next(f for f in FILES if f.relative == "suite/synthetic_val.yaml"))["seed_offset"])
    seen: Dict[int, str] = {}
    for file in _of_kind(SUITE):
        name = _yaml(file)["name"]
        for case in load_suite(name)[0]:
            assert case.seed >= training_limit, f"{name}: seed {case.seed} is in the training range"
            assert case.seed not in seen, f"{name} and {seen.get(case.seed)} share seed {case.seed}"
            seen[case.seed] = name
    assert len(_of_kind(SUITE)) >= 2
    # the held-out suite measures the same thing as synthetic-val on other seeds (docs/synthetic.md)
    shapes = {(tuple(_yaml(f)["types"]), _yaml(f)["scenarios_per_type"]) for f in _of_kind(SUITE)}
    assert len(shapes) == 1, "every suite must list the same types with the same number of scenarios per type"


@pytest.mark.parametrize("file", _of_kind(TRAINING), ids=_ids(_of_kind(TRAINING)))
def test_training_configs_load_with_every_value(file: ConfigFile) -> None:
    config = load_training_config(file.path)
    assert isinstance(config, TrainingConfig)
    assert TrainingConfig.from_dict(config.to_dict()) == config
    node = _yaml(file)
    loaded = _leaves(config.to_dict())
    assert {key: loaded.get(key, "<missing>") for key in _leaves(node)} == _leaves(node)


@pytest.mark.parametrize("file", _of_kind(*DEVKIT_KINDS), ids=_ids(_of_kind(*DEVKIT_KINDS)))
def test_devkit_configs_have_the_builders_structure_and_existing_targets(file: ConfigFile) -> None:
    node = _yaml(file)
    assert isinstance(node, dict)
    if file.kind == TRAINING_EXPERIMENT:
        assert file.path.read_text(encoding="utf-8").startswith("# @package _global_"), "experiments set globals"
        assert isinstance(node.get("defaults"), list)
    elif file.group in ENTRY_GROUPS:
        entries = {key: value for key, value in node.items() if key != "defaults"}
        assert all(isinstance(v, dict) and "_target_" in v for v in entries.values()), list(entries)
        assert entries or file.group != "planner", "a planner file builds at least one planner"
    else:
        assert "_target_" in node
    for target in _targets(node):
        module, _, name = target.rpartition(".")
        if not module.startswith("flowdrive_planner"):
            continue
        source = _module_source(module)
        assert source.is_file(), f"{file.relative}: {target}: no module file {source}"
        tree = ast.parse(source.read_text(encoding="utf-8"))
        defined = {n.name for n in tree.body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
        assert name in defined, f"{file.relative}: {target}: {source} defines no {name}"
