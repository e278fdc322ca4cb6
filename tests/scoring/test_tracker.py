"""LQR tracker + kinematic bicycle: closed-form references tracked from a consistent initial state."""

from __future__ import annotations

import numpy as np
import pytest

from flowdrive_planner.scene import VehicleParameters
from flowdrive_planner.scoring.tracker import (
    TrackerConfig,
    candidate_reference_poses,
    fit_reference_profiles,
    simulate,
)
from flowdrive_planner.state_index import StateIndex

TIMES = np.arange(41) * 0.1
WHEEL_BASE = VehicleParameters().wheel_base


def ego(speed: float, steering: float = 0.0) -> np.ndarray:
    state = np.zeros(11)
    state[StateIndex.VELOCITY_X] = speed
    state[StateIndex.STEERING_ANGLE] = steering
    state[StateIndex.ANGULAR_VELOCITY] = speed * np.tan(steering) / WHEEL_BASE
    return state


@pytest.mark.parametrize("speed", [3.0, 10.0, 15.0])
def test_straight_constant_speed_is_tracked(speed: float) -> None:
    reference = np.stack([speed * TIMES, np.zeros(41), np.zeros(41)], axis=-1)[None]
    states = simulate(reference, ego(speed))
    assert np.hypot(*(states[0, :, :2] - reference[0, :, :2]).T).max() < 0.1
    np.testing.assert_allclose(states[0, :, StateIndex.VELOCITY_X], speed, atol=1e-6)


def test_thirty_metre_curve_is_tracked() -> None:
    radius, speed = 30.0, 10.0
    angle = speed * TIMES / radius
    reference = np.stack([radius * np.sin(angle), radius * (1 - np.cos(angle)), angle], axis=-1)[None]
    states = simulate(reference, ego(speed, np.arctan(WHEEL_BASE / radius)))
    assert np.hypot(*(states[0, :, :2] - reference[0, :, :2]).T).max() < 0.5


def test_lateral_offset_is_corrected() -> None:
    reference = np.stack([10.0 * TIMES, np.zeros(41), np.zeros(41)], axis=-1)[None]
    start = ego(10.0)
    start[StateIndex.Y] = 0.5
    states = simulate(reference, start)
    assert abs(states[0, -1, StateIndex.Y]) < 0.15
    assert np.all(np.abs(states[0, :, StateIndex.Y]) <= 0.5 + 1e-9)


def test_stationary_reference_keeps_a_stopped_ego_still() -> None:
    reference = np.zeros((2, 41, 3))
    states = simulate(reference, ego(0.0))
    np.testing.assert_allclose(states[..., :3], 0.0, atol=1e-12)


def test_row_zero_is_the_true_state_and_candidates_are_independent() -> None:
    start = ego(8.0)
    start[StateIndex.ACCELERATION_X] = 0.4
    straight = np.stack([8.0 * TIMES, np.zeros(41), np.zeros(41)], axis=-1)
    slow = np.stack([4.0 * TIMES, np.zeros(41), np.zeros(41)], axis=-1)
    both = simulate(np.stack([straight, slow]), start)
    alone = simulate(slow[None], start)
    np.testing.assert_array_equal(both[:, 0], np.stack([start, start]))
    np.testing.assert_allclose(both[1], alone[0], atol=1e-12)
    assert both[1, -1, StateIndex.X] < both[0, -1, StateIndex.X]


def test_velocity_fit_recovers_a_constant_acceleration() -> None:
    # x = 5 t + t^2 (a = 2 m/s^2): the devkit's jerk penalty leaves a constant acceleration unpenalised.
    x = 5.0 * TIMES + TIMES**2
    poses = np.stack([x, np.zeros(41), np.zeros(41)], axis=-1)[None]
    profiles = fit_reference_profiles(poses, 0.1, TrackerConfig(velocity_regularizer="devkit"))
    midpoints = 5.0 + 2.0 * (TIMES[:-1] + 0.05)
    np.testing.assert_allclose(profiles.velocity[0], midpoints, atol=1e-6)  # displacement i = dt * v_i
    np.testing.assert_allclose(profiles.acceleration[0], 2.0, atol=1e-6)
    np.testing.assert_allclose(profiles.curvature[0], 0.0, atol=1e-9)


def test_candidate_reference_poses_prepend_the_ego_pose() -> None:
    start = ego(5.0)
    start[[StateIndex.X, StateIndex.Y, StateIndex.HEADING]] = [10.0, -2.0, np.pi / 2]
    local = np.array([[[1.0, 0.0, 0.0], [2.0, 1.0, 0.5]]])
    poses = candidate_reference_poses(local, start)
    np.testing.assert_allclose(
        poses[0], [[10.0, -2.0, np.pi / 2], [10.0, -1.0, np.pi / 2], [9.0, 0.0, np.pi / 2 + 0.5]], atol=1e-12
    )


def test_bad_inputs_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="reference_poses"):
        simulate(np.zeros((2, 41, 2)), ego(1.0))
    with pytest.raises(ValueError, match="ego_state"):
        simulate(np.zeros((2, 41, 3)), np.zeros(10))
    with pytest.raises(ValueError, match="finite"):
        simulate(np.full((1, 41, 3), np.nan), ego(1.0))
    with pytest.raises(ValueError, match="velocity_regularizer"):
        TrackerConfig(velocity_regularizer="other")
