"""Every YAML file under ``config/``, sorted into the way the suite checks it.

- devkit-free (``tests/test_configs.py``), each by our own loader:
  ``core/*.yaml`` (``CoreConfig``), ``suite/*.yaml`` (``load_suite``), ``training/*.yaml`` other than
  ``training_*.yaml`` (``load_training_config``);
- devkit (``tests/nuplan/test_all_configs.py``), composed inside the devkit's configs and instantiated: the groups
  of the simulation config (``planner/``, ``scenario_builder/``, ``scenario_filter/``), of the training config
  (``model/``, ``objective/``, ``callbacks/``, ``training_metric/``, ``splitter/``), the training experiments
  ``training/training_*.yaml`` (``+training=NAME``), and any other group file whose ``_target_`` is a devkit class
  or one of our devkit adapters.

A file that fits none of these has kind None, and ``tests/test_configs.py`` fails until a rule covers it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional

import pytest

__all__ = [
    "CONFIG_DIR",
    "CORE",
    "DEVKIT_GROUP",
    "DEVKIT_KINDS",
    "ENTRY_GROUPS",
    "SIMULATION_GROUP",
    "SUITE",
    "TRAINING",
    "TRAINING_EXPERIMENT",
    "TRAINING_GROUP",
    "ConfigFile",
    "classify",
    "config_files",
    "package_dirs",
]

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO_ROOT / "config"

CORE = "core"  # CoreConfig.from_dict
SUITE = "suite"  # flowdrive_planner.world.simulation.suite.load_suite
TRAINING = "training"  # flowdrive_planner.training.config.load_training_config
SIMULATION_GROUP = "simulation_group"  # a group of the devkit's default_simulation
TRAINING_GROUP = "training_group"  # a group of the devkit's default_training
TRAINING_EXPERIMENT = "training_experiment"  # default_training with +training=NAME
DEVKIT_GROUP = "devkit_group"  # another group with a devkit / adapter _target_ (config chosen by the devkit's groups)
DEVKIT_KINDS = (SIMULATION_GROUP, TRAINING_GROUP, TRAINING_EXPERIMENT, DEVKIT_GROUP)

SIMULATION_GROUPS = ("planner", "scenario_builder", "scenario_filter")
TRAINING_GROUPS = ("model", "objective", "callbacks", "training_metric", "splitter")
# groups whose options are mappings of named objects (the devkit's builders iterate over the entries)
ENTRY_GROUPS = ("planner", "objective", "callbacks", "training_metric")
DEVKIT_TARGET = re.compile(
    r"^\s*_target_:\s*['\"]?(nuplan\.|flowdrive_planner\.nuplan\.|flowdrive_planner\.feature_builders\.)", re.M
)


@dataclass(frozen=True)
class ConfigFile:
    """One YAML file: ``group`` is its folder under ``config/``, ``name`` its stem, ``kind`` one of the kinds above
    (None: not covered)."""

    path: Path
    group: str
    name: str
    kind: Optional[str]

    @property
    def relative(self) -> str:
        """The path under ``config/`` ("planner/flow_drive.yaml")."""
        return self.path.relative_to(CONFIG_DIR).as_posix()


def classify(relative: Path, text: str) -> Optional[str]:
    """The kind of the file at ``relative`` (under ``config/``) with contents ``text``; None when no rule fits.

    Only files one folder deep are Hydra group options; deeper files (nested groups) need a rule of their own.
    """
    if len(relative.parts) != 2 or relative.suffix != ".yaml":
        return None
    group, name = relative.parts[0], relative.stem
    if group == "core":
        return CORE
    if group == "suite":
        return SUITE
    if group == "training":
        return TRAINING_EXPERIMENT if name.startswith("training_") else TRAINING
    if group in SIMULATION_GROUPS:
        return SIMULATION_GROUP
    if group in TRAINING_GROUPS:
        return TRAINING_GROUP
    if DEVKIT_TARGET.search(text):
        return DEVKIT_GROUP
    return None


def config_files() -> List[ConfigFile]:
    """Every ``*.yaml`` under ``config/`` (recursively), sorted by path."""
    files = []
    for path in sorted(CONFIG_DIR.rglob("*.yaml")):
        relative = path.relative_to(CONFIG_DIR)
        kind = classify(relative, path.read_text(encoding="utf-8"))
        files.append(ConfigFile(path, relative.parent.as_posix(), relative.stem, kind))
    return files


def package_dirs() -> Dict[str, str]:
    """``[tool.setuptools] package-dir`` of pyproject.toml: installed package -> source folder (repository-relative).
    Skips the calling test where no TOML reader is available (Python < 3.11 without tomli)."""
    try:
        import tomllib as toml
    except ImportError:  # Python < 3.11
        toml = pytest.importorskip("tomli")
    with open(REPO_ROOT / "pyproject.toml", "rb") as handle:
        project = toml.load(handle)
    return dict(project["tool"]["setuptools"]["package-dir"])
