"""Route-following copies: a sampled candidate's speed profile driven along the route centreline.

The network decides how far to go and when; where it goes is also its decision, and in turns the shipped network
can over- or under-steer so far that every one of its candidates leaves the road (docs/results.md, "Failure
causes"). With ``CoreConfig.route_copies.num_copies = N > 0`` the core adds N candidates that keep a sampled
candidate's distance travelled at every pose but follow the route centreline, so the scorer can pick the learned
speed profile on the rule-based path when no sampled path is admissible. The copies join the scored set after the
sampled candidates (the scorer takes the first maximum, so a sampled candidate wins a tie).

Which candidates are copied: the N spread evenly over the rank of their distance at the last pose (the slowest,
the fastest and the ones in between), so the copies span the sampled speed profiles.

The path of a copy, for a candidate that travels ``s_k`` [m] up to pose k (``s_k`` sums the segment lengths from
ego, pose 0 = ego at the origin): with ``a0`` ego's arc length on the centreline ``C``, ``n`` its left normal, ``d0``
ego's signed lateral offset [m] (positive left) and ``e0`` its heading error [rad] (clipped to
``max_heading_error_rad``), pose k is ``C(a0 + s_k) + d(s_k) n(a0 + s_k)`` with heading
``heading_C(a0 + s_k) + atan(d'(s_k))``, where ``d`` is the cubic Hermite from ``d(0) = d0, d'(0) = tan(e0)`` to
``d(L) = 0, d'(L) = 0`` and ``d = 0`` beyond ``L = max(min_blend_m, speed * blend_time_s)``.

No copies are made without a route or when ego is more than ``max_offset_m`` from it (a copy would then start with
a jump the tracker cannot follow).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.geometry import global_to_local_poses, wrap_angle
from flowdrive_planner.planning.proposal_path import ProposalPath
from flowdrive_planner.validation import check_array, check_fields, check_int, check_positive

__all__ = ["RouteCopyConfig", "copied_indices", "route_copies"]


@dataclass(frozen=True)
class RouteCopyConfig:
    """Route-following copies (one YAML node; units in the comments)."""

    num_copies: int = 0  # candidates copied onto the route centreline (0: off)
    blend_time_s: float = 2.0  # [s] ego's offset and heading error vanish over the distance driven in this time ...
    min_blend_m: float = 5.0  # [m] ... or over this distance, whichever is longer
    max_offset_m: float = 3.0  # [m] ego farther from the centreline: no copies
    max_heading_error_rad: float = 0.5  # [rad] larger heading errors are clipped for the start of the blend

    def __post_init__(self) -> None:
        check_types(self)
        check_int("RouteCopyConfig.num_copies", self.num_copies, minimum=0)
        positive = [item.name for item in dataclasses.fields(self) if item.name != "num_copies"]
        check_fields(self, check_positive, positive)

    @property
    def enabled(self) -> bool:
        """Whether copies are made."""
        return self.num_copies > 0


def _travelled(candidates: np.ndarray) -> np.ndarray:
    """``[K, T]`` distance [m] from ego (the origin) up to each pose of ego-frame ``candidates [K, T, 3]``."""
    xy = np.concatenate([np.zeros((candidates.shape[0], 1, 2)), candidates[..., :2]], axis=1)
    return np.cumsum(np.linalg.norm(np.diff(xy, axis=1), axis=-1), axis=1)


def copied_indices(candidates: np.ndarray, num_copies: int) -> np.ndarray:
    """Indices ``[min(N, K)]`` of the candidates ``[K, T, 3]`` to copy: spread evenly over the rank of the
    distance at the last pose (slowest first; ties in index order)."""
    count = min(int(num_copies), candidates.shape[0])
    if count <= 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(_travelled(candidates)[:, -1], kind="stable")
    ranks = np.round(np.linspace(0, len(order) - 1, count)).astype(np.int64)
    return np.asarray(order[ranks], dtype=np.int64)


def _hermite_offset(distance: np.ndarray, offset: float, slope: float, length: float) -> Tuple[np.ndarray, np.ndarray]:
    """``(d [N], d' [N])`` of the cubic from ``(offset, slope)`` at 0 to ``(0, 0)`` at ``length``; 0 beyond."""
    u = np.clip(distance / length, 0.0, 1.0)
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    dh00, dh10 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1
    value = offset * h00 + slope * length * h10
    derivative = (offset * dh00 + slope * length * dh10) / length
    return value, np.where(distance < length, derivative, 0.0)


def route_copies(
    candidates: np.ndarray,
    centerline: Optional[np.ndarray],
    ego_pose: np.ndarray,
    speed_mps: float,
    config: RouteCopyConfig,
) -> np.ndarray:
    """Route-following copies (module docstring) of ego-frame ``candidates [K, T, 3]`` (x [m], y [m], heading
    [rad]; pose 0 is the first future pose), along ``centerline [P, 2]`` (global, driving order) from ``ego_pose
    [3]`` (global rear axle) at ``speed_mps`` -> ego-frame copies ``[N, T, 3]`` (``N = 0`` when off, without a
    usable centreline or when ego is too far from it)."""
    candidates = check_array("candidates", candidates, (None, None, 3))
    empty = np.zeros((0, *candidates.shape[1:]))
    if not config.enabled or centerline is None:
        return empty
    try:
        path = ProposalPath.from_points(np.asarray(centerline, dtype=np.float64))
    except ValueError:  # fewer than two distinct points
        return empty
    ego_pose = np.asarray(ego_pose, dtype=np.float64)
    start = float(path.project(ego_pose[None, :2])[0])
    anchor = path.interpolate(np.array([start]))[0]
    normal = np.array([-math.sin(anchor[2]), math.cos(anchor[2])])
    offset = float(np.dot(ego_pose[:2] - anchor[:2], normal))
    if abs(offset) > config.max_offset_m:
        return empty
    limit = config.max_heading_error_rad
    error = float(np.clip(wrap_angle(ego_pose[2] - anchor[2]), -limit, limit))
    length = max(config.min_blend_m, max(float(speed_mps), 0.0) * config.blend_time_s)
    chosen = copied_indices(candidates, config.num_copies)
    distance = _travelled(candidates[chosen])  # [N, T]
    base = path.interpolate(start + distance)  # [N, T, 3] on the centreline
    lateral, slope = _hermite_offset(distance, offset, math.tan(error), length)
    normals = np.stack([-np.sin(base[..., 2]), np.cos(base[..., 2])], axis=-1)
    xy = base[..., :2] + lateral[..., None] * normals
    heading = wrap_angle(base[..., 2] + np.arctan(slope))
    poses = np.concatenate([xy, heading[..., None]], axis=-1)
    return global_to_local_poses(poses, ego_pose)
