"""A reference path sampled at a uniform arc-length step: interpolation, Frenet conversion and projection.

Used for lane sequences (the routes of the ego and of every simulated vehicle). Arc length ``s`` [m] starts at 0 at
the first point; beyond either end the path continues as a straight line along the end heading, so every ``s`` has
a pose. Lateral offsets ``d`` [m] are positive to the left of the driving direction.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Tuple

import numpy as np

from flowdrive_planner.geometry import polyline_lengths, wrap_angle
from flowdrive_planner.validation import check_array

__all__ = ["ReferencePath", "smooth_polyline"]


def smooth_polyline(points: np.ndarray, passes: int = 2) -> np.ndarray:
    """Light [1, 2, 1] smoothing of the interior points of ``points`` ``[P, 2]`` (end points kept)."""
    smoothed = np.array(points, dtype=np.float64)
    for _ in range(passes):
        if smoothed.shape[0] < 3:
            break
        smoothed[1:-1] = 0.25 * smoothed[:-2] + 0.5 * smoothed[1:-1] + 0.25 * smoothed[2:]
    return smoothed


@dataclass(frozen=True, eq=False)
class ReferencePath:
    """A polyline resampled every ``spacing`` [m].

    Attributes:
        xy: ``[N, 2]`` points [m], ``N >= 2``.
        spacing: arc-length step between points [m].
        heading: ``[N]`` tangent heading [rad] (central differences).
        curvature: ``[N]`` signed curvature [1/m] (left turn positive).
    """

    xy: np.ndarray
    spacing: float
    heading: np.ndarray = field(init=False, repr=False)
    curvature: np.ndarray = field(init=False, repr=False)
    _unwrapped: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        xy = check_array("ReferencePath.xy", self.xy, (None, 2))
        if xy.shape[0] < 2:
            raise ValueError(f"ReferencePath.xy: expected shape [N >= 2, 2], got {list(xy.shape)}")
        if not self.spacing > 0:
            raise ValueError(f"ReferencePath.spacing: expected > 0, got {self.spacing}")
        object.__setattr__(self, "xy", xy)
        tangent = np.gradient(xy, axis=0)
        unwrapped = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
        object.__setattr__(self, "_unwrapped", unwrapped)
        object.__setattr__(self, "heading", wrap_angle(unwrapped))
        curvature = np.gradient(unwrapped) / self.spacing if xy.shape[0] > 2 else np.zeros(xy.shape[0])
        object.__setattr__(self, "curvature", curvature)

    @classmethod
    def from_polyline(cls, points: np.ndarray, spacing: float = 0.5) -> ReferencePath:
        """Resample ``points`` ``[P >= 2, 2]`` (duplicate vertices allowed) every ``spacing`` [m]."""
        points = check_array("ReferencePath.points", points, (None, 2))
        cumulative = polyline_lengths(points)
        keep = np.concatenate([[True], np.diff(cumulative) > 1e-9])
        points, cumulative = points[keep], cumulative[keep]
        if points.shape[0] < 2:
            raise ValueError("ReferencePath.points: expected a polyline of positive length, got a single point")
        count = max(int(np.ceil(cumulative[-1] / spacing)) + 1, 2)
        targets = np.linspace(0.0, cumulative[-1], count)
        xy = np.stack([np.interp(targets, cumulative, points[:, 0]), np.interp(targets, cumulative, points[:, 1])], -1)
        return cls(xy, float(cumulative[-1] / (count - 1)))

    # ------------------------------------------------------------------------------------------------------------
    @property
    def length(self) -> float:
        """Total arc length [m]."""
        return float(self.spacing * (self.xy.shape[0] - 1))

    @property
    def num_points(self) -> int:
        """``N``."""
        return int(self.xy.shape[0])

    def _locate(self, s: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Segment index, fraction in it and the arc length beyond the ends (negative before, positive after)."""
        position = np.asarray(s, dtype=np.float64) / self.spacing
        last = self.xy.shape[0] - 1
        index = np.minimum(np.maximum(np.floor(position), 0), last - 1).astype(np.int64)
        fraction = np.minimum(np.maximum(position - index, 0.0), 1.0)
        beyond = np.where(position < 0, position, np.where(position > last, position - last, 0.0)) * self.spacing
        return index, fraction, beyond

    def sample(self, s: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points ``[..., 2]``, headings ``[...]`` [rad] and curvatures ``[...]`` [1/m] at ``s`` in one pass
        (straight extension beyond the ends: end heading, zero curvature)."""
        index, fraction, beyond = self._locate(s)
        start, end = self.xy[index], self.xy[index + 1]
        unwrapped = self._unwrapped[index] + (self._unwrapped[index + 1] - self._unwrapped[index]) * fraction
        point = start + (end - start) * fraction[..., None]
        point = point + beyond[..., None] * np.stack([np.cos(unwrapped), np.sin(unwrapped)], -1)
        kappa = self.curvature[index] + (self.curvature[index + 1] - self.curvature[index]) * fraction
        return point, wrap_angle(unwrapped), np.where(beyond == 0.0, kappa, 0.0)

    def position(self, s: np.ndarray) -> np.ndarray:
        """Points ``[..., 2]`` at arc lengths ``s`` ``[...]`` (straight extension beyond the ends)."""
        return self.sample(s)[0]

    def heading_at(self, s: np.ndarray) -> np.ndarray:
        """Tangent headings ``[...]`` [rad] at ``s`` (end headings beyond the ends)."""
        return self.sample(s)[1]

    def curvature_at(self, s: np.ndarray) -> np.ndarray:
        """Curvature ``[...]`` [1/m] at ``s`` (0 beyond the ends)."""
        return self.sample(s)[2]

    def frenet_to_global(self, s: np.ndarray, d: np.ndarray, d_prime: np.ndarray | float = 0.0) -> np.ndarray:
        """Poses ``[..., 3]`` at arc length ``s`` and lateral offset ``d`` [m] (left positive).

        ``d_prime`` = dd/ds sets the heading relative to the tangent: ``atan(d' / (1 - kappa d))``.
        """
        s = np.asarray(s, dtype=np.float64)
        d = np.broadcast_to(np.asarray(d, dtype=np.float64), s.shape)
        point, heading, kappa = self.sample(s)
        normal = np.stack([-np.sin(heading), np.cos(heading)], -1)
        point = point + d[..., None] * normal
        scale = np.maximum(1.0 - kappa * d, 0.1)
        relative = np.arctan2(np.asarray(d_prime, dtype=np.float64), scale)
        return np.concatenate([point, wrap_angle(heading + relative)[..., None]], -1)

    def project(
        self, points: np.ndarray, s_min: float = -np.inf, s_max: float = np.inf
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Arc length ``s`` and signed lateral offset ``d`` ``[M]`` of points ``[M, 2]`` (nearest segment).

        Only segments between ``s_min`` and ``s_max`` [m] are searched; points beyond the ends of the path get an
        ``s`` outside ``[0, length]`` from the straight extensions.
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        last = self.xy.shape[0] - 1
        first_segment = int(np.clip(np.floor(max(s_min, 0.0) / self.spacing), 0, last - 1))
        end_segment = int(np.clip(np.ceil(min(s_max, self.length) / self.spacing), first_segment + 1, last))
        start = self.xy[first_segment:end_segment]
        delta = self.xy[first_segment + 1 : end_segment + 1] - start
        relative = points[:, None, :] - start[None]
        squared = np.maximum(np.einsum("sd,sd->s", delta, delta), 1e-12)
        raw = np.einsum("msd,sd->ms", relative, delta) / squared[None]
        fraction = np.clip(raw, 0.0, 1.0)
        offset = relative - fraction[..., None] * delta[None]
        nearest = np.argmin(np.einsum("msd,msd->ms", offset, offset), axis=1)
        rows = np.arange(points.shape[0])
        segment = nearest + first_segment
        t = raw[rows, nearest]
        # Extend beyond the first / last segment of the whole path.
        t = np.where((segment == 0) & (t < 0), t, np.where((segment == last - 1) & (t > 1), t, np.clip(t, 0, 1)))
        s = (segment + t) * self.spacing
        seg_delta = delta[nearest]
        cross = seg_delta[:, 0] * relative[rows, nearest, 1] - seg_delta[:, 1] * relative[rows, nearest, 0]
        d = cross / np.sqrt(squared[nearest])
        return s, d
