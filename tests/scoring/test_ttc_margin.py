"""``scorer.ttc_margin_m``: the TTC check tests a grown ego box; collisions and the other metrics keep the real one."""

from __future__ import annotations

import numpy as np
import pytest

from flowdrive_planner.scene import VehicleParameters
from flowdrive_planner.scoring import ScorerConfig, score_candidates
from flowdrive_planner.scoring.states import ego_box_coords, grown_vehicle
from tests.scoring.scenes import constant_speed, context, obstacle

EGO_HALF_WIDTH = VehicleParameters().width / 2.0  # 1.1485 m


def passing_close(gap_m: float) -> tuple:
    """Ego at 10 m/s on the lane centre (y = -1.75) overtakes a 2 m wide car at 5 m/s whose left side runs
    ``gap_m`` right of ego's right side, 12 m ahead of the rear axle: parallel tracks, so no contact ever."""
    states = constant_speed([10.0])
    right_side = -1.75 - EGO_HALF_WIDTH
    slow = obstacle("slow", 12.0, right_side - gap_m - 1.0, velocity=(5.0, 0.0), size=(4.8, 2.0))
    return states, context(states, [slow])


@pytest.mark.parametrize(("margin", "ttc"), [(0.0, 1.0), (0.05, 1.0), (0.2, 0.0)])
def test_a_margin_wider_than_the_lateral_gap_is_a_ttc_infraction(margin: float, ttc: float) -> None:
    states, ctx = passing_close(gap_m=0.1)
    result = score_candidates(states, ctx, ScorerConfig(ttc_margin_m=margin))
    assert result.metrics.time_to_collision.tolist() == [ttc]
    assert result.metrics.no_at_fault_collision.tolist() == [1.0]  # the real box never touches
    assert result.metrics.drivable_area_compliance.tolist() == [1.0]


def test_the_margin_infraction_comes_when_the_projection_first_overlaps() -> None:
    # Grown front bumper 4.049 + 0.2 m ahead of the rear axle; the 0.9 s projection adds 9 m; the car's rear is at
    # 9.6 + 5 t + 4.5 m: they overlap from 10 t + 13.249 > 14.1 + 5 t, t > 0.17 s, i.e. from step 2.
    states, ctx = passing_close(gap_m=0.1)
    result = score_candidates(states, ctx, ScorerConfig(ttc_margin_m=0.2))
    np.testing.assert_allclose(result.metrics.time_to_ttc_infraction_s, [0.2])


def test_grown_vehicle_keeps_the_box_centre() -> None:
    states = constant_speed([10.0])
    vehicle = VehicleParameters()
    real, grown = ego_box_coords(states, vehicle), ego_box_coords(states, grown_vehicle(vehicle, 0.3))
    np.testing.assert_allclose(grown[..., 4, :], real[..., 4, :])
    width = np.linalg.norm(grown[..., 0, :] - grown[..., 3, :], axis=-1)
    length = np.linalg.norm(grown[..., 0, :] - grown[..., 1, :], axis=-1)
    np.testing.assert_allclose(width, vehicle.width + 0.6)
    np.testing.assert_allclose(length, vehicle.length + 0.6)


def test_a_negative_margin_is_refused() -> None:
    with pytest.raises(ValueError, match="ttc_margin_m"):
        ScorerConfig(ttc_margin_m=-0.1)
