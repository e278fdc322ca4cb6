"""Signalised 4-way and T intersections: straight arms built like roads, lane connectors as curvature-continuous
quintic Bezier curves, fixed-time split-phase signal plans (one protected phase per arm), crosswalks on every arm.

Arm ``a`` points outward along ``u_a``; its outgoing lanes lie right of ``u_a`` and its incoming lanes left of it
(right-hand traffic). Lanes end and start at the stop line, ``stop_distance[a]`` from the centre.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import List, Tuple, Union

import numpy as np
import shapely
from shapely.geometry import MultiPoint, Polygon

from flowdrive_planner.geometry import wrap_angle
from flowdrive_planner.world.synthetic.map_styles import DEFAULT_MAP_STYLE, MapStyle, resolve_map_style
from flowdrive_planner.world.synthetic.road_network import LaneSpec, MapBuilder, RoadNetwork, offset_polyline
from flowdrive_planner.world.synthetic.roads import RoadLanes, add_road
from flowdrive_planner.world.synthetic.signals import SignalPlan

__all__ = ["IntersectionSpec", "bezier", "build_intersection", "random_intersection_spec"]

QUINTIC_HANDLE = 0.3  # quintic Bezier handle / tangent-distance ratio (smallest peak curvature for a quarter turn)
CONNECTOR_POINTS = 40  # samples per connector curve
CROSSWALK_NEAR_M = 4.5  # crosswalk extent inside the stop line [m]: from stop - 4.5 to stop - 0.5
CROSSWALK_FAR_M = 0.5
ALL_RED_S = 2.0  # clearance after each yellow [s]
RIGHT_ANGLE_TOLERANCE_RAD = 1e-6  # arms within this of a right angle are treated as exactly square
CURB_ALLOWANCE_M = 0.75  # the intersection surface extends this far beyond the hull and connectors [m]


@dataclass(frozen=True)
class IntersectionSpec:
    """Parameters of a signalised intersection.

    Attributes:
        arm_angles: outward direction of each arm [rad] (4 arms, or 3 for a T; at right angles in the standard map
            style, the crossing road or the stem turned off them in a skewed one).
        lanes_in / lanes_out: lanes towards / away from the centre per arm (1-3).
        lane_width: lane width [m].
        arm_length: arm length from the stop line [m].
        speed_limit: speed limit of arms and connectors [m/s].
        corner_margin: distance [m] from the crossing road's edge to the stop line.
        center: intersection centre (x, y) [m].
        green_s: green time of each phase [s] (one phase per arm, in arm order).
        offset_s: signal cycle time at scenario time 0 [s].
        segment_length: roadblock length on the arms [m].
        stop_setback: incoming lanes end this far before the outgoing lanes start [m] (stop lines set back).
    """

    arm_angles: Tuple[float, ...] = (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi)
    lanes_in: Tuple[int, ...] = (1, 1, 1, 1)
    lanes_out: Tuple[int, ...] = (1, 1, 1, 1)
    lane_width: float = 3.5
    arm_length: float = 120.0
    speed_limit: float = 13.4
    corner_margin: float = 8.0
    center: Tuple[float, float] = (0.0, 0.0)
    green_s: Tuple[float, ...] = (15.0, 6.0, 15.0, 6.0)
    offset_s: float = 0.0
    segment_length: float = 60.0
    stop_setback: float = 2.5

    def __post_init__(self) -> None:
        arms = len(self.arm_angles)
        if arms not in (3, 4) or len(self.lanes_in) != arms or len(self.lanes_out) != arms:
            raise ValueError(
                f"IntersectionSpec: expected 3 or 4 arms with lanes_in/lanes_out per arm, got {arms} arms, "
                f"{len(self.lanes_in)} lanes_in, {len(self.lanes_out)} lanes_out"
            )
        if len(self.green_s) != arms:
            raise ValueError(f"IntersectionSpec.green_s: expected {arms} phases, got {len(self.green_s)}")


def bezier(p0: np.ndarray, h0: float, p3: np.ndarray, h3: float, count: int = CONNECTOR_POINTS) -> np.ndarray:
    """A curvature-continuous connector ``[count, 2]`` from ``p0`` leaving along ``h0`` to ``p3`` arriving along
    ``h3``: a quintic Bezier whose first and last three control points are collinear, so the curvature is zero
    at both ends and ramps up like a clothoid (for a quarter turn the peak curvature is 1.17 / radius).

    Handles ``a`` (two per end): ``0.3`` times the distance from each end to the tangents' intersection for a
    turn, a fifth of the chord for a nearly straight connection.
    """
    d0 = np.array([np.cos(h0), np.sin(h0)])
    d3 = np.array([np.cos(h3), np.sin(h3)])
    chord = float(np.linalg.norm(p3 - p0))
    handles = (chord / 5.0, chord / 5.0)
    if abs(float(wrap_angle(h3 - h0))) > np.deg2rad(15.0):
        matrix = np.stack([d0, d3], axis=1)  # p0 + t0 d0 = p3 - t3 d3
        try:
            t0, t3 = np.linalg.solve(matrix, p3 - p0)
            if t0 > 0 and t3 > 0:
                handles = (QUINTIC_HANDLE * float(t0), QUINTIC_HANDLE * float(t3))
        except np.linalg.LinAlgError:
            pass
    a, b = handles
    control = [p0, p0 + a * d0, p0 + 2 * a * d0, p3 - 2 * b * d3, p3 - b * d3, p3]
    t = np.linspace(0.0, 1.0, count)[:, None]
    weights = [1, 5, 10, 10, 5, 1]
    return np.asarray(sum(w * (1 - t) ** (5 - i) * t**i * c for i, (w, c) in enumerate(zip(weights, control))))


def _movement(angle_in: float, angle_out: float) -> str:
    """Movement from the arm pointing ``angle_in`` to the arm pointing ``angle_out`` (turn of the travel heading)."""
    turn = float(wrap_angle(angle_out - (angle_in + np.pi)))
    if abs(turn) < np.deg2rad(30.0):
        return "straight"
    return "left" if turn > 0 else "right"


def _clearance(own_half_width: float, crossing_half_width: float, between: float) -> float:
    """Distance [m] along an arm from the centre to where its lanes (``own_half_width`` [m] either side) clear a
    crossing road of ``crossing_half_width`` [m] at the angle ``between`` [rad] to it: the crossing half width
    at a right angle (within :data:`RIGHT_ANGLE_TOLERANCE_RAD`, the same float operations as ever), else
    ``(crossing + own * |cos|) / |sin|`` (the arm's corner on the acute side reaches the crossing road first)."""
    if abs(abs(between) - np.pi / 2) < RIGHT_ANGLE_TOLERANCE_RAD:
        return crossing_half_width
    return (crossing_half_width + own_half_width * abs(np.cos(between))) / abs(np.sin(between))


def _stop_distances(spec: IntersectionSpec) -> List[float]:
    distances = []
    for a, angle in enumerate(spec.arm_angles):
        own = max(spec.lanes_in[a], spec.lanes_out[a]) * spec.lane_width
        crossing = [
            _clearance(own, max(spec.lanes_in[b], spec.lanes_out[b]) * spec.lane_width, between)
            for b, other in enumerate(spec.arm_angles)
            for between in [float(wrap_angle(other - angle))]
            if abs(abs(between) - np.pi / 2) < np.deg2rad(30.0)
        ]
        distances.append(max(crossing, default=spec.lane_width) + spec.corner_margin)
    return distances


def _phases(spec: IntersectionSpec, arm_in: int, arm_out: int, movement: str) -> Tuple[int, ...]:
    """Green phases of a movement: split phasing, one phase per approach arm (all its movements protected), so
    no two green movements cross or merge."""
    del spec, arm_out, movement
    return (arm_in,)


def _trim_end(lane: LaneSpec, length: float) -> None:
    """Shorten a straight lane by ``length`` [m] at its end (centreline and boundaries)."""
    for name in ("centerline", "left_boundary", "right_boundary"):
        points = getattr(lane, name)
        total = float(np.linalg.norm(points[-1] - points[0]))
        keep = max(total - length, 1.0)
        direction = (points[-1] - points[0]) / max(total, 1e-9)
        along = (points - points[0]) @ direction
        trimmed = points[along < keep - 1e-6]
        setattr(lane, name, np.concatenate([trimmed, (points[0] + keep * direction)[None]]))


def build_intersection(spec: IntersectionSpec) -> RoadNetwork:
    """A :class:`RoadNetwork` of kind "four_way" or "t_junction"."""
    builder = MapBuilder()
    center = np.asarray(spec.center, dtype=np.float64)
    stops = _stop_distances(spec)
    width = spec.lane_width
    arms: List[RoadLanes] = []
    surface_points: List[np.ndarray] = []
    for a, angle in enumerate(spec.arm_angles):
        direction = np.array([np.cos(angle), np.sin(angle)])
        normal = np.array([-direction[1], direction[0]])
        count = int(np.ceil(spec.arm_length)) + 1
        radial = np.linspace(stops[a], stops[a] + spec.arm_length, count)
        points = center + radial[:, None] * direction
        headings = np.full(count, angle)
        lanes = add_road(
            builder,
            f"a{a}",
            points,
            headings,
            spec.lanes_out[a],
            spec.lanes_in[a],
            width,
            spec.speed_limit,
            spec.segment_length,
        )
        for lane_id in lanes.backward[0]:  # incoming stop lines are set back from the outgoing lane starts
            _trim_end(builder.lanes[lane_id], spec.stop_setback)
        arms.append(lanes)
        stop = center + stops[a] * direction
        left, right = spec.lanes_in[a] * width, spec.lanes_out[a] * width
        surface_points += [stop + left * normal, stop - right * normal]
        near = center + (stops[a] - CROSSWALK_NEAR_M) * direction
        far = center + (stops[a] - CROSSWALK_FAR_M) * direction
        builder.crosswalks.append(
            Polygon(
                [
                    near - (right + 0.5) * normal,
                    far - (right + 0.5) * normal,
                    far + (left + 0.5) * normal,
                    near + (left + 0.5) * normal,
                ]
            )
        )

    lane_ids: List[str] = []
    lane_phases: List[Tuple[int, ...]] = []
    connectors: List[Polygon] = []
    for a, angle_in in enumerate(spec.arm_angles):
        for b, angle_out in enumerate(spec.arm_angles):
            if a == b:
                continue
            movement = _movement(angle_in, angle_out)
            n_in, n_out = spec.lanes_in[a], spec.lanes_out[b]
            if movement == "straight":
                pairs = [(k, k) for k in range(min(n_in, n_out))]
            elif movement == "left":
                pairs = [(0, 0)]
            else:
                pairs = [(n_in - 1, n_out - 1)]
            for k_in, k_out in pairs:
                incoming = builder.lanes[arms[a].backward[0][k_in]]
                outgoing = builder.lanes[arms[b].forward[0][k_out]]
                curve = bezier(incoming.centerline[-1], angle_in + np.pi, outgoing.centerline[0], angle_out)
                tangent = np.gradient(curve, axis=0)
                headings = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
                lane_id = f"c{a}{b}:{k_in}{k_out}"
                builder.add_lane(
                    LaneSpec(
                        id=lane_id,
                        centerline=curve,
                        left_boundary=offset_polyline(curve, headings, width / 2.0),
                        right_boundary=offset_polyline(curve, headings, -width / 2.0),
                        roadblock_id=f"c{a}{b}",
                        width=width,
                        speed_limit_mps=spec.speed_limit,
                        is_connector=True,
                        movement=movement,
                    )
                )
                builder.link(incoming.id, lane_id)
                builder.link(lane_id, outgoing.id)
                lane_ids.append(lane_id)
                lane_phases.append(_phases(spec, a, b, movement))
                connectors.append(
                    Polygon(
                        np.concatenate(
                            [
                                offset_polyline(curve, headings, width / 2.0),
                                offset_polyline(curve, headings, -width / 2.0)[::-1],
                            ]
                        )
                    )
                )
    hull = MultiPoint([tuple(p) for p in surface_points]).convex_hull
    surface = shapely.union_all([hull, *connectors]).buffer(CURB_ALLOWANCE_M, join_style="mitre")
    if not isinstance(surface, Polygon):
        surface = surface.convex_hull
    builder.drivable.append(surface)
    builder.intersections.append(surface)
    signals = SignalPlan(
        tuple(lane_ids), tuple(lane_phases), tuple(spec.green_s), all_red_s=ALL_RED_S, offset_s=spec.offset_s
    )
    return builder.build("four_way" if len(spec.arm_angles) == 4 else "t_junction", signals)


def random_intersection_spec(
    rng: np.random.Generator, arms: int = 4, style: Union[str, MapStyle] = DEFAULT_MAP_STYLE
) -> IntersectionSpec:
    """Draw a realistic :class:`IntersectionSpec` with ``arms`` (3 or 4) arms, lane widths, corner margins and
    arm skew of the map ``style`` (standard: lanes of 3-3.75 m, margins of 9-12 m, right angles).

    A skewed style turns the crossing road (arms 1 and 3 of a 4-way junction, the stem of a T) by one angle
    drawn last (after every draw of the standard style, which draws nothing more): the crossing stays a straight
    road, meeting the main road at ``90 deg +- arm_skew_rad``."""
    map_style = resolve_map_style(style)
    rotation = float(rng.uniform(-np.pi, np.pi))
    width = float(rng.uniform(*map_style.lane_width_m))
    main = int(rng.integers(1, 3))
    side = int(rng.integers(1, 3))
    if arms == 4:
        turns: Tuple[int, ...] = (0, 1, 2, 3)
        lanes: Tuple[int, ...] = (main, side, main, side)
        green = tuple(float(rng.uniform(8.0, 14.0)) for _ in range(4))
    else:
        turns = (0, 2, 3)
        lanes = (main, main, side)
        green = tuple(float(rng.uniform(8.0, 14.0)) for _ in range(3))
    angles = tuple(float(wrap_angle(rotation + k * np.pi / 2)) for k in turns)
    limit = float(rng.choice([8.9, 11.2, 13.4, 15.6]))
    spec = IntersectionSpec(
        arm_angles=angles,
        lanes_in=lanes,
        lanes_out=lanes,
        lane_width=width,
        arm_length=float(rng.uniform(110, 150)),
        speed_limit=limit,
        corner_margin=float(rng.uniform(*map_style.corner_margin_m)),
        center=(float(rng.uniform(-500, 500)), float(rng.uniform(-500, 500))),
        green_s=green,
        offset_s=float(rng.uniform(0.0, 60.0)),
        segment_length=float(rng.uniform(50.0, 75.0)),
    )
    if map_style.arm_skew_rad > 0:
        skew = float(rng.uniform(-map_style.arm_skew_rad, map_style.arm_skew_rad))
        skewed = tuple(float(wrap_angle(rotation + k * np.pi / 2 + (skew if k % 2 else 0.0))) for k in turns)
        spec = replace(spec, arm_angles=skewed)
    return spec
