"""Pure, vectorized scoring metrics over K candidates of T+1 states (PDM semantics plus two new terms).

Every function takes arrays shaped ``[K, T+1, ...]`` (ego boxes from
:func:`~flowdrive_planner.scoring.states.ego_box_coords`, states in
:class:`~flowdrive_planner.state_index.StateIndex` order) and returns per-candidate values ``[K]``.
Collisions and TTC live in :mod:`flowdrive_planner.scoring.collisions`, comfort in
:mod:`flowdrive_planner.scoring.comfort`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from flowdrive_planner.scoring.context import DrivableArea, RedLights
from flowdrive_planner.scoring.states import BoxPoint, speeds
from flowdrive_planner.state_index import StateIndex

__all__ = [
    "EgoArea",
    "EgoAreas",
    "drivable_area_compliance",
    "driving_direction_compliance",
    "ego_areas",
    "normalized_progress",
    "points_in_polygons",
    "progress_along",
    "rear_axle_in_polygons",
    "red_light_compliance",
    "speed_limit_compliance",
]


class EgoArea(IntEnum):
    """Channels of :attr:`EgoAreas.flags`."""

    MULTIPLE_LANES = 0
    NON_DRIVABLE_AREA = 1
    ONCOMING_TRAFFIC = 2  # the box centre is on no route lane (off route, not only against traffic)


@dataclass(frozen=True, eq=False)
class EgoAreas:
    """Where each ego box is.

    Attributes:
        flags: ``[K, T+1, 3]`` booleans, channels :class:`EgoArea`.
        center_limit_mps: ``[K, T+1]`` highest speed limit [m/s] among the drivable polygons containing the box
            centre; NaN where none has one.
    """

    flags: np.ndarray
    center_limit_mps: np.ndarray


def points_in_polygons(points: np.ndarray, polygons: Sequence[Polygon]) -> np.ndarray:
    """``[N, len(polygons)]`` True where a point ``[N, 2]`` lies strictly inside a polygon (boundary = outside)."""
    inside = np.zeros((points.shape[0], len(polygons)), dtype=bool)
    x, y = points[:, 0], points[:, 1]
    for index, polygon in enumerate(polygons):
        x_min, y_min, x_max, y_max = polygon.bounds
        near = np.flatnonzero((x >= x_min) & (x <= x_max) & (y >= y_min) & (y <= y_max))
        if near.size:
            inside[near, index] = shapely.contains_xy(polygon, x[near], y[near])
    return inside


def ego_areas(coords: np.ndarray, drivable: DrivableArea) -> EgoAreas:
    """Ego-area flags of boxes ``coords`` ``[K, T+1, 5, 2]`` against the drivable area.

    Several lanes: corners in more than one polygon and no polygon holding all four. Non-drivable: a corner in
    no polygon (nor in a ``drivable.surface`` polygon). Oncoming traffic: the centre in no on-route polygon.
    """
    shape = coords.shape[:2]
    inside = points_in_polygons(coords.reshape(-1, 2), drivable.polygons).reshape((*shape, 5, len(drivable)))
    corners_in = inside[:, :, :4]  # [K, T+1, 4, D]
    center_in = inside[:, :, BoxPoint.CENTER]  # [K, T+1, D]
    corners_per_polygon = corners_in.sum(axis=2)  # [K, T+1, D]
    flags = np.zeros((*shape, len(EgoArea)), dtype=bool)
    flags[..., EgoArea.MULTIPLE_LANES] = ((corners_per_polygon > 0).sum(axis=-1) > 1) & np.all(
        corners_per_polygon != 4, axis=-1
    )
    corner_on_road = corners_in.any(axis=-1)  # [K, T+1, 4]
    if drivable.surface:
        on_surface = points_in_polygons(coords[:, :, :4].reshape(-1, 2), drivable.surface).any(axis=-1)
        corner_on_road |= on_surface.reshape(*shape, 4)
    flags[..., EgoArea.NON_DRIVABLE_AREA] = corner_on_road.sum(axis=-1) < 4
    flags[..., EgoArea.ONCOMING_TRAFFIC] = ~center_in[..., drivable.on_route].any(axis=-1)
    limits = np.where(np.isnan(drivable.limits_mps), -np.inf, drivable.limits_mps)
    best = np.where(center_in, limits, -np.inf).max(axis=-1, initial=-np.inf)
    return EgoAreas(flags, np.where(np.isfinite(best), best, np.nan))


def drivable_area_compliance(flags: np.ndarray) -> np.ndarray:
    """``[K]`` 1 if no box of ``flags`` ``[K, T+1, 3]`` ever leaves the drivable area, else 0."""
    return np.where(flags[..., EgoArea.NON_DRIVABLE_AREA].any(axis=-1), 0.0, 1.0)


def driving_direction_compliance(
    coords: np.ndarray, flags: np.ndarray, compliance_m: float = 2.0, violation_m: float = 6.0
) -> np.ndarray:
    """``[K]`` 1 / 0.5 / 0 from the longest stretch [m] the box centre travels off the route lanes.

    The stretch is the distance travelled by the centre over consecutive steps flagged ONCOMING_TRAFFIC; below
    ``compliance_m`` scores 1, below ``violation_m`` 0.5, otherwise 0.
    """
    centers = coords[:, :, BoxPoint.CENTER]
    num_candidates, num_steps = centers.shape[:2]
    step_length = np.zeros((num_candidates, num_steps))
    step_length[:, 1:] = np.sqrt(((centers[:, 1:] - centers[:, :-1]) ** 2.0).sum(axis=-1))
    off_route = flags[..., EgoArea.ONCOMING_TRAFFIC]
    step_length[~off_route] = 0.0
    segment = np.zeros((num_candidates, num_steps), dtype=np.int64)
    segment[:, 1:] = np.cumsum(off_route[:, 1:] != off_route[:, :-1], axis=1)
    key = (np.arange(num_candidates)[:, None] * num_steps + segment).reshape(-1)
    totals = np.bincount(key, weights=step_length.reshape(-1), minlength=num_candidates * num_steps)
    longest = totals.reshape(num_candidates, num_steps).max(axis=1)
    return np.where(longest < compliance_m, 1.0, np.where(longest < violation_m, 0.5, 0.0))


def progress_along(coords: np.ndarray, centerline: LineString) -> np.ndarray:
    """``[K]`` raw progress [m]: projection of the last box centre on the centreline minus the first, >= 0."""
    start = shapely.line_locate_point(centerline, shapely.points(coords[:, 0, BoxPoint.CENTER]))
    end = shapely.line_locate_point(centerline, shapely.points(coords[:, -1, BoxPoint.CENTER]))
    return np.clip(end - start, 0.0, None)


def normalized_progress(raw: np.ndarray, multiplier: np.ndarray, min_progress_m: float = 0.1) -> np.ndarray:
    """``[K]`` ego progress: ``raw * multiplier`` over its maximum.

    When the best masked progress is at most ``min_progress_m`` [m] every candidate gets 1, except those with a
    zero multiplier (0).
    """
    masked = raw * multiplier
    best = float(np.max(masked)) if masked.size else 0.0
    if best > min_progress_m:
        return masked / best
    return np.where(multiplier == 0.0, 0.0, 1.0)


def speed_limit_compliance(states: np.ndarray, limits_mps: np.ndarray, max_overspeed_mps: float = 2.23) -> np.ndarray:
    """``[K]`` speed-limit score: ``max(0, 1 - mean overspeed / max_overspeed_mps)``.

    The overspeed at a step is how far the speed exceeds ``limits_mps`` ``[K, T+1]`` [m/s] (0 where the limit
    is NaN); ``max_overspeed_mps`` is nuPlan's 2.23 m/s normaliser, so 2.23 m/s over the limit all the way
    scores 0.
    """
    overspeed = np.where(np.isnan(limits_mps), 0.0, np.maximum(speeds(states) - np.nan_to_num(limits_mps), 0.0))
    return np.clip(1.0 - overspeed.mean(axis=1) / max_overspeed_mps, 0.0, 1.0)


def red_light_compliance(coords: np.ndarray, red_lights: RedLights) -> np.ndarray:
    """``[K]`` 0 if the front-bumper midpoint enters a red connector it was not inside at step 0, else 1.

    A candidate already inside a red connector now (it entered before the light turned) is not penalised for
    that connector.
    """
    num_candidates, num_steps = coords.shape[:2]
    if not len(red_lights):
        return np.ones(num_candidates)
    bumper = 0.5 * (coords[:, :, BoxPoint.FRONT_LEFT] + coords[:, :, BoxPoint.FRONT_RIGHT])
    inside = points_in_polygons(bumper.reshape(-1, 2), red_lights.polygons).reshape(num_candidates, num_steps, -1)
    entered = inside[:, 1:] & ~inside[:, :1]
    return np.where(entered.any(axis=(1, 2)), 0.0, 1.0)


def rear_axle_in_polygons(states: np.ndarray, polygons: Sequence[Polygon]) -> np.ndarray:
    """``[K, T+1]`` True where the rear axle lies strictly inside any of ``polygons`` (e.g. intersections)."""
    shape = states.shape[:2]
    if not len(polygons):
        return np.zeros(shape, dtype=bool)
    points = states[..., [StateIndex.X, StateIndex.Y]].reshape(-1, 2)
    return np.asarray(points_in_polygons(points, polygons).any(axis=1)).reshape(shape)
