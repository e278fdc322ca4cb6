"""Input validation, configuration round trips and the fixture loader's error paths."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import box

from flowdrive_planner.scene import VehicleParameters
from flowdrive_planner.scoring import DrivableArea, ObstacleForecast, ScorerConfig, score_candidates
from flowdrive_planner.scoring.pdm_fixture import default_reference_dir, load_pdm_fixture
from flowdrive_planner.scoring.states import BoxPoint, ego_box_coords

from .scenes import constant_speed, context


def test_ego_box_closed_form() -> None:
    state = np.zeros(11)
    state[2] = np.pi / 2  # facing +y
    coords = ego_box_coords(state[None], VehicleParameters())[0]
    np.testing.assert_allclose(coords[BoxPoint.CENTER], [0.0, 1.461], atol=1e-12)
    np.testing.assert_allclose(coords[BoxPoint.FRONT_LEFT], [-1.1485, 4.049], atol=1e-12)
    np.testing.assert_allclose(coords[BoxPoint.REAR_RIGHT], [1.1485, -1.127], atol=1e-12)


def test_config_round_trip_and_errors() -> None:
    config = ScorerConfig(mode="pdm_compat", ttc_offsets_steps=(0, 5))
    assert ScorerConfig.from_dict(config.to_dict()) == config
    assert json.loads(json.dumps(config.to_dict()))["ttc_offsets_steps"] == [0, 5]
    assert ScorerConfig().weights() == {
        "progress": 5.0,
        "ttc": 5.0,
        "comfort": 2.0,
        "speed_limit": 4.0,
        "red_light": 8.0,
    }
    with pytest.raises(ValueError, match="mode"):
        ScorerConfig(mode="fast")
    with pytest.raises(ValueError, match="progress_weight"):
        ScorerConfig(progress_weight=-1.0)
    with pytest.raises(ValueError, match="unknown keys"):
        ScorerConfig.from_dict({"weight": 1})
    with pytest.raises(ValueError, match="ttc_offsets_steps"):
        ScorerConfig(ttc_offsets_steps=(3, 0))


def test_bad_states_raise() -> None:
    states = constant_speed([5.0])
    scene = context(states)
    with pytest.raises(ValueError, match=r"states: expected shape \[\*, \*, 11\]"):
        score_candidates(states[..., :10], scene)
    bad = states.copy()
    bad[0, 3, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        score_candidates(bad, scene)
    with pytest.raises(ValueError, match="forecast steps"):
        score_candidates(constant_speed([5.0])[:, :1].repeat(45, axis=1), scene)


def test_context_fields_are_checked() -> None:
    with pytest.raises(ValueError, match=r"ObstacleForecast\.corners"):
        ObstacleForecast(("a",), np.zeros((50, 2, 4, 2)), np.ones(1, bool), np.ones(1, bool))
    with pytest.raises(ValueError, match="unique"):
        ObstacleForecast(("a", "a"), np.zeros((50, 2, 4, 2)), np.ones(2, bool), np.ones(2, bool))
    with pytest.raises(ValueError, match=r"DrivableArea\.polygons"):
        DrivableArea(("a", "b"), (box(0, 0, 1, 1),), np.ones(2, bool))
    with pytest.raises(ValueError, match="speed_limit_mps"):
        DrivableArea(("a",), (box(0, 0, 1, 1),), np.ones(1, bool), np.array([-1.0]))


def test_empty_world_is_off_road_but_scores() -> None:
    states = constant_speed([5.0, 10.0])
    scene = context(states, drivable=DrivableArea.empty())
    result = score_candidates(states, scene)
    np.testing.assert_array_equal(result.metrics.drivable_area_compliance, [0.0, 0.0])
    np.testing.assert_array_equal(result.scores, [0.0, 0.0])
    assert result.best_index == 0


def test_reference_dir_override_and_bad_fixture(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLOWDRIVE_REFERENCE_DIR", str(tmp_path))
    assert default_reference_dir() == tmp_path
    (tmp_path / "pdm_fixtures").mkdir()
    (tmp_path / "pdm_fixtures" / "odd.json").write_text(json.dumps({"format": "other", "format_version": 1}))
    with pytest.raises(ValueError, match="pdm_candidate_fixture"):
        load_pdm_fixture("odd")
    with pytest.raises(FileNotFoundError):
        load_pdm_fixture("missing")
