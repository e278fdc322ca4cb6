"""The timed stages of the core: CORE_STAGES names exactly what a plan records; per-stage series with 0 for absent."""

from __future__ import annotations

import numpy as np
import torch

from flowdrive_planner.planning import CORE_STAGES, CoreConfig, FlowDriveCore, stage_series

from .scenes import lead_vehicle_scene, small_net


def test_core_stages_are_the_keys_a_plan_records() -> None:
    star = FlowDriveCore(small_net()).plan(lead_vehicle_scene(), torch.Generator().manual_seed(0))
    assert not star.fallback and set(star.timings_ms) == {*CORE_STAGES, "total"}
    single = FlowDriveCore(small_net(), CoreConfig(mode="flowdrive")).plan(lead_vehicle_scene())
    assert set(single.timings_ms) == {*CORE_STAGES, "total"} - {
        "score",
        "score.context",
        "score.track",
        "score.metrics",
    }


def test_stage_series_has_one_value_per_step_and_zero_where_a_stage_did_not_run() -> None:
    steps = [{"encode": 2.0, "sample": 5.0, "total": 9.0}, {"encode": 3.0, "score.track": 1.5}, {}]
    series = stage_series(steps)
    assert list(series) == list(CORE_STAGES)
    np.testing.assert_array_equal(series["encode"], [2.0, 3.0, 0.0])
    np.testing.assert_array_equal(series["sample"], [5.0, 0.0, 0.0])
    np.testing.assert_array_equal(series["score.track"], [0.0, 1.5, 0.0])
    np.testing.assert_array_equal(series["select"], np.zeros(3))
    assert list(stage_series(steps, ("total",))) == ["total"] and stage_series([])["encode"].shape == (0,)
