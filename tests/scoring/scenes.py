"""Hand-built scoring scenes with known answers: a straight two-lane road along +x, constant-velocity objects."""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np
from shapely.geometry import Polygon, box

from flowdrive_planner.scoring import DrivableArea, ObstacleForecast, RedLights, ScoringContext, StateIndex

DT = 0.1
STEPS = 41  # states per candidate (4 s)
FORECAST_STEPS = 50
LANE_WIDTH = 3.5  # [m]


def road(limit_mps: float = 15.0, x_min: float = -100.0, x_max: float = 200.0) -> DrivableArea:
    """Ego lane (on route) y in [-3.5, 0] and the oncoming lane (off route) y in [0, 3.5]."""
    return DrivableArea(
        ids=("ego_lane", "oncoming_lane"),
        polygons=(box(x_min, -LANE_WIDTH, x_max, 0.0), box(x_min, 0.0, x_max, LANE_WIDTH)),
        on_route=np.array([True, False]),
        speed_limit_mps=np.array([limit_mps, limit_mps]),
    )


def box_corners(x: float, y: float, heading: float, length: float, width: float) -> np.ndarray:
    """Corners ``[4, 2]`` (front-left, rear-left, rear-right, front-right) of a box centred at (x, y)."""
    forward = np.array([np.cos(heading), np.sin(heading)]) * length / 2.0
    left = np.array([-np.sin(heading), np.cos(heading)]) * width / 2.0
    centre = np.array([x, y])
    return np.stack(
        [centre + forward + left, centre - forward + left, centre - forward - left, centre + forward - left]
    )


def obstacle(
    token: str,
    x: float,
    y: float,
    velocity: Tuple[float, float] = (0.0, 0.0),
    size: Tuple[float, float] = (4.8, 2.0),
    heading: float = 0.0,
    is_agent: bool = True,
) -> dict:
    """One object moving at constant ``velocity`` [m/s]; ``size`` is (length, width) [m]."""
    return {
        "token": token,
        "x": x,
        "y": y,
        "velocity": velocity,
        "size": size,
        "heading": heading,
        "is_agent": is_agent,
    }


def forecast(objects: Sequence[dict], steps: int = FORECAST_STEPS) -> ObstacleForecast:
    """Constant-velocity footprints over ``steps`` steps of DT (no hold)."""
    if not objects:
        return ObstacleForecast.empty(steps)
    times = np.arange(steps) * DT
    corners = []
    for item in objects:
        base = box_corners(item["x"], item["y"], item["heading"], *item["size"])
        corners.append(base[None] + times[:, None, None] * np.asarray(item["velocity"])[None, None])
    speed = np.array([np.hypot(*item["velocity"]) for item in objects])
    is_agent = np.array([item["is_agent"] for item in objects])
    return ObstacleForecast(
        tokens=tuple(item["token"] for item in objects),
        corners=np.stack(corners, axis=1),
        is_agent=is_agent,
        is_stopped=~is_agent | (speed <= 0.05),
        types=tuple("VEHICLE" if item["is_agent"] else "TRAFFIC_CONE" for item in objects),
    )


def states_from_xy(x: np.ndarray, y: np.ndarray, speed: Optional[np.ndarray] = None) -> np.ndarray:
    """States ``[K, T+1, 11]`` along rear-axle tracks ``x, y`` ``[K, T+1]``; headings from the motion."""
    x, y = np.atleast_2d(x).astype(float), np.atleast_2d(y).astype(float)
    dx, dy = np.gradient(x, DT, axis=1), np.gradient(y, DT, axis=1)
    states = np.zeros((*x.shape, 11))
    states[..., StateIndex.X], states[..., StateIndex.Y] = x, y
    moving = np.hypot(dx, dy) > 1e-9
    states[..., StateIndex.HEADING] = np.where(moving, np.arctan2(dy, dx), 0.0)
    states[..., StateIndex.VELOCITY_X] = np.hypot(dx, dy) if speed is None else speed
    states[..., StateIndex.ACCELERATION_X] = np.gradient(states[..., StateIndex.VELOCITY_X], DT, axis=1)
    return states


def constant_speed(speeds_mps: Sequence[float], x0: float = 0.0, y0: float = -1.75) -> np.ndarray:
    """Straight candidates along +x at constant speeds [m/s] from rear axle (x0, y0)."""
    times = np.arange(STEPS) * DT
    x = x0 + np.asarray(speeds_mps, dtype=float)[:, None] * times[None]
    return states_from_xy(x, np.full_like(x, y0), np.repeat(np.asarray(speeds_mps, float)[:, None], STEPS, 1))


def context(
    states: np.ndarray,
    objects: Sequence[dict] = (),
    drivable: Optional[DrivableArea] = None,
    red_lights: Sequence[Polygon] = (),
    intersections: Sequence[Polygon] = (),
) -> ScoringContext:
    """Context on the straight road; the centreline runs along the ego lane centre; ego = row 0 of candidate 0."""
    return ScoringContext(
        ego_state=states[0, 0],
        obstacles=forecast(objects),
        drivable_area=drivable if drivable is not None else road(),
        centerline=np.array([[-100.0, -1.75], [200.0, -1.75]]),
        intersections=tuple(intersections),
        red_lights=RedLights(tuple(f"red_{i}" for i in range(len(red_lights))), tuple(red_lights)),
        dt=DT,
    )
