"""Braking trajectories: the safe fallback plan and the emergency brake, along a path (route or lane) or straight.

A brake plan decelerates at a constant rate from the current speed and then stands still::

    s(t) = v0 t - a t^2 / 2   for t < v0 / a,     s(t) = v0^2 / (2 a)   afterwards

It follows a reference path (the route centreline or the current lane's baseline) at ego's current lateral offset
from it, when ego is close to and aligned with the path; otherwise it brakes straight along the current heading.
Near the start the heading blends from ego's heading into the path tangent. Everything is pure numpy and checked,
so the fallback itself cannot fail on a valid ego pose.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.geometry import wrap_angle
from flowdrive_planner.validation import check_fields, check_positive

__all__ = [
    "FallbackConfig",
    "brake_along_path",
    "brake_plan",
    "braking_distance",
    "project_on_path",
]


@dataclass(frozen=True)
class FallbackConfig:
    """Brake-plan settings (one YAML node; units in the comments)."""

    deceleration_mps2: float = 3.0  # [m/s^2] fallback plan (firm but comfortable; nuPlan's comfort bound is 4.05)
    emergency_deceleration_mps2: float = 4.0  # [m/s^2] emergency brake (PDM brakes at up to 4.05)
    max_path_offset_m: float = 3.0  # [m] farther from the path: brake straight ahead
    max_path_heading_error_rad: float = 0.5  # [rad] more misaligned with the path: brake straight ahead
    heading_blend_m: float = 5.0  # [m] arc length over which the heading blends into the path tangent

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_positive, [item.name for item in dataclasses.fields(self)])


def braking_distance(speed_mps: float, deceleration_mps2: float, times_s: np.ndarray) -> np.ndarray:
    """Distance travelled ``[N]`` [m] at ``times_s [N]`` braking from ``speed_mps`` at ``deceleration_mps2``."""
    speed = max(float(speed_mps), 0.0)
    if not deceleration_mps2 > 0:
        raise ValueError(f"deceleration_mps2: expected > 0, got {deceleration_mps2}")
    stop = speed / deceleration_mps2
    times = np.minimum(np.asarray(times_s, dtype=np.float64), stop)
    return speed * times - 0.5 * deceleration_mps2 * times**2


def _clean_path(path: np.ndarray) -> np.ndarray:
    """The path ``[P, 2]`` without consecutive duplicate points."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=-1) > 1e-9])
    return path[keep]


def project_on_path(path: np.ndarray, point: np.ndarray) -> Tuple[float, float, float]:
    """``(arc length [m], signed lateral offset [m], tangent heading [rad])`` of ``point [2]`` on ``path [P, 2]``.

    The offset is positive to the left of the path. ``path`` needs two distinct points.
    """
    start, segment = path[:-1], np.diff(path, axis=0)
    length2 = np.einsum("ij,ij->i", segment, segment)
    ratio = np.clip(np.einsum("ij,ij->i", point - start, segment) / length2, 0.0, 1.0)
    nearest = start + ratio[:, None] * segment
    index = int(np.argmin(np.linalg.norm(nearest - point, axis=-1)))
    lengths = np.sqrt(length2)
    arc = float(np.sum(lengths[:index]) + ratio[index] * lengths[index])
    tangent = segment[index] / lengths[index]
    relative = point - nearest[index]
    offset = float(tangent[0] * relative[1] - tangent[1] * relative[0])
    return arc, offset, float(math.atan2(tangent[1], tangent[0]))


def _along_path(path: np.ndarray, arcs: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Points ``[N, 2]`` and tangent headings ``[N]`` at arc lengths ``arcs [N]``; linear beyond both ends."""
    segment = np.diff(path, axis=0)
    lengths = np.linalg.norm(segment, axis=-1)
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    index = np.clip(np.searchsorted(cumulative, arcs, side="right") - 1, 0, len(segment) - 1)
    ratio = (arcs - cumulative[index]) / lengths[index]
    points = path[index] + ratio[:, None] * segment[index]
    headings = np.arctan2(segment[index, 1], segment[index, 0])
    return points, headings


def brake_along_path(
    ego_pose: np.ndarray,
    speed_mps: float,
    times_s: np.ndarray,
    deceleration_mps2: float,
    path: Optional[np.ndarray] = None,
    config: FallbackConfig = FallbackConfig(),
) -> Tuple[np.ndarray, bool]:
    """A brake plan: global rear-axle poses ``[N, 3]`` at ``times_s [N]`` (``times_s[0] = 0`` gives the ego pose).

    Args:
        ego_pose: current rear-axle pose ``(x, y, heading)`` [m, m, rad], global.
        speed_mps: current speed [m/s] (negative values are treated as 0).
        times_s: plan times [s] from now.
        deceleration_mps2: braking rate [m/s^2] (> 0).
        path: reference path ``[P, 2]`` (global, driving direction), or None to brake straight ahead.
        config: path-acceptance and heading-blend settings.

    Returns:
        The poses, and whether they follow ``path`` (False: straight ahead).
    """
    ego_pose = np.asarray(ego_pose, dtype=np.float64)
    if ego_pose.shape != (3,) or not np.all(np.isfinite(ego_pose)):
        raise ValueError(f"ego_pose: expected a finite (x, y, heading), got {ego_pose.tolist()}")
    if not math.isfinite(float(speed_mps)):
        raise ValueError(f"speed_mps: expected a finite speed, got {speed_mps}")
    distances = braking_distance(speed_mps, deceleration_mps2, times_s)
    heading = float(ego_pose[2])
    straight = np.stack(
        [
            ego_pose[0] + distances * math.cos(heading),
            ego_pose[1] + distances * math.sin(heading),
            np.full_like(distances, heading),
        ],
        axis=-1,
    )
    if path is None:
        return straight, False
    path = np.asarray(path, dtype=np.float64)
    if path.ndim != 2 or path.shape[-1] != 2 or not np.all(np.isfinite(path)):
        return straight, False
    path = _clean_path(path)
    if len(path) < 2:
        return straight, False
    arc, offset, tangent = project_on_path(path, ego_pose[:2])
    error = float(wrap_angle(heading - tangent))
    if abs(offset) > config.max_path_offset_m or abs(error) > config.max_path_heading_error_rad:
        return straight, False
    points, tangents = _along_path(path, arc + distances)
    start, _ = _along_path(path, np.array([arc]))
    normals = np.stack([-np.sin(tangents), np.cos(tangents)], axis=-1)
    # Offset along the path; the residual at the start (projection at a vertex) keeps row 0 exactly at ego.
    residual = ego_pose[:2] - (start[0] + offset * np.array([-math.sin(tangent), math.cos(tangent)]))
    xy = points + offset * normals + residual
    blend = np.clip(1.0 - distances / config.heading_blend_m, 0.0, 1.0)
    headings = wrap_angle(tangents + blend * error)
    poses = np.concatenate([xy, headings[:, None]], axis=-1)
    stopped = distances <= 0.0
    poses[stopped] = ego_pose
    return poses, True


def brake_plan(
    config: FallbackConfig,
    times_s: np.ndarray,
    ego_pose: np.ndarray,
    speed_mps: float,
    path: Optional[np.ndarray] = None,
    emergency: bool = False,
) -> np.ndarray:
    """The brake plan of a planning step, the one way every planner builds it: global rear-axle poses ``[N, 3]`` at
    ``times_s [N]`` braking at ``config.deceleration_mps2`` (``emergency``: ``config.emergency_deceleration_mps2``)
    along ``path`` ``[P, 2]`` when it is usable, else straight ahead (:func:`brake_along_path`).

    Raises:
        ValueError: a non-finite ``ego_pose`` or ``speed_mps``.
    """
    deceleration = config.emergency_deceleration_mps2 if emergency else config.deceleration_mps2
    poses, _ = brake_along_path(ego_pose, speed_mps, times_s, deceleration, path, config)
    return poses
