"""The braking forecast (``ForecastConfig.decelerating_agents``): closed forms for a braking lead, constant
velocity for everything else and with the setting off."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pytest

from flowdrive_planner.scene import AgentTracks, AgentType
from flowdrive_planner.scoring.forecast import ForecastConfig, forecast_obstacles

from .test_forecast_centerline import scene

BRAKING = ForecastConfig(decelerating_agents=True)


def tracks_with_speeds(speeds: Sequence[Sequence[float]]) -> AgentTracks:
    """Vehicles along +x at y = -1.75, one row of speed history [m/s] (0.1 s apart, last = now) each, 20 m apart."""
    history = np.asarray(speeds, dtype=np.float64)  # [M, H]
    count, frames = history.shape
    poses = np.zeros((count, frames, 3))
    poses[:, :, 0] = 10.0 + 20.0 * np.arange(count)[:, None]
    poses[:, :, 1] = -1.75
    velocities = np.stack([history, np.zeros_like(history)], axis=-1)
    return AgentTracks(
        track_ids=tuple(f"v{index}" for index in range(count)),
        types=np.full(count, int(AgentType.VEHICLE)),
        poses=poses,
        velocities=velocities,
        sizes=np.tile([2.0, 4.8], (count, frames, 1)),
        valid=np.ones((count, frames), bool),
    )


def displacement(forecast_corners: np.ndarray, index: int) -> np.ndarray:
    """``[S]`` x displacement [m] of obstacle ``index``'s box from step 0."""
    centre = forecast_corners[:, index].mean(axis=1)  # [S, 2]
    return centre[:, 0] - centre[0, 0]


def test_a_braking_lead_keeps_braking_until_it_stops() -> None:
    braking = np.linspace(11.0, 10.0, 6)  # 1 m/s lost over the last 0.5 s: 2 m/s^2, now 10 m/s
    steady = np.full(6, 8.0)
    forecast = forecast_obstacles(scene(tracks_with_speeds([braking, steady])), BRAKING)
    held = (np.arange(50) // 2) * 2 * 0.1  # [s] PDM's hold of two steps
    stop = np.minimum(held, 5.0)  # stops after 10 / 2 = 5 s (beyond the 4.9 s forecast)
    np.testing.assert_allclose(displacement(forecast.corners, 0), 10.0 * stop - stop**2, atol=1e-9)
    np.testing.assert_allclose(displacement(forecast.corners, 1), 8.0 * held, atol=1e-9)  # steady: unchanged


def test_a_hard_braking_agent_stops_and_stays() -> None:
    hard = np.linspace(6.0, 4.0, 6)  # 4 m/s^2, now 4 m/s: stops after 1 s, 2 m on
    forecast = forecast_obstacles(scene(tracks_with_speeds([hard])), BRAKING)
    moved = displacement(forecast.corners, 0)
    np.testing.assert_allclose(moved[10:], 2.0, atol=1e-9)
    assert np.all(np.diff(moved) >= -1e-12)  # never backwards


def test_off_below_the_threshold_or_without_history_the_forecast_is_constant_velocity() -> None:
    braking = np.linspace(11.0, 10.0, 6)
    held = (np.arange(50) // 2) * 2 * 0.1
    off = forecast_obstacles(scene(tracks_with_speeds([braking])))
    np.testing.assert_allclose(displacement(off.corners, 0), 10.0 * held, atol=1e-9)
    gentle = np.linspace(10.1, 10.0, 6)  # 0.2 m/s^2 < 0.3
    mild = forecast_obstacles(scene(tracks_with_speeds([gentle])), BRAKING)
    np.testing.assert_allclose(displacement(mild.corners, 0), 10.0 * held, atol=1e-9)
    short = forecast_obstacles(scene(tracks_with_speeds([[11.0, 10.0]])), BRAKING)  # 2 frames < 0.5 s of history
    np.testing.assert_allclose(displacement(short.corners, 0), 10.0 * held, atol=1e-9)


def test_bad_braking_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="deceleration_window_s"):
        ForecastConfig(deceleration_window_s=0.0)
    with pytest.raises(ValueError, match="min_deceleration_mps2"):
        ForecastConfig(min_deceleration_mps2=-1.0)
