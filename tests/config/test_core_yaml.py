"""The shipped YAML is the single source of truth for the planner step: complete, equal to the defaults, and with
one time step (``dt_s``) and one mode knob, both when loaded alone and when Hydra composes it into a planner."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Dict, List

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from flowdrive_planner.planning import CoreConfig

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
CORE_YAML = CONFIG_DIR / "core" / "default.yaml"


def _missing_keys(instance: Any, node: Any, prefix: str = "") -> List[str]:
    """Dataclass fields (recursively) that the YAML node does not spell out."""
    missing = []
    for item in dataclasses.fields(instance):
        key = f"{prefix}{item.name}"
        if item.name not in node:
            missing.append(key)
            continue
        value = getattr(instance, item.name)
        if dataclasses.is_dataclass(value):
            missing += _missing_keys(value, node[item.name], key + ".")
    return missing


def _core_node(*overrides: str) -> Dict[str, Any]:
    node = OmegaConf.merge(OmegaConf.load(CORE_YAML), OmegaConf.from_dotlist(list(overrides)))
    container = OmegaConf.to_container(node, resolve=True)
    assert isinstance(container, dict)
    return container  # type: ignore[return-value]


def _composed_planner(name: str, *overrides: str) -> Any:
    """``planner=<name>`` composed by Hydra from our config folder alone (the core arrives as a group node)."""
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        return compose(overrides=[f"+planner={name}", *overrides]).planner[name]


def test_core_yaml_lists_every_field_and_equals_the_defaults() -> None:
    node = _core_node()
    assert _missing_keys(CoreConfig(), node) == []
    loaded = CoreConfig.from_dict(node)
    assert dataclasses.asdict(loaded) == dataclasses.asdict(CoreConfig())


def test_core_yaml_override_selects_plain_flowdrive() -> None:
    assert CoreConfig.from_dict(_core_node("mode=flowdrive")).mode == "flowdrive"


def test_the_time_step_is_set_once_and_the_sections_follow_it() -> None:
    text = CORE_YAML.read_text(encoding="utf-8")
    assert "dt_s: ${..dt_s}" in text and "dt: ${..dt_s}" in text  # postprocess.dt_s, forecast.dt
    config = CoreConfig.from_dict(_core_node("dt_s=0.05"))
    assert (config.dt_s, config.postprocess.dt_s, config.forecast.dt) == (0.05, 0.05, 0.05)
    with pytest.raises(ValueError, match="unresolved interpolation"):  # loaded without resolving
        CoreConfig.from_dict(OmegaConf.to_container(OmegaConf.load(CORE_YAML)))  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["flow_drive", "flow_drive_star"])
def test_the_core_composed_into_a_planner_resolves_its_time_step(name: str) -> None:
    planner = _composed_planner(name, f"planner.{name}.core.dt_s=0.05")
    core = OmegaConf.to_container(planner.core, resolve=True)
    assert isinstance(core, dict)
    config = CoreConfig.from_dict(core)  # type: ignore[arg-type]
    assert (config.dt_s, config.postprocess.dt_s, config.forecast.dt) == (0.05, 0.05, 0.05)
    defaults = OmegaConf.to_container(_composed_planner(name).core, resolve=True)
    assert dataclasses.asdict(CoreConfig.from_dict(defaults)) == dataclasses.asdict(CoreConfig())  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["flow_drive", "flow_drive_star"])
def test_the_planner_files_set_the_mode_once(name: str) -> None:
    node = OmegaConf.load(CONFIG_DIR / "planner" / f"{name}.yaml")[name]
    assert node.mode == {"flow_drive": "flowdrive", "flow_drive_star": "flowdrive_star"}[name]
    assert "core" not in node  # the composed core's mode is replaced by the planner's ``mode``


def test_guidance_offers_only_what_the_planner_runs() -> None:
    guidance = _core_node()["sampling"]["guidance"]
    assert "direction" not in guidance  # ego-heading guidance only; lane tangents are a flow-level argument
    with pytest.raises(ValueError, match=r"CoreConfig\.sampling\.guidance: unknown keys \['direction'\]"):
        CoreConfig.from_dict({"sampling": {"guidance": {"direction": "lane"}}})
