"""Planner-step presets: composition through defaults lists, dotted overrides, the mode, and their clear errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from flowdrive_planner.planning import CoreConfig
from flowdrive_planner.planning.presets import compose_core_mapping, load_core_config
from flowdrive_planner.planning.route_copies import RouteCopyConfig


def test_default_preset_is_the_dataclass_default_and_official_is_the_published_step() -> None:
    assert load_core_config("default") == CoreConfig()
    assert load_core_config("official") == CoreConfig.published()
    default, official = CoreConfig(), CoreConfig.published()
    differing = {
        item.name
        for item in dataclasses.fields(CoreConfig)
        if getattr(default, item.name) != getattr(official, item.name)
    }
    assert differing == {"route_copies", "idm_candidates", "scorer", "forecast"}  # the ablations that won (results.md)
    assert (default.route_copies.num_copies, official.route_copies.num_copies) == (6, 0)
    assert default.idm_candidates.enabled and not official.idm_candidates.enabled
    assert default.idm_candidates.proposals.lateral_offsets_m == (0.0,)
    assert official.idm_candidates.proposals.lateral_offsets_m == (0.0, -1.0, 1.0)  # PDM-Closed's
    assert default.scorer == dataclasses.replace(official.scorer, driven_comfort=True)
    assert default.forecast == dataclasses.replace(
        official.forecast, drivable_radius_m=120.0, decelerating_agents=True, map_drivable_area=True
    )
    changed = CoreConfig.published(route_copies=RouteCopyConfig(num_copies=6))
    assert changed.route_copies.num_copies == 6 and not changed.idm_candidates.enabled


def test_overrides_apply_last_with_types_and_interpolations_resolved() -> None:
    config = load_core_config("default", ["sampling.num_steps=4", "dt_s=0.2"], mode="flowdrive")
    assert config.sampling.num_steps == 4 and config.mode == "flowdrive"
    assert config.postprocess.dt_s == 0.2 and config.forecast.dt == 0.2  # ${..dt_s} follows the override
    assert config.scorer == CoreConfig().scorer


def test_a_preset_file_composes_its_defaults_then_itself(tmp_path: Path) -> None:
    (tmp_path / "base.yaml").write_text("sampling:\n  num_steps: 6\nscorer:\n  ttc_weight: 1.0\n")
    (tmp_path / "mine.yaml").write_text("defaults:\n  - base\n  - _self_\nsampling:\n  num_steps: 3\n")
    values = compose_core_mapping(str(tmp_path / "mine.yaml"))
    assert values == {"sampling": {"num_steps": 3}, "scorer": {"ttc_weight": 1.0}}
    config = load_core_config(str(tmp_path / "mine.yaml"))
    assert config.sampling.num_steps == 3 and config.scorer.ttc_weight == 1.0
    assert config.sampling.guidance == CoreConfig().sampling.guidance  # absent fields keep their defaults


def test_bad_presets_and_overrides_fail_clearly(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no core named 'nonexistent'"):
        load_core_config("nonexistent")
    with pytest.raises(ValueError, match="no file"):
        load_core_config(str(tmp_path / "absent.yaml"))
    with pytest.raises(ValueError, match="key=value"):
        load_core_config("default", ["sampling.num_steps"])
    with pytest.raises(ValueError, match="unknown keys"):
        load_core_config("default", ["sampling.num_stepz=4"])
    (tmp_path / "a.yaml").write_text("defaults:\n  - b\n")
    (tmp_path / "b.yaml").write_text("defaults:\n  - a\n")
    with pytest.raises(ValueError, match="loops"):
        load_core_config(str(tmp_path / "a.yaml"))
