"""A reference path for rule-based proposals: arc length, pose interpolation, projection, lateral offsets.

The path is a polyline of ``P`` vertices with a heading at each vertex (the direction of the chord through its
neighbours, one-sided at the ends). Poses at arc length ``s`` interpolate x, y and the unwrapped heading linearly
between vertices, with ``s`` clipped to ``[0, length]`` (PDM's ``PDMPath``). A lateral offset shifts every vertex
along its left normal (positive = left) and keeps its heading; the shifted path has its own arc length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.ops import substring

from flowdrive_planner.geometry import wrap_angle
from flowdrive_planner.validation import check_array, set_field

__all__ = ["ProposalPath"]

_DUPLICATE_M = 1e-6  # [m] consecutive vertices closer than this are merged (lane joins repeat a point)


def _vertex_headings(points: np.ndarray) -> np.ndarray:
    """Unwrapped headings ``[P]`` [rad]: chord through the neighbours, one-sided at the ends."""
    ahead = np.concatenate([points[1:], points[-1:]])
    behind = np.concatenate([points[:1], points[:-1]])
    chord = ahead - behind
    return np.unwrap(np.arctan2(chord[:, 1], chord[:, 0]))


@dataclass(frozen=True, eq=False)
class ProposalPath:
    """A path of ``P >= 2`` distinct vertices (build with :meth:`from_points`).

    Attributes:
        points: ``[P, 2]`` vertices [m], global, in driving order.
        headings: ``[P]`` unwrapped vertex headings [rad].
        arc: ``[P]`` cumulative arc length [m] (``arc[0] = 0``).
    """

    points: np.ndarray
    headings: np.ndarray
    arc: np.ndarray

    def __post_init__(self) -> None:
        points = check_array("ProposalPath.points", self.points, (None, 2))
        if points.shape[0] < 2:
            raise ValueError(f"ProposalPath.points: expected shape [P >= 2, 2], got {list(points.shape)}")
        set_field(self, "points", points)
        set_field(self, "headings", check_array("ProposalPath.headings", self.headings, (points.shape[0],)))
        arc = check_array("ProposalPath.arc", self.arc, (points.shape[0],))
        if not np.all(np.diff(arc) > 0):
            raise ValueError("ProposalPath.arc: expected strictly increasing arc lengths")
        set_field(self, "arc", arc)
        line = LineString(points)
        shapely.prepare(line)
        set_field(self, "_line", line)

    @classmethod
    def from_points(cls, points: np.ndarray) -> ProposalPath:
        """The path through ``points`` ``[P, 2]`` (consecutive duplicates merged; >= 2 distinct points needed)."""
        points = check_array("points", points, (None, 2))
        keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=-1) > _DUPLICATE_M])
        points = points[keep]
        if points.shape[0] < 2:
            raise ValueError("ProposalPath.from_points: expected at least 2 distinct points")
        return cls._build(points, _vertex_headings(points))

    @classmethod
    def _build(cls, points: np.ndarray, headings: np.ndarray) -> ProposalPath:
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=-1))])
        return cls(points, headings, arc)

    @property
    def length(self) -> float:
        """Arc length [m]."""
        return float(self.arc[-1])

    @property
    def linestring(self) -> LineString:
        """The polyline as a (prepared) shapely LineString."""
        line: LineString = self.__dict__["_line"]
        return line

    def project(self, points: np.ndarray) -> np.ndarray:
        """Arc length ``[N]`` [m] of the path point closest to each of ``points`` ``[N, 2]``."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return np.asarray(shapely.line_locate_point(self.linestring, shapely.points(points)), dtype=np.float64)

    def interpolate(self, distances: np.ndarray) -> np.ndarray:
        """Poses ``[..., 3]`` (x [m], y [m], heading [rad], wrapped) at arc lengths ``distances`` ``[...]`` [m],
        clipped to ``[0, length]``."""
        distances = np.clip(np.asarray(distances, dtype=np.float64), 0.0, self.length)
        x = np.interp(distances, self.arc, self.points[:, 0])
        y = np.interp(distances, self.arc, self.points[:, 1])
        heading = np.interp(distances, self.arc, self.headings)
        return np.stack([x, y, wrap_angle(heading)], axis=-1)

    def offset(self, lateral_m: float) -> ProposalPath:
        """The path shifted by ``lateral_m`` [m] along each vertex's left normal (headings kept)."""
        if lateral_m == 0.0:
            return self
        normal = np.stack([np.cos(self.headings + np.pi / 2.0), np.sin(self.headings + np.pi / 2.0)], axis=-1)
        points = self.points + lateral_m * normal
        keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=-1) > _DUPLICATE_M])
        return self._build(points[keep], self.headings[keep])

    def corridor(self, start_m: float, end_m: float, half_width_m: float) -> Polygon:
        """The stretch ``[start_m, end_m]`` of the path buffered by ``half_width_m`` [m] with square caps."""
        start = float(np.clip(start_m, 0.0, self.length))
        end = float(np.clip(end_m, start, self.length))
        if end - start < _DUPLICATE_M:  # at the end of the path: a square around the last point
            end = self.length
            start = max(0.0, end - _DUPLICATE_M * 10)
        stretch = substring(self.linestring, start, end)
        corridor = stretch.buffer(half_width_m, cap_style="square")
        shapely.prepare(corridor)
        return corridor
