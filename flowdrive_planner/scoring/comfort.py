"""Comfort checks: the six nuPlan comfort bounds on the simulated states, with PDM's filtering.

Every signal is a Savitzky-Golay filtered (and, for jerks and yaw terms, differentiated) channel of the state
array, rounded to 8 decimals and compared with strict bounds at every step:

=================  =====================================================  ===========================
check              signal (window / polynomial order / derivative)        bound
=================  =====================================================  ===========================
lon_acceleration   a_x (T+1 / 2 / 0)                                      -4.05 < a_x < 2.40 m/s^2
lat_acceleration   a_y (T+1 / 2 / 0)                                      abs < 4.89 m/s^2
jerk               hypot(a_x, a_y) (8 / 2 / 0), then (T+1 / 2 / 1)        abs < 8.37 m/s^3
lon_jerk           a_x (8 / 2 / 0), then (T+1 / 2 / 1)                    abs < 4.13 m/s^3
yaw_acceleration   unwrapped heading (5 / 3 / 2)                          abs < 1.93 rad/s^2
yaw_rate           unwrapped heading (5 / 2 / 1)                          abs < 0.95 rad/s
=================  =====================================================  ===========================

The filter reproduces scipy's ``savgol_filter`` in its default ``interp`` mode (polynomial fits of the first and
last window at the edges) as one cached ``[T+1, T+1]`` linear operator, so K candidates cost one matrix product.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Tuple

import numpy as np

from flowdrive_planner.state_index import StateIndex

__all__ = ["COMFORT_CHECK_NAMES", "ComfortBounds", "comfort_checks", "savgol_matrix", "savgol_smooth"]

COMFORT_CHECK_NAMES: Tuple[str, ...] = (
    "lon_acceleration",
    "lat_acceleration",
    "jerk",
    "lon_jerk",
    "yaw_acceleration",
    "yaw_rate",
)


@dataclass(frozen=True)
class ComfortBounds:
    """The nuPlan comfort bounds (strict)."""

    min_lon_acceleration: float = -4.05  # [m/s^2]
    max_lon_acceleration: float = 2.40  # [m/s^2]
    max_abs_lat_acceleration: float = 4.89  # [m/s^2]
    max_abs_jerk: float = 8.37  # [m/s^3]
    max_abs_lon_jerk: float = 4.13  # [m/s^3]
    max_abs_yaw_acceleration: float = 1.93  # [rad/s^2]
    max_abs_yaw_rate: float = 0.95  # [rad/s]


def _fit_row(window: int, position: float, polyorder: int, deriv: int) -> np.ndarray:
    """Weights ``[window]`` giving the ``deriv``-th derivative at ``position`` of the least-squares polynomial."""
    offsets = np.arange(window, dtype=np.float64) - position
    vandermonde = offsets[:, None] ** np.arange(polyorder + 1)[None, :]
    return math.factorial(deriv) * np.linalg.pinv(vandermonde)[deriv]


@lru_cache(maxsize=64)
def _savgol_matrix_cached(size: int, window: int, polyorder: int, deriv: int, delta: float) -> np.ndarray:
    matrix = np.zeros((size, size), dtype=np.float64)
    half = window // 2
    # Interior: the window whose fit is evaluated at its middle; for an even window the middle lies half a
    # sample after the output index (window [i - half + 1, i + half]).
    centre = (window - 1) / 2.0
    start_offset = half if window % 2 else half - 1
    if deriv <= polyorder:
        interior = _fit_row(window, centre, polyorder, deriv)
        for index in range(half, size - half):
            start = index - start_offset
            matrix[index, start : start + window] = interior
        # Edges: the fit of the first / last window evaluated at the edge samples themselves.
        for index in range(half):
            matrix[index, :window] = _fit_row(window, float(index), polyorder, deriv)
            tail = size - half + index
            matrix[tail, size - window :] = _fit_row(window, float(tail - (size - window)), polyorder, deriv)
    matrix /= delta**deriv
    matrix.setflags(write=False)
    return matrix


def savgol_matrix(size: int, window: int, polyorder: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """Linear operator ``[size, size]`` of a Savitzky-Golay filter (scipy ``savgol_filter``, mode ``interp``).

    Args:
        size: signal length; the window is shortened to ``size`` when longer.
        window: window length (odd or even).
        polyorder: polynomial order, ``< window``.
        deriv: derivative order.
        delta: sample spacing (e.g. [s]); the output is divided by ``delta ** deriv``.
    """
    window = min(int(window), int(size))
    if polyorder >= window:
        raise ValueError(f"savgol_matrix: expected polyorder < window, got polyorder={polyorder}, window={window}")
    if deriv < 0 or delta <= 0:
        raise ValueError(f"savgol_matrix: expected deriv >= 0 and delta > 0, got deriv={deriv}, delta={delta}")
    return _savgol_matrix_cached(int(size), window, int(polyorder), int(deriv), float(delta))


def savgol_smooth(signal: np.ndarray, window: int, polyorder: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """Savitzky-Golay filter of ``signal`` ``[..., T]`` along its last axis."""
    matrix = savgol_matrix(signal.shape[-1], window, polyorder, deriv, delta)
    return np.einsum("ij,...j->...i", matrix, signal)


def _unwrap(headings: np.ndarray) -> np.ndarray:
    """Headings ``[..., T]`` with 2 pi jumps between successive samples removed."""
    jumps = np.round(np.diff(headings, axis=-1) / (2.0 * np.pi))
    adjustments = np.concatenate([np.zeros_like(headings[..., :1]), np.cumsum(jumps, axis=-1)], axis=-1)
    return headings - 2.0 * np.pi * adjustments


def _inside(values: np.ndarray, low: float, high: float) -> np.ndarray:
    return np.all((values > low) & (values < high), axis=-1)


def comfort_checks(states: np.ndarray, dt: float, bounds: ComfortBounds = ComfortBounds()) -> np.ndarray:
    """The six comfort checks ``[K, 6]`` (order :data:`COMFORT_CHECK_NAMES`) of states ``[K, T+1, 11]``.

    ``dt`` is the step between states [s]. True means the bound holds at every step.
    """
    if states.ndim != 3 or states.shape[-1] != len(StateIndex):
        raise ValueError(f"comfort_checks.states: expected shape [K, T+1, 11], got {list(states.shape)}")
    steps = states.shape[1]
    # The reference derives the derivative spacing as the mean of the time differences.
    delta = float(np.diff(np.arange(steps, dtype=np.float64) * dt).mean()) if steps > 1 else float(dt)
    acc_x = states[..., StateIndex.ACCELERATION_X]
    acc_y = states[..., StateIndex.ACCELERATION_Y]
    headings = _unwrap(states[..., StateIndex.HEADING])

    def smooth(signal: np.ndarray, window: int, polyorder: int, deriv: int = 0) -> np.ndarray:
        return np.round(savgol_smooth(signal, window, polyorder, deriv, delta if deriv else 1.0), 8)

    lon_acc = smooth(acc_x, steps, 2)
    lat_acc = smooth(acc_y, steps, 2)
    jerk = smooth(smooth(np.hypot(acc_x, acc_y), 8, 2), steps, 2, 1)
    lon_jerk = smooth(smooth(acc_x, 8, 2), steps, 2, 1)
    yaw_acc = smooth(headings, 5, 3, 2)
    yaw_rate = smooth(headings, 5, 2, 1)
    return np.stack(
        [
            _inside(lon_acc, bounds.min_lon_acceleration, bounds.max_lon_acceleration),
            _inside(lat_acc, -bounds.max_abs_lat_acceleration, bounds.max_abs_lat_acceleration),
            _inside(jerk, -bounds.max_abs_jerk, bounds.max_abs_jerk),
            _inside(lon_jerk, -bounds.max_abs_lon_jerk, bounds.max_abs_lon_jerk),
            _inside(yaw_acc, -bounds.max_abs_yaw_acceleration, bounds.max_abs_yaw_acceleration),
            _inside(yaw_rate, -bounds.max_abs_yaw_rate, bounds.max_abs_yaw_rate),
        ],
        axis=-1,
    )
