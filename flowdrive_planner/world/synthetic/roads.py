"""Procedural roads: straight and curved two-way roads with 1-3 lanes per direction, split into roadblocks,
with optional mid-block crosswalks and a pick-up/drop-off bay; intersections live in
:mod:`flowdrive_planner.world.synthetic.intersections`.

Geometry: a reference line (the road's median) is integrated from a curvature profile whose steps are smoothed
into clothoid-like ramps; forward lanes lie to its right (right-hand traffic), backward lanes to its left, lane
``k = 0`` next to the median. All units SI.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Tuple, Union

import numpy as np
from shapely.geometry import Polygon

from flowdrive_planner.world.synthetic.map_styles import DEFAULT_MAP_STYLE, MapStyle, resolve_map_style
from flowdrive_planner.world.synthetic.road_network import LaneSpec, MapBuilder, RoadNetwork, offset_polyline

__all__ = ["RoadLanes", "RoadSpec", "add_road", "build_road", "random_road_spec", "reference_line", "sample_between"]

REFERENCE_STEP_M = 1.0  # sampling step [m] of reference lines and lane polylines
TRANSITION_M = 20.0  # length [m] of the curvature ramps between sections
CROSSWALK_WIDTH_M = 4.0  # extent [m] of a crosswalk along the road
BAY_WIDTH_M = 3.0  # width [m] of a pick-up/drop-off bay
SHOULDER_M = 0.5  # paved shoulder beyond the outermost lanes, part of the drivable area [m]


@dataclass(frozen=True)
class RoadSpec:
    """Parameters of a two-way road.

    Attributes:
        length: road length [m].
        lanes_forward / lanes_backward: lanes per direction (1-3; backward may be 0 for a one-way road).
        lane_width: lane width [m] (3-3.75 in the standard map style).
        speed_limit: speed limit [m/s] (8-25).
        curvature: sections ``(length [m], curvature [1/m])`` after the start; the rest of the road is straight.
        segment_length: roadblock length [m].
        crosswalks: arc lengths [m] of mid-block crosswalk centres.
        pickup_dropoff: ``(start, end)`` arc lengths [m] of a bay right of the forward lanes, or None.
        origin: start pose (x [m], y [m], heading [rad]) of the reference line.
    """

    length: float = 300.0
    lanes_forward: int = 1
    lanes_backward: int = 1
    lane_width: float = 3.5
    speed_limit: float = 13.4
    curvature: Tuple[Tuple[float, float], ...] = ()
    segment_length: float = 60.0
    crosswalks: Tuple[float, ...] = ()
    pickup_dropoff: Optional[Tuple[float, float]] = None
    origin: Tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not 1 <= self.lanes_forward <= 3 or not 0 <= self.lanes_backward <= 3:
            raise ValueError(
                f"RoadSpec: expected 1-3 forward and 0-3 backward lanes, got {self.lanes_forward}, "
                f"{self.lanes_backward}"
            )
        if self.length < 20 or self.segment_length <= 0 or self.lane_width <= 0:
            raise ValueError(
                f"RoadSpec: expected length >= 20 m and positive segment length and lane width, got "
                f"{self.length}, {self.segment_length}, {self.lane_width}"
            )


@dataclass(frozen=True)
class RoadLanes:
    """Lane ids of one road: ``forward[segment][k]`` and ``backward[segment][k]`` (segments along the reference
    line; backward lanes are driven from the last segment to the first)."""

    forward: Tuple[Tuple[str, ...], ...]
    backward: Tuple[Tuple[str, ...], ...]


def reference_line(
    length: float,
    curvature: Tuple[Tuple[float, float], ...],
    origin: Tuple[float, float, float],
    step: float = REFERENCE_STEP_M,
) -> Tuple[np.ndarray, np.ndarray]:
    """Points ``[P, 2]`` and headings ``[P]`` of a line with the given curvature sections from ``origin``."""
    count = max(int(np.ceil(length / step)), 1) + 1
    s = np.linspace(0.0, length, count)
    kappa = np.zeros(count)
    start = 0.0
    for section_length, section_kappa in curvature:
        kappa[(s >= start) & (s < start + section_length)] = section_kappa
        start += section_length
    window = max(int(TRANSITION_M / (length / (count - 1))), 1)
    if window > 1 and np.any(kappa):
        kernel = np.ones(window) / window
        kappa = np.convolve(np.pad(kappa, (window // 2, window - 1 - window // 2), mode="edge"), kernel, mode="valid")
    ds = np.diff(s)
    heading = origin[2] + np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
    mid = 0.5 * (heading[1:] + heading[:-1])
    x = origin[0] + np.concatenate([[0.0], np.cumsum(np.cos(mid) * ds)])
    y = origin[1] + np.concatenate([[0.0], np.cumsum(np.sin(mid) * ds)])
    return np.stack([x, y], -1), heading


def sample_between(
    points: np.ndarray, headings: np.ndarray, s: np.ndarray, start: float, end: float, step: float = REFERENCE_STEP_M
) -> Tuple[np.ndarray, np.ndarray]:
    """Points ``[n, 2]`` and headings ``[n]`` of a line (arc lengths ``s``) interpolated between ``start`` and
    ``end`` [m] at about ``step``, both ends included exactly (so adjoining pieces share their end points)."""
    count = max(int(np.ceil((end - start) / step)), 1) + 1
    targets = np.linspace(start, end, count)
    unwrapped = np.unwrap(headings)
    x = np.interp(targets, s, points[:, 0])
    y = np.interp(targets, s, points[:, 1])
    return np.stack([x, y], -1), np.interp(targets, s, unwrapped)


def _segment_bounds(length: float, segment_length: float) -> List[Tuple[float, float]]:
    count = max(round(length / segment_length), 1)
    edges = np.linspace(0.0, length, count + 1)
    return list(zip(edges[:-1], edges[1:]))


def add_road(
    builder: MapBuilder,
    prefix: str,
    points: np.ndarray,
    headings: np.ndarray,
    lanes_forward: int,
    lanes_backward: int,
    lane_width: float,
    speed_limit: float,
    segment_length: float,
) -> RoadLanes:
    """Add the lanes, links, neighbours and roadblock surfaces of one road along ``points`` ``[P, 2]``.

    Lane ids are ``"{prefix}:{segment}:f{k}"`` / ``":b{k}"``, roadblock ids ``"{prefix}:{segment}:f"`` / ``":b"``.
    """
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=-1))])
    forward: List[Tuple[str, ...]] = []
    backward: List[Tuple[str, ...]] = []
    for segment, (start, end) in enumerate(_segment_bounds(float(s[-1]), segment_length)):
        seg_points, seg_headings = sample_between(points, headings, s, start, end)
        ids_f, ids_b = [], []
        for k in range(lanes_forward):
            lane_id = f"{prefix}:{segment}:f{k}"
            builder.add_lane(
                LaneSpec(
                    id=lane_id,
                    centerline=offset_polyline(seg_points, seg_headings, -(k + 0.5) * lane_width),
                    left_boundary=offset_polyline(seg_points, seg_headings, -k * lane_width),
                    right_boundary=offset_polyline(seg_points, seg_headings, -(k + 1) * lane_width),
                    roadblock_id=f"{prefix}:{segment}:f",
                    width=lane_width,
                    speed_limit_mps=speed_limit,
                )
            )
            ids_f.append(lane_id)
        for k in range(lanes_backward):
            lane_id = f"{prefix}:{segment}:b{k}"
            builder.add_lane(
                LaneSpec(
                    id=lane_id,
                    centerline=offset_polyline(seg_points, seg_headings, (k + 0.5) * lane_width)[::-1],
                    left_boundary=offset_polyline(seg_points, seg_headings, k * lane_width)[::-1],
                    right_boundary=offset_polyline(seg_points, seg_headings, (k + 1) * lane_width)[::-1],
                    roadblock_id=f"{prefix}:{segment}:b",
                    width=lane_width,
                    speed_limit_mps=speed_limit,
                )
            )
            ids_b.append(lane_id)
        for ids in (ids_f, ids_b):
            for left, right in zip(ids[:-1], ids[1:]):
                builder.set_neighbors(left, right)
        outer_right = offset_polyline(seg_points, seg_headings, -lanes_forward * lane_width - SHOULDER_M)
        outer_left = offset_polyline(seg_points, seg_headings, lanes_backward * lane_width + SHOULDER_M)
        builder.drivable.append(Polygon(np.concatenate([outer_right, outer_left[::-1]])))
        if segment:
            for k in range(lanes_forward):
                builder.link(forward[-1][k], ids_f[k])
            for k in range(lanes_backward):
                builder.link(ids_b[k], backward[-1][k])
        forward.append(tuple(ids_f))
        backward.append(tuple(ids_b))
    return RoadLanes(tuple(forward), tuple(backward))


def _strip(
    points: np.ndarray, headings: np.ndarray, s: np.ndarray, start: float, end: float, right: float, left: float
) -> Polygon:
    """Polygon between arc lengths ``start``/``end`` and lateral offsets ``right`` < ``left`` [m]."""
    seg_points, seg_headings = sample_between(points, headings, s, start, end)
    return Polygon(
        np.concatenate(
            [offset_polyline(seg_points, seg_headings, right), offset_polyline(seg_points, seg_headings, left)[::-1]]
        )
    )


def build_road(spec: RoadSpec) -> RoadNetwork:
    """A :class:`RoadNetwork` holding one road of ``spec`` (kind "straight" or "curved")."""
    points, headings = reference_line(spec.length, spec.curvature, spec.origin)
    builder = MapBuilder()
    add_road(
        builder,
        "r0",
        points,
        headings,
        spec.lanes_forward,
        spec.lanes_backward,
        spec.lane_width,
        spec.speed_limit,
        spec.segment_length,
    )
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=-1))])
    right_edge = -spec.lanes_forward * spec.lane_width
    left_edge = spec.lanes_backward * spec.lane_width
    for centre in spec.crosswalks:
        half = CROSSWALK_WIDTH_M / 2.0
        builder.crosswalks.append(
            _strip(points, headings, s, centre - half, centre + half, right_edge - 1.0, left_edge + 1.0)
        )
    if spec.pickup_dropoff is not None:
        start, end = spec.pickup_dropoff
        bay = _strip(points, headings, s, start, end, right_edge - BAY_WIDTH_M, right_edge + 0.05)
        builder.pickup_dropoff.append(bay)
    kind = "curved" if any(abs(kappa) > 0 for _, kappa in spec.curvature) else "straight"
    return builder.build(kind)


def random_road_spec(
    rng: np.random.Generator,
    curved: Optional[bool] = None,
    lanes_forward: Optional[int] = None,
    speed_limit: Optional[float] = None,
    length: float = 320.0,
    style: Union[str, MapStyle] = DEFAULT_MAP_STYLE,
) -> RoadSpec:
    """Draw a realistic :class:`RoadSpec`: 1-3 lanes per direction, 8-25 m/s, lane widths and curves of the map
    ``style`` (standard: lanes of 3-3.75 m, half the roads curved with a lateral acceleration <= 2 m/s^2 at the
    limit and radii >= 60 m)."""
    map_style = resolve_map_style(style)
    forward = int(rng.integers(1, 4)) if lanes_forward is None else lanes_forward
    backward = int(rng.integers(1, 4))
    width = float(rng.uniform(*map_style.lane_width_m))
    limit = float(rng.choice([8.9, 11.2, 13.4, 15.6, 17.9, 20.1, 22.4, 25.0])) if speed_limit is None else speed_limit
    curvature: Tuple[Tuple[float, float], ...] = ()
    is_curved = bool(rng.random() < map_style.curved_probability) if curved is None else curved
    if is_curved:
        # Radius large enough for the style's lateral acceleration at the speed limit, and >= its minimum radius.
        min_radius = map_style.min_curve_radius(limit)
        radius = float(rng.uniform(min_radius, map_style.curve_radius_spread * min_radius))
        sign = float(rng.choice([-1.0, 1.0]))
        first = float(rng.uniform(40.0, 100.0))
        curvature = ((first, 0.0), (float(rng.uniform(60.0, 150.0)), sign / radius))
        if rng.random() < 0.4:
            curvature = (
                *curvature,
                (float(rng.uniform(30.0, 60.0)), 0.0),
                (float(rng.uniform(60.0, 120.0)), -sign / radius),
            )
    heading = float(rng.uniform(-np.pi, np.pi))
    origin = (float(rng.uniform(-500, 500)), float(rng.uniform(-500, 500)), heading)
    return RoadSpec(
        length=length,
        lanes_forward=forward,
        lanes_backward=backward,
        lane_width=width,
        speed_limit=limit,
        curvature=curvature,
        segment_length=float(rng.uniform(50.0, 80.0)),
        origin=origin,
    )
