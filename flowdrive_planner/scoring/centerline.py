"""Route centreline: the starting lane, a shortest-path search over the route lanes, and progress along it.

The route is the scene's roadblock list; its lanes are the map lanes whose roadblock is on it. From the lane ego
is driving in, a Dijkstra search (edge cost = lane length) follows lane successors through route lanes only, to a
lane of the last route roadblock within ``search_depth`` roadblocks; if none is reachable, the deepest path found
(cheapest among equally deep ones) is used. The centreline concatenates the lanes' baselines.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np
import shapely
from shapely.geometry import LineString, Point

from flowdrive_planner.geometry import polyline_lengths, wrap_angle
from flowdrive_planner.scene import Lane, Scene

__all__ = ["RouteCenterline", "route_centerline", "route_lanes", "starting_lane"]


@dataclass(frozen=True, eq=False)
class RouteCenterline:
    """The route centreline.

    Attributes:
        lane_ids: lanes along the path, in driving order.
        points: ``[P, 2]`` concatenated baselines [m].
        reached_goal: True if the path ends in the last roadblock of the search window.
    """

    lane_ids: Tuple[str, ...]
    points: np.ndarray
    reached_goal: bool

    @property
    def length(self) -> float:
        """Arc length [m]."""
        return float(polyline_lengths(self.points)[-1])

    def project(self, points: np.ndarray) -> np.ndarray:
        """Arc length [m] of the closest centreline point to each of ``points`` ``[N, 2]``."""
        return np.asarray(shapely.line_locate_point(LineString(self.points), shapely.points(points)))


def _unique(ids: Tuple[str, ...]) -> List[str]:
    seen: Dict[str, None] = {}
    for item in ids:
        seen.setdefault(item, None)
    return list(seen)


def route_lanes(scene: Scene) -> Dict[str, Lane]:
    """The map lanes (and connectors) whose roadblock is on the route, by id."""
    route = set(scene.route_roadblock_ids)
    return {lane.id: lane for lane in scene.map.lanes if lane.roadblock_id in route}


def _lane_heading_at(lane: Lane, point: np.ndarray) -> float:
    """Heading [rad] of the lane baseline segment nearest to ``point``."""
    nearest = int(np.argmin(np.linalg.norm(lane.centerline - point, axis=1)))
    start = min(nearest, len(lane.centerline) - 2)
    delta = lane.centerline[start + 1] - lane.centerline[start]
    return float(np.arctan2(delta[1], delta[0]))


def starting_lane(scene: Scene) -> Optional[str]:
    """The route lane ego drives in, or None without route lanes.

    First choice: route lanes containing the rear axle, the one best aligned with ego's heading. Otherwise the
    route lane containing the box centre, else the route lane closest to the rear axle.
    """
    lanes = route_lanes(scene)
    if not lanes:
        return None
    pose = scene.ego.pose
    vehicle = scene.ego.vehicle
    axle = Point(pose[0], pose[1])
    containing = [lane for lane in lanes.values() if lane.polygon is not None and lane.polygon.contains(axle)]
    if containing:
        errors = [abs(float(wrap_angle(_lane_heading_at(lane, pose[:2]) - pose[2]))) for lane in containing]
        return containing[int(np.argmin(errors))].id
    centre = Point(
        pose[0] + vehicle.rear_axle_to_center * np.cos(pose[2]), pose[1] + vehicle.rear_axle_to_center * np.sin(pose[2])
    )
    for lane in lanes.values():
        if lane.polygon is not None and lane.polygon.contains(centre):
            return lane.id
    distances = [lane.polygon.distance(axle) if lane.polygon is not None else np.inf for lane in lanes.values()]
    return list(lanes)[int(np.argmin(distances))]


def _shortest_path(start: str, lanes: Dict[str, Lane], target_roadblock: str) -> Tuple[List[str], bool]:
    """Dijkstra from ``start`` to any lane of ``target_roadblock`` through ``lanes`` (cost: lane length)."""
    lengths = {lane_id: float(polyline_lengths(lane.centerline)[-1]) for lane_id, lane in lanes.items()}
    parent: Dict[str, Optional[str]] = {start: None}
    best = {start: 0.0}
    depth = {start: 1}
    expanded: Dict[str, Tuple[int, float]] = {}
    queue: List[Tuple[float, int, str]] = [(0.0, 0, start)]
    order = 1
    while queue:
        cost, _, lane_id = heapq.heappop(queue)
        if lane_id in expanded or cost > best[lane_id]:
            continue
        if lanes[lane_id].roadblock_id == target_roadblock:
            return _backtrack(lane_id, parent), True
        expanded[lane_id] = (depth[lane_id], cost)
        for successor in lanes[lane_id].successors:
            if successor not in lanes or successor in expanded:
                continue
            candidate = cost + lengths[successor]
            if candidate < best.get(successor, np.inf):
                best[successor], parent[successor], depth[successor] = candidate, lane_id, depth[lane_id] + 1
                heapq.heappush(queue, (candidate, order, successor))
                order += 1
    deepest = max(item[0] for item in expanded.values())
    end = min((item[1], lane_id) for lane_id, item in expanded.items() if item[0] == deepest)[1]
    return _backtrack(end, parent), False


def _backtrack(end: str, parent: Dict[str, Optional[str]]) -> List[str]:
    path: List[str] = []
    current: Optional[str] = end
    while current is not None:
        path.append(current)
        current = parent[current]
    return path[::-1]


def route_centerline(scene: Scene, search_depth: int = 30) -> Optional[RouteCenterline]:
    """The route centreline from the starting lane, or None when the scene has no route lane."""
    lanes = route_lanes(scene)
    start = starting_lane(scene)
    if start is None:
        return None
    route = _unique(scene.route_roadblock_ids)
    first = route.index(lanes[start].roadblock_id)
    target = route[first : first + search_depth][-1]
    path, reached = _shortest_path(start, lanes, target)
    points = np.concatenate([lanes[lane_id].centerline for lane_id in path])
    return RouteCenterline(tuple(path), points, reached)
