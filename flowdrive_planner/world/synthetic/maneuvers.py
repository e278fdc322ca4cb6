"""Lateral-maneuver helpers of the expert: neighbour lane sequences, gap acceptance and the quintic decay."""

from __future__ import annotations

from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from flowdrive_planner.scene import VehicleParameters
from flowdrive_planner.world.synthetic.agents import ObstacleKind, Obstacles
from flowdrive_planner.world.synthetic.path import ReferencePath
from flowdrive_planner.world.synthetic.road_network import RoadNetwork

__all__ = ["bump_profile", "extend_lanes", "gap_is_free", "neighbor_sequence", "quintic_decay"]

MIN_ROUTE_M = 300.0  # a neighbour sequence is extended along successors up to this length [m]


def _length(road_network: RoadNetwork, lane_id: str) -> float:
    return float(np.sum(np.linalg.norm(np.diff(road_network.lane(lane_id).centerline, axis=0), axis=-1)))


def extend_lanes(
    road_network: RoadNetwork,
    lanes: List[str],
    min_length: float = MIN_ROUTE_M,
    prefer: Sequence[str] = ("straight", "right", "left"),
) -> List[str]:
    """Append successors (by movement preference) until the sequence is ``min_length`` [m] long or ends."""
    total = sum(_length(road_network, lane) for lane in lanes)
    while total < min_length:
        options = road_network.successors_by_movement(lanes[-1])
        choice = next((options[m] for m in prefer if m in options), None)
        if choice is None or choice in lanes:
            break
        lanes.append(choice)
        total += _length(road_network, choice)
    return lanes


def neighbor_sequence(road_network: RoadNetwork, lanes: Sequence[str], side: str) -> Optional[Tuple[str, ...]]:
    """The lanes beside ``lanes`` on ``side`` ("left" | "right") as long as neighbours exist, then extended
    along successors; None when the first lane has no neighbour on that side."""
    mapping = road_network.left_neighbor if side == "left" else road_network.right_neighbor
    result: List[str] = []
    for lane in lanes:
        if lane not in mapping:
            break
        result.append(mapping[lane])
    if not result:
        return None
    return tuple(extend_lanes(road_network, result))


def gap_is_free(
    target_path: ReferencePath,
    ego_xy: np.ndarray,
    target_width: float,
    vehicle: VehicleParameters,
    speed: float,
    obstacles: Obstacles,
    ignore: Optional[str] = None,
) -> bool:
    """True when the target lane sequence (``target_path``, first lane ``target_width`` [m] wide) has room for the
    ego at rear-axle point ``ego_xy`` ``[2]`` [m] driving ``speed`` [m/s]: vehicles ahead at least
    ``max(6 m, 1 s)`` plus two seconds of closing speed away, vehicles behind at least ``max(5 m, 1 s of their
    speed)`` plus two seconds of closing speed, and no static obstacle within 30 m ahead. ``ignore``: an obstacle
    id left out (the vehicle being overtaken)."""
    if not len(obstacles):
        return True
    path = target_path
    s_t, _ = path.project(np.zeros((1, 2)) + ego_xy)
    s, d = path.project(obstacles.xy, s_t[0] - 60.0, s_t[0] + 80.0)
    width = target_width
    tangent = path.heading_at(s)
    v_along = obstacles.velocity[:, 0] * np.cos(tangent) + obstacles.velocity[:, 1] * np.sin(tangent)
    in_lane = np.abs(d) < 0.5 * width + 0.3
    if ignore is not None:
        in_lane &= np.array([obstacle_id != ignore for obstacle_id in obstacles.ids], dtype=bool)
    ego_front = s_t[0] + vehicle.front_length
    ego_rear = s_t[0] - vehicle.rear_length
    half = 0.5 * obstacles.length
    ahead = in_lane & (s + half > ego_rear) & (s >= s_t[0])
    behind = in_lane & (s < s_t[0]) & (s > s_t[0] - 60.0)
    gap_ahead = s - half - ego_front
    need_ahead = np.maximum(6.0, speed) + 2.0 * np.maximum(speed - v_along, 0.0)
    still = (obstacles.kind == ObstacleKind.STATIC) | (np.abs(v_along) < 0.3)
    if np.any(ahead & still & (gap_ahead < 30.0)):
        return False
    if np.any(ahead & (gap_ahead < need_ahead)):
        return False
    gap_behind = ego_rear - (s + half)
    need_behind = np.maximum(5.0, v_along) + 2.0 * np.maximum(v_along - speed, 0.0)
    return not bool(np.any(behind & (gap_behind < need_behind)))


def quintic_decay(
    x: np.ndarray,
    length: float,
    e0: float,
    slope0: float,
    bend0: float = 0.0,
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quintic ``e(x)`` with ``e(0) = e0``, ``e'(0) = slope0``, ``e''(0) = bend0`` that reaches 0 with zero
    slope and curvature at ``x = length`` [m]; returns ``(e, e', e'')`` at ``x`` (constant before 0, 0 after).

    With ``u = x / span``: ``e = e0 H0(u) + slope0 span H1(u) + bend0 span^2 H2(u)``, the quintic Hermite basis
    ``H0 = 1 - 10u^3 + 15u^4 - 6u^5``, ``H1 = u - 6u^3 + 8u^4 - 3u^5``, ``H2 = (u^2 - 3u^3 + 3u^4 - u^5) / 2``.
    """
    x = np.asarray(x, dtype=np.float64)
    span = float(length)
    u = np.clip(x / span, 0.0, 1.0)
    u2 = u * u
    u3 = u2 * u
    u4 = u3 * u
    u5 = u4 * u
    value = e0 * (1 - 10 * u3 + 15 * u4 - 6 * u5) + slope0 * span * (u - 6 * u3 + 8 * u4 - 3 * u5)
    value = value + bend0 * span * span * 0.5 * (u2 - 3 * u3 + 3 * u4 - u5)
    slope = e0 * (-30 * u2 + 60 * u3 - 30 * u4) / span + slope0 * (1 - 18 * u2 + 32 * u3 - 15 * u4)
    slope = slope + bend0 * span * 0.5 * (2 * u - 9 * u2 + 12 * u3 - 5 * u4)
    bend = e0 * (-60 * u + 180 * u2 - 120 * u3) / (span * span) + slope0 * (-36 * u + 96 * u2 - 60 * u3) / span
    bend = bend + bend0 * 0.5 * (2 - 18 * u + 36 * u2 - 20 * u3)
    after = x >= span
    before = x < 0
    return (np.where(after, 0.0, value), np.where(after | before, 0.0, slope), np.where(after | before, 0.0, bend))


def bump_profile(
    bumps: Sequence[Tuple[float, float, float]], ramp_length: float
) -> Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Lateral target profile ``s -> (offset [m], slope, second derivative [1/m])`` of nudges.

    Each bump ``(start, end, offset)`` [m] rises with a smoothstep over ``ramp_length`` [m] from ``start``, holds
    ``offset`` until ``end`` and falls back over ``ramp_length``; where bumps overlap the larger offset wins.
    """

    def profile(s: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        offset = np.zeros_like(s, dtype=np.float64)
        slope = np.zeros_like(offset)
        bend = np.zeros_like(offset)
        for start, end, value in bumps:
            rise = np.clip((s - start) / ramp_length, 0.0, 1.0)
            fall = np.clip((end + ramp_length - s) / ramp_length, 0.0, 1.0)
            up, down = rise * rise * (3 - 2 * rise), fall * fall * (3 - 2 * fall)
            rising = up < down
            shape = np.where(rising, up, down)
            grad = np.where(rising, 6 * rise * (1 - rise), -6 * fall * (1 - fall)) / ramp_length
            inside = np.where(rising, (rise > 0) & (rise < 1), (fall > 0) & (fall < 1))
            curve = np.where(inside, np.where(rising, 6 - 12 * rise, 6 - 12 * fall) / ramp_length**2, 0.0)
            replace = np.abs(value * shape) > np.abs(offset)
            offset = np.where(replace, value * shape, offset)
            slope = np.where(replace, value * grad, slope)
            bend = np.where(replace, value * curve, bend)
        return offset, slope, bend

    return profile
