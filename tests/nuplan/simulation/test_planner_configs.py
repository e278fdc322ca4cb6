"""Every config/planner/*.yaml composes inside the devkit's simulation config and builds through its builder."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

pytest.importorskip("nuplan")

import nuplan.planning.script as devkit_script
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from flowdrive_planner.nuplan.simulation.planner import FlowDrivePlanner
from flowdrive_planner.planning import CoreConfig

CONFIG_DIR = Path(__file__).resolve().parents[3] / "config"
PLANNER_CONFIGS = sorted(path.stem for path in (CONFIG_DIR / "planner").glob("*.yaml"))
SIMULATION_DIR = str(Path(devkit_script.__file__).parent / "config" / "simulation")
SEARCHPATH = (
    "hydra.searchpath=[pkg://flowdrive_planner.config, pkg://nuplan.planning.script.config.common, "
    "pkg://nuplan.planning.script.experiments]"
)
EXPECTED_MODE = {"flow_drive": "flowdrive", "flow_drive_star": "flowdrive_star"}


def _compose(name: str, *overrides: str):  # type: ignore[no-untyped-def]
    with initialize_config_dir(config_dir=SIMULATION_DIR, version_base=None):
        return compose(
            "default_simulation",
            overrides=["+simulation=closed_loop_nonreactive_agents", f"planner={name}", SEARCHPATH, *overrides],
        )


def test_both_planner_configs_are_shipped() -> None:
    assert PLANNER_CONFIGS == ["flow_drive", "flow_drive_star"]


@pytest.mark.parametrize("name", PLANNER_CONFIGS)
def test_planner_config_composes_and_builds_through_the_devkit_builder(name: str) -> None:
    from nuplan.planning.script.builders.planner_builder import build_planners

    cfg = _compose(name, f"planner.{name}.checkpoint_path=/models/flowdrive.pt", f"planner.{name}.device=cpu")
    assert list(cfg.planner) == [name]
    node = OmegaConf.to_container(cfg.planner[name], resolve=True)
    assert isinstance(node, dict)
    core = dict(node["core"])
    core["mode"] = node["mode"]
    defaults = dataclasses.replace(CoreConfig(), mode=EXPECTED_MODE[name])
    assert dataclasses.asdict(CoreConfig.from_dict(core)) == dataclasses.asdict(defaults)
    planners = build_planners(cfg.planner, scenario=None)  # the submission path: no scenario
    assert len(planners) == 1 and isinstance(planners[0], FlowDrivePlanner)
    planner = planners[0]
    assert planner.mode == EXPECTED_MODE[name] and planner.name() == name
    assert planner.core is None  # nothing loaded before initialize()


def test_command_line_overrides_reach_the_nested_core_settings() -> None:
    cfg = _compose(
        "flow_drive_star",
        "planner.flow_drive_star.core.sampling.num_steps=4",
        "planner.flow_drive_star.conversion.keep_yellow_lights=true",
    )
    from hydra.utils import instantiate

    planner = instantiate(cfg.planner.flow_drive_star)
    assert planner._core_config.sampling.num_steps == 4
    assert planner._conversion_config.keep_yellow_lights is True


def test_the_official_core_preset_composes_as_the_hydra_group_option() -> None:
    from flowdrive_planner.planning.presets import load_core_config

    cfg = _compose("flow_drive_star", "core@planner.flow_drive_star.core=official")
    node = OmegaConf.to_container(cfg.planner.flow_drive_star.core, resolve=True)
    assert isinstance(node, dict) and "defaults" not in node
    assert CoreConfig.from_dict(node) == load_core_config("official")
