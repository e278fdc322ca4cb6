"""Every devkit config under config/ composes inside the devkit's own simulation / training config and builds
through the devkit's builders into objects of the devkit's types (the files are found by tests/config_catalog.py,
so new ones are covered as they appear)."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any, Callable, Dict, List

import pytest

pytest.importorskip("nuplan")

import hydra
import nuplan.planning.script as devkit_script
import pytorch_lightning as pl
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from hydra.utils import get_class, instantiate
from nuplan.planning.scenario_builder.abstract_scenario_builder import AbstractScenarioBuilder
from nuplan.planning.scenario_builder.scenario_filter import ScenarioFilter
from nuplan.planning.script.builders.model_builder import build_torch_module_wrapper
from nuplan.planning.script.builders.objectives_builder import build_objectives
from nuplan.planning.script.builders.planner_builder import build_planners
from nuplan.planning.script.builders.scenario_building_builder import build_scenario_builder
from nuplan.planning.script.builders.scenario_filter_builder import build_scenario_filter
from nuplan.planning.script.builders.splitter_builder import build_splitter
from nuplan.planning.script.builders.training_metrics_builder import build_training_metrics
from nuplan.planning.simulation.planner.abstract_planner import AbstractPlanner
from nuplan.planning.training.data_loader.splitter import AbstractSplitter
from nuplan.planning.training.modeling.metrics.abstract_training_metric import AbstractTrainingMetric
from nuplan.planning.training.modeling.objectives.abstract_objective import AbstractObjective
from nuplan.planning.training.modeling.torch_module_wrapper import TorchModuleWrapper
from omegaconf import OmegaConf

from tests.config_catalog import (
    DEVKIT_GROUP,
    ENTRY_GROUPS,
    SIMULATION_GROUP,
    TRAINING_EXPERIMENT,
    TRAINING_GROUP,
    ConfigFile,
    config_files,
)

DEVKIT_CONFIG = Path(devkit_script.__file__).resolve().parent / "config"
SEARCHPATH = (
    "hydra.searchpath=[pkg://flowdrive_planner.config,pkg://nuplan.planning.script.config.common,"
    "pkg://nuplan.planning.script.experiments]"
)
# default_training leaves these groups mandatory (???); a composition of one of our groups fills the others (None:
# dropped; the devkit's one splitter lists every nuPlan log and takes seconds to load)
TRAINING_BASE = {"splitter": None, "objective": "[imitation_objective]", "training_metric": "[avg_heading_error]"}

BUILDERS: Dict[str, Callable[[Any], List[Any]]] = {
    "planner": lambda cfg: build_planners(cfg.planner, None),
    "scenario_builder": lambda cfg: [build_scenario_builder(cfg)],
    "scenario_filter": lambda cfg: [build_scenario_filter(cfg.scenario_filter)],
    "model": lambda cfg: [build_torch_module_wrapper(cfg.model)],
    "objective": build_objectives,
    "training_metric": build_training_metrics,
    "splitter": lambda cfg: [build_splitter(cfg.splitter)],
    # the devkit's build_callbacks also adds a Lightning-1.x GPU monitor; the entries are built the same way
    "callbacks": lambda cfg: [instantiate(entry) for entry in cfg.callbacks.values()],
}
TYPES: Dict[str, type] = {
    "planner": AbstractPlanner,
    "scenario_builder": AbstractScenarioBuilder,
    "scenario_filter": ScenarioFilter,
    "model": TorchModuleWrapper,
    "objective": AbstractObjective,
    "training_metric": AbstractTrainingMetric,
    "splitter": AbstractSplitter,
    "callbacks": pl.Callback,
}
FILES = config_files()


def _of_kind(kind: str) -> List[ConfigFile]:
    return [f for f in FILES if f.kind == kind]


def _ids(files: List[ConfigFile]) -> List[str]:
    return [f.relative for f in files]


def _version_base() -> Dict[str, Any]:
    """The devkit scripts' Hydra behaviour: no version_base, read by Hydra >= 1.2 as 1.1 (1.1 has no parameter)."""
    major, minor = (int(part) for part in hydra.__version__.split(".")[:2])
    return {"version_base": "1.1"} if (major, minor) >= (1, 2) else {}


def _compose(primary: str, overrides: List[str]) -> Any:
    """``primary`` (default_simulation | default_training) of the devkit with our search path and ``overrides``."""
    folder = "simulation" if primary == "default_simulation" else "training"
    with initialize_config_dir(config_dir=str(DEVKIT_CONFIG / folder), **_version_base()):
        return compose(primary, overrides=[SEARCHPATH, *overrides])


def _selection(file: ConfigFile) -> str:
    return f"[{file.name}]" if file.group in ENTRY_GROUPS else file.name


def _training_overrides(file: ConfigFile) -> List[str]:
    """Selections of default_training's mandatory groups, ``file``'s own group selecting ``file``."""
    selections = {**TRAINING_BASE, file.group: _selection(file)}
    return [f"~{group}" if choice is None else f"{group}={choice}" for group, choice in selections.items()]


def _build(cfg: Any, group: str) -> List[Any]:
    """The group's objects, by the devkit's builder (or each entry / the node instantiated for other groups)."""
    if group in BUILDERS:
        return BUILDERS[group](cfg)
    node = cfg[group]
    return [instantiate(node)] if "_target_" in node else [instantiate(entry) for entry in node.values()]


def _expected(file: ConfigFile) -> List[str]:
    """The ``_target_`` of each object the file defines, in order."""
    node = OmegaConf.to_container(OmegaConf.load(file.path)) or {}
    assert isinstance(node, dict)
    if "_target_" in node:
        return [node["_target_"]]
    return [entry["_target_"] for key, entry in node.items() if key != "defaults"]


def _check_objects(file: ConfigFile, objects: List[Any]) -> None:
    assert [type(o) for o in objects] == [get_class(target) for target in _expected(file)]
    base = TYPES.get(file.group)
    if base is not None:
        assert all(isinstance(o, base) for o in objects), f"{file.relative}: expected {base.__name__} objects"
    if file.group == "planner":  # the devkit pickles one planner per scenario to its workers
        assert [type(pickle.loads(pickle.dumps(o))) for o in objects] == [type(o) for o in objects]


@pytest.fixture(autouse=True)
def _nuplan_paths(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The devkit's configs interpolate these (nothing is read from them here)."""
    for name in ("NUPLAN_DATA_ROOT", "NUPLAN_MAPS_ROOT", "NUPLAN_EXP_ROOT"):
        monkeypatch.setenv(name, str(tmp_path / name.lower()))


@pytest.mark.parametrize("file", _of_kind(SIMULATION_GROUP), ids=_ids(_of_kind(SIMULATION_GROUP)))
def test_simulation_group_configs_compose_and_build(file: ConfigFile) -> None:
    cfg = _compose("default_simulation", ["~splitter", f"{file.group}={_selection(file)}"])
    _check_objects(file, _build(cfg, file.group))


@pytest.mark.parametrize("file", _of_kind(TRAINING_GROUP), ids=_ids(_of_kind(TRAINING_GROUP)))
def test_training_group_configs_compose_and_build(file: ConfigFile) -> None:
    cfg = _compose("default_training", _training_overrides(file))
    _check_objects(file, _build(cfg, file.group))


@pytest.mark.parametrize("file", _of_kind(DEVKIT_GROUP), ids=_ids(_of_kind(DEVKIT_GROUP)))
def test_other_devkit_group_configs_compose_and_build(file: ConfigFile) -> None:
    """A group of the devkit's training config when the devkit has it there, else of the simulation config."""
    training = (DEVKIT_CONFIG / "training" / file.group).is_dir()
    primary = "default_training" if training else "default_simulation"
    overrides = _training_overrides(file) if training else [f"{file.group}={_selection(file)}"]
    try:
        cfg = _compose(primary, overrides)
    except ConfigCompositionException:  # a group the primary config has no default for: add it
        cfg = _compose(primary, [f"+{o}" if o.startswith(f"{file.group}=") else o for o in overrides])
    _check_objects(file, _build(cfg, file.group))


@pytest.mark.parametrize("file", _of_kind(TRAINING_EXPERIMENT), ids=_ids(_of_kind(TRAINING_EXPERIMENT)))
def test_training_experiments_compose_completely_and_build(file: ConfigFile) -> None:
    """``run_training +training=NAME``: nothing left mandatory, and every trainable part builds."""
    cfg = _compose("default_training", [f"+training={file.name}"])
    assert OmegaConf.missing_keys(cfg) == set()
    for group in ("model", "objective", "training_metric", "splitter", "callbacks"):
        if cfg.get(group) is not None:
            objects = _build(cfg, group)
            assert all(isinstance(o, TYPES[group]) for o in objects), group
    assert isinstance(build_scenario_filter(cfg.scenario_filter), ScenarioFilter)
