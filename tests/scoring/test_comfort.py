"""Savitzky-Golay operator (scipy parity, closed forms) and the comfort checks."""

from __future__ import annotations

import numpy as np
import pytest

from flowdrive_planner.scoring.comfort import COMFORT_CHECK_NAMES, comfort_checks, savgol_matrix, savgol_smooth
from flowdrive_planner.state_index import StateIndex

TIMES = np.arange(41) * 0.1


@pytest.mark.parametrize(
    ("window", "polyorder", "deriv"), [(8, 2, 0), (41, 2, 0), (41, 2, 1), (5, 3, 2), (5, 2, 1), (6, 3, 1)]
)
def test_matches_scipy_interp_mode(window: int, polyorder: int, deriv: int) -> None:
    signal = pytest.importorskip("scipy.signal")
    values = np.random.default_rng(0).normal(size=(3, 41))
    expected = signal.savgol_filter(values, window, polyorder, deriv=deriv, delta=0.1, axis=-1)
    np.testing.assert_allclose(savgol_smooth(values, window, polyorder, deriv, 0.1), expected, atol=1e-9)


def quadratic(t: np.ndarray) -> np.ndarray:
    return 1.0 - 2.0 * t + 3.0 * t**2


@pytest.mark.parametrize("window", [5, 41])
def test_polynomials_pass_through_and_differentiate_exactly(window: int) -> None:
    np.testing.assert_allclose(savgol_smooth(quadratic(TIMES), window, 2), quadratic(TIMES), atol=1e-9)
    np.testing.assert_allclose(savgol_smooth(quadratic(TIMES), window, 2, 1, 0.1), -2.0 + 6.0 * TIMES, atol=1e-8)
    np.testing.assert_allclose(savgol_smooth(quadratic(TIMES), window, 3, 2, 0.1), 6.0, atol=1e-6)


def test_even_window_evaluates_half_a_sample_late() -> None:
    # An even window has no centre sample: inside, the fit is read at t + dt / 2; the edge fits are exact.
    smoothed = savgol_smooth(quadratic(TIMES), 8, 2)
    np.testing.assert_allclose(smoothed[4:37], quadratic(TIMES[4:37] + 0.05), atol=1e-9)
    np.testing.assert_allclose(smoothed[[0, 3, 37, 40]], quadratic(TIMES[[0, 3, 37, 40]]), atol=1e-9)


def test_window_is_capped_and_bad_orders_raise() -> None:
    np.testing.assert_array_equal(savgol_matrix(10, 41, 2), savgol_matrix(10, 10, 2))
    with pytest.raises(ValueError, match="polyorder"):
        savgol_matrix(41, 3, 3)


def constant(speed: float) -> np.ndarray:
    states = np.zeros((1, 41, 11))
    states[..., StateIndex.X] = speed * TIMES
    states[..., StateIndex.VELOCITY_X] = speed
    return states


def test_constant_speed_is_comfortable() -> None:
    assert comfort_checks(constant(10.0), 0.1).tolist() == [[True] * len(COMFORT_CHECK_NAMES)]


@pytest.mark.parametrize(
    ("channel", "value", "failing"),
    [
        (StateIndex.ACCELERATION_X, 2.5, "lon_acceleration"),  # bound 2.40 m/s^2
        (StateIndex.ACCELERATION_X, -4.1, "lon_acceleration"),  # bound -4.05 m/s^2
        (StateIndex.ACCELERATION_Y, 5.0, "lat_acceleration"),  # bound 4.89 m/s^2
    ],
)
def test_constant_accelerations_beyond_the_bounds(channel: int, value: float, failing: str) -> None:
    states = constant(10.0)
    states[..., channel] = value
    checks = dict(zip(COMFORT_CHECK_NAMES, comfort_checks(states, 0.1)[0]))
    assert not checks[failing]
    assert sum(not ok for ok in checks.values()) == 1


def test_yaw_rate_bound_is_strict() -> None:
    # A constant yaw rate is differentiated exactly; 0.95 rad/s itself fails, just below passes.
    for rate, expected in ((0.9499, True), (0.95, False)):
        states = constant(10.0)
        states[..., StateIndex.HEADING] = np.remainder(rate * TIMES + np.pi, 2 * np.pi) - np.pi  # wrapped
        assert bool(comfort_checks(states, 0.1)[0, COMFORT_CHECK_NAMES.index("yaw_rate")]) is expected
