"""The package metadata: one version source, the licence, the type-hint marker and the devkit extra."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path
from typing import Any, Dict

import pytest

import flowdrive_planner

REPO_ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> Dict[str, Any]:
    try:
        import tomllib as toml
    except ImportError:  # Python < 3.11
        toml = pytest.importorskip("tomli")
    with open(REPO_ROOT / "pyproject.toml", "rb") as handle:
        return dict(toml.load(handle))


def test_the_version_has_one_source() -> None:
    project = _pyproject()
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "flowdrive_planner.__version__"}
    assert importlib.metadata.version("flowdrive-planner") == flowdrive_planner.__version__


def test_the_licence_file_is_the_apache_2_text_pyproject_names() -> None:
    assert _pyproject()["project"]["license"] == {"text": "Apache-2.0"}
    text = (REPO_ROOT / "LICENSE").read_text()
    assert text.startswith("                                 Apache License\n")
    assert "Version 2.0, January 2004" in text and "END OF TERMS AND CONDITIONS" in text
    assert "9. Accepting Warranty or Additional Liability." in text


def test_py_typed_is_shipped() -> None:
    assert (Path(flowdrive_planner.__file__).parent / "py.typed").is_file()
    assert "py.typed" in _pyproject()["tool"]["setuptools"]["package-data"]["flowdrive_planner"]


def test_the_nuplan_extra_pins_numpy_and_brings_lightning_without_touching_the_core() -> None:
    from packaging.requirements import Requirement

    project = _pyproject()["project"]
    extra = {Requirement(line).name.lower(): Requirement(line) for line in project["optional-dependencies"]["nuplan"]}
    assert not extra["numpy"].specifier.contains("2.4.0") and extra["numpy"].specifier.contains("1.26.4")
    assert {"pytorch-lightning", "pandas", "geopandas", "pyarrow", "sqlalchemy", "casadi", "bokeh"} <= set(extra)
    core = {Requirement(line).name.lower(): Requirement(line) for line in project["dependencies"]}
    assert "pytorch-lightning" not in core and str(core["numpy"].specifier) == ""
