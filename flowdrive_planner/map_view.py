"""The static map of a scene: lanes and lane connectors, drivable area, STRtree radius queries (global frame).

Like the scene objects, a :class:`Lane` owns read-only copies of its polylines and refuses what the planner could
not use (positions beyond ``MAX_COORDINATE_M``, a speed limit above ``MAX_SPEED_MPS``, an area that collapses to a
point or a line); a :class:`MapView` is built once per map (per scenario), so nothing is copied per planning step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon

from flowdrive_planner.geometry import resample_polyline
from flowdrive_planner.validation import (
    MAX_COORDINATE_M,
    MAX_SPEED_MPS,
    check_ids,
    check_magnitude,
    owned_array,
    read_only,
    set_field,
)

__all__ = ["Lane", "MapView"]


@dataclass(frozen=True, eq=False)
class Lane:
    """A lane or lane connector of the map.

    Attributes:
        id: unique map id.
        centerline: ``[P, 2]`` baseline path [m], in driving direction, ``P >= 2``.
        left_boundary: ``[Pl, 2]`` left boundary polyline [m].
        right_boundary: ``[Pr, 2]`` right boundary polyline [m].
        roadblock_id: id of the roadblock (or roadblock connector) holding the lane.
        speed_limit_mps: speed limit [m/s], or None where the map has none.
        successors: ids of the lanes this one leads into.
        predecessors: ids of the lanes leading into this one.
        is_connector: True for a lane connector (inside an intersection).
        polygon: lane area; built from the two boundaries when not given (a self-intersecting ring is repaired,
            then replaced by its convex hull). A lane whose area is empty or zero (boundaries collapsing to a point
            or a line) is refused with ``ValueError``: the drivable area needs polygons.
    """

    id: str
    centerline: np.ndarray
    left_boundary: np.ndarray
    right_boundary: np.ndarray
    roadblock_id: str
    speed_limit_mps: Optional[float] = None
    successors: Tuple[str, ...] = ()
    predecessors: Tuple[str, ...] = ()
    is_connector: bool = False
    polygon: Optional[Polygon] = None

    def __post_init__(self) -> None:
        name = f"Lane[{self.id}]"
        set_field(self, "id", str(self.id))
        set_field(self, "roadblock_id", str(self.roadblock_id))
        for attribute in ("centerline", "left_boundary", "right_boundary"):
            points = owned_array(f"{name}.{attribute}", getattr(self, attribute), (None, 2))
            if points.shape[0] < 2:
                raise ValueError(f"{name}.{attribute}: expected shape [P >= 2, 2], got {list(points.shape)}")
            check_magnitude(f"{name}.{attribute}", points, MAX_COORDINATE_M, "MAX_COORDINATE_M", "m", "|x|, |y|")
            set_field(self, attribute, points)
        if self.speed_limit_mps is not None:
            try:
                limit = float(self.speed_limit_mps)
            except (TypeError, ValueError):
                raise ValueError(
                    f"{name}.speed_limit_mps: expected a number or None, got {self.speed_limit_mps!r}"
                ) from None
            if not (np.isfinite(limit) and 0 <= limit <= MAX_SPEED_MPS):
                raise ValueError(
                    f"{name}.speed_limit_mps: expected a finite value in [0, MAX_SPEED_MPS = {MAX_SPEED_MPS:g} m/s] "
                    f"or None, got {limit}"
                )
            set_field(self, "speed_limit_mps", limit)
        for attribute in ("successors", "predecessors"):
            set_field(self, attribute, check_ids(f"{name}.{attribute}", getattr(self, attribute), "lane ids"))
        set_field(self, "is_connector", bool(self.is_connector))
        set_field(self, "polygon", _lane_area(name, self.polygon, self.left_boundary, self.right_boundary))


def _lane_area(name: str, polygon: object, left: np.ndarray, right: np.ndarray) -> Polygon:
    """The lane's area: ``polygon`` when given (a Polygon), else the ring of the two boundaries, made valid."""
    if polygon is not None and not isinstance(polygon, Polygon):
        raise ValueError(f"{name}.polygon: expected a shapely Polygon or None, got {type(polygon).__name__}")
    area: Any = polygon
    if area is None:
        area = shapely.make_valid(Polygon(np.concatenate([left, right[::-1]])))
        if not isinstance(area, Polygon):  # self-intersecting boundaries: fall back to the hull
            area = area.convex_hull
    if not isinstance(area, Polygon) or area.is_empty or not area.area > 0:
        source = "from its boundaries (they collapse to a point or a line)" if polygon is None else "given"
        raise ValueError(
            f"{name}.polygon: expected a lane area > 0 m^2, got a {type(area).__name__} of area {area.area:g} m^2 "
            f"{source}"
        )
    return area


@dataclass(frozen=True, eq=False)
class MapView:
    """The static map around the scene: lanes, lane connectors and the drivable area.

    Radius queries use a shapely STRtree over the lane polygons, built once.

    Attributes:
        lanes: lanes and lane connectors, ids unique.
        drivable_area: polygons of the drivable surface (roadblocks, intersections, car parks).
    """

    lanes: Tuple[Lane, ...] = ()
    drivable_area: Tuple[Polygon, ...] = ()
    _index: Dict[str, int] = field(init=False, repr=False)
    _tree: shapely.STRtree = field(init=False, repr=False)
    _resampled: Dict[int, Tuple[np.ndarray, np.ndarray, np.ndarray]] = field(init=False, repr=False)
    _points: np.ndarray = field(init=False, repr=False)
    _offsets: np.ndarray = field(init=False, repr=False)
    _sizes: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        lanes = tuple(self.lanes)
        for lane in lanes:
            if not isinstance(lane, Lane):
                raise ValueError(f"MapView.lanes: expected Lane objects, got {type(lane).__name__}")
        index = {lane.id: i for i, lane in enumerate(lanes)}
        if len(index) != len(lanes):
            raise ValueError("MapView.lanes: expected unique lane ids, got duplicates")
        set_field(self, "lanes", lanes)
        areas = tuple(self.drivable_area)
        for position, area in enumerate(areas):
            if not isinstance(area, (Polygon, MultiPolygon)):
                raise ValueError(
                    f"MapView.drivable_area[{position}]: expected a shapely Polygon or MultiPolygon, "
                    f"got {type(area).__name__}"
                )
        set_field(self, "drivable_area", areas)
        set_field(self, "_index", index)
        set_field(self, "_tree", shapely.STRtree([lane.polygon for lane in lanes]))
        set_field(self, "_resampled", {})
        centerlines = [lane.centerline for lane in lanes]
        sizes = np.array([len(points) for points in centerlines], dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]) if lanes else np.zeros(0, np.int64)
        points = np.concatenate(centerlines) if lanes else np.zeros((0, 2))
        for attribute, array in (("_points", points), ("_sizes", sizes), ("_offsets", offsets)):
            set_field(self, attribute, read_only(array))

    def __len__(self) -> int:
        return len(self.lanes)

    def index_of(self, lane_id: str) -> int:
        """Position of ``lane_id`` in :attr:`lanes`; ``KeyError`` naming the id if absent."""
        try:
            return self._index[lane_id]
        except KeyError:
            raise KeyError(f"MapView: no lane with id {lane_id!r}") from None

    def lane(self, lane_id: str) -> Lane:
        """The lane with id ``lane_id``."""
        return self.lanes[self.index_of(lane_id)]

    def lanes_within(self, point: np.ndarray, radius: float) -> np.ndarray:
        """Indices ``[n]`` of lanes whose polygon intersects the disk of ``radius`` [m] around ``point`` [2]."""
        if not self.lanes:
            return np.zeros(0, dtype=np.int64)
        disk = Point(float(point[0]), float(point[1])).buffer(radius)
        return np.sort(self._tree.query(disk, predicate="intersects")).astype(np.int64)

    def min_centerline_distance(self, indices: np.ndarray, point: np.ndarray) -> np.ndarray:
        """Smallest distance [m] from ``point`` [2] to any centreline vertex, for each lane in ``indices`` [n]."""
        indices = np.asarray(indices, dtype=np.int64)
        if indices.size == 0:
            return np.zeros(0)
        sizes = self._sizes[indices]
        # Gather only the queried lanes' vertices: lane i contributes points offsets[i] .. offsets[i] + sizes[i] - 1.
        starts = np.repeat(self._offsets[indices] - (np.cumsum(sizes) - sizes), sizes)
        gathered = self._points[starts + np.arange(int(sizes.sum()))]
        distances = np.hypot(gathered[:, 0] - point[0], gathered[:, 1] - point[1])
        return np.minimum.reduceat(distances, np.cumsum(sizes) - sizes)

    def resampled(self, num_points: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centrelines, left and right boundaries resampled to ``num_points`` [N, num_points, 2] (global, cached).

        Boundaries are oriented like the centreline: a boundary is reversed when its last point lies closer to the
        centreline's first point than its own first point does. Resampling commutes with rigid transforms, so this
        is computed once per map rather than once per planning step. The arrays are read-only.
        """
        if num_points not in self._resampled:
            centre, left, right = [], [], []
            for lane in self.lanes:
                centre.append(resample_polyline(lane.centerline, num_points))
                left.append(resample_polyline(_orient(lane.left_boundary, lane.centerline[0]), num_points))
                right.append(resample_polyline(_orient(lane.right_boundary, lane.centerline[0]), num_points))
            # A cache shared by every planning step: read-only.
            arrays = [
                read_only(np.stack(rows) if rows else np.zeros((0, num_points, 2))) for rows in (centre, left, right)
            ]
            self._resampled[num_points] = (arrays[0], arrays[1], arrays[2])
        return self._resampled[num_points]


def _orient(boundary: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Reverse ``boundary`` when its last point is nearer to ``start`` than its first point."""
    if np.linalg.norm(boundary[-1] - start) < np.linalg.norm(boundary[0] - start):
        return boundary[::-1]
    return boundary
