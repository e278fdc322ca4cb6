"""Lane, route-lane and lane side features in the ego frame (map query, ranking, route pruning)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import AbstractSet, List, Sequence

import numpy as np

from flowdrive_planner.features.config import FeatureConfig
from flowdrive_planner.features.layout import LaneChannel
from flowdrive_planner.geometry import global_to_local_points
from flowdrive_planner.scene import MapView, TrafficLights, TrafficLightStatus

__all__ = ["LaneFeatures", "lane_features", "prune_route", "select_lanes"]

# Endpoint tolerance [m] of the official lanes_is_route matching (first and last centre point).
_OFFICIAL_ROUTE_MATCH_M = 0.2


@dataclass(frozen=True, eq=False)
class LaneFeatures:
    """Map features of one sample (numpy, ego frame); padding rows are zero.

    Attributes:
        lanes: ``[Nl, P, 12]`` float32, :class:`LaneChannel`.
        lanes_speed_limit: ``[Nl, 1]`` float32 [m/s], 0 where absent.
        lanes_has_speed_limit: ``[Nl, 1]`` bool.
        lanes_is_route: ``[Nl, 1]`` int64, 1 for on-route lanes.
        route_lanes: ``[Nr, P, 12]`` float32, the on-route rows of ``lanes`` in lane order.
        route_lanes_speed_limit: ``[Nr, 1]`` float32 [m/s].
        route_lanes_has_speed_limit: ``[Nr, 1]`` bool.
        lane_indices: ``[k]`` int64 indices into ``MapView.lanes`` of the ``k <= Nl`` filled rows.
    """

    lanes: np.ndarray
    lanes_speed_limit: np.ndarray
    lanes_has_speed_limit: np.ndarray
    lanes_is_route: np.ndarray
    route_lanes: np.ndarray
    route_lanes_speed_limit: np.ndarray
    route_lanes_has_speed_limit: np.ndarray
    lane_indices: np.ndarray


def prune_route(route_roadblock_ids: Sequence[str], present: AbstractSet[str]) -> List[str]:
    """The first connected run of the route inside the query: walking the route in order, ids are collected from
    the first one in ``present`` up to (excluding) the next one that is not in ``present``."""
    pruned: List[str] = []
    for roadblock_id in route_roadblock_ids:
        if roadblock_id in present:
            pruned.append(roadblock_id)
        elif pruned:
            break
    return pruned


def select_lanes(map_view: MapView, point: np.ndarray, config: FeatureConfig) -> np.ndarray:
    """Indices ``[k <= Nl]`` of the lanes whose polygon meets the ``map_radius`` disk around ``point`` [2],
    ranked by the minimum distance [m] of their centreline vertices to ``point``, nearest first."""
    candidates = map_view.lanes_within(point, config.map_radius)
    if candidates.shape[0] == 0:
        return candidates
    distances = map_view.min_centerline_distance(candidates, point)
    return candidates[np.argsort(distances, kind="stable")][: config.num_lanes]


def lane_features(
    map_view: MapView,
    traffic_lights: TrafficLights,
    route_roadblock_ids: Sequence[str],
    anchor: np.ndarray,
    config: FeatureConfig,
) -> LaneFeatures:
    """Build :class:`LaneFeatures` around the global ego rear-axle pose ``anchor`` [3].

    Polylines come from :meth:`MapView.resampled` (``lane_points`` points equally spaced in arc length, boundaries
    oriented like the centreline). The traffic-light one-hot of each lane is repeated on all its points. A lane is
    on-route if its roadblock is in :func:`prune_route` of the route against the roadblocks of the kept lanes.
    """
    num_lanes, num_points, num_route = config.num_lanes, config.lane_points, config.num_route_lanes
    lanes = np.zeros((num_lanes, num_points, len(LaneChannel)), dtype=np.float32)
    speed_limit = np.zeros((num_lanes, 1), dtype=np.float32)
    has_speed_limit = np.zeros((num_lanes, 1), dtype=bool)
    is_route = np.zeros((num_lanes, 1), dtype=np.int64)
    route_lanes = np.zeros((num_route, num_points, len(LaneChannel)), dtype=np.float32)
    route_speed_limit = np.zeros((num_route, 1), dtype=np.float32)
    route_has_speed_limit = np.zeros((num_route, 1), dtype=bool)

    kept = select_lanes(map_view, anchor[:2], config)
    count = kept.shape[0]
    if count:
        centre, left, right = map_view.resampled(num_points)
        local = global_to_local_points(np.stack([centre[kept], left[kept], right[kept]]), anchor)  # [3, k, P, 2]
        lanes[:count, :, LaneChannel.X : LaneChannel.Y + 1] = local[0]
        lanes[:count, :-1, LaneChannel.DX : LaneChannel.DY + 1] = np.diff(local[0], axis=1)
        lanes[:count, :, LaneChannel.LEFT_DX : LaneChannel.LEFT_DY + 1] = local[1] - local[0]
        lanes[:count, :, LaneChannel.RIGHT_DX : LaneChannel.RIGHT_DY + 1] = local[2] - local[0]
        selected = [map_view.lanes[i] for i in kept]
        lights = np.array([traffic_lights.status_of(lane.id) for lane in selected], dtype=np.int64)
        lanes[:count, :, LaneChannel.GREEN :] = np.eye(len(TrafficLightStatus), dtype=np.float32)[lights][:, None]
        limits = [lane.speed_limit_mps for lane in selected]
        speed_limit[:count, 0] = [0.0 if limit is None else limit for limit in limits]
        has_speed_limit[:count, 0] = [limit is not None for limit in limits]

        roadblocks = [lane.roadblock_id for lane in selected]
        pruned = set(prune_route(route_roadblock_ids, set(roadblocks)))
        on_route = np.array([roadblock in pruned for roadblock in roadblocks], dtype=bool)
        route_rows = np.flatnonzero(on_route)[:num_route]
        stored = route_rows.shape[0]
        route_lanes[:stored] = lanes[route_rows]
        route_speed_limit[:stored] = speed_limit[route_rows]
        route_has_speed_limit[:stored] = has_speed_limit[route_rows]
        if config.official_is_route:
            on_route = _matches_stored_route(lanes[:count], route_lanes[:stored])
        is_route[:count, 0] = on_route

    return LaneFeatures(
        lanes,
        speed_limit,
        has_speed_limit,
        is_route,
        route_lanes,
        route_speed_limit,
        route_has_speed_limit,
        kept.astype(np.int64),
    )


def _matches_stored_route(lanes: np.ndarray, route_lanes: np.ndarray) -> np.ndarray:
    """``[k]`` True where a lane's first and last centre points both lie within 0.2 m of those of one stored
    route lane (the official ``lanes_is_route`` rule)."""
    if route_lanes.shape[0] == 0:
        return np.zeros(lanes.shape[0], dtype=bool)
    xy = slice(LaneChannel.X, LaneChannel.Y + 1)
    first = np.linalg.norm(lanes[:, None, 0, xy] - route_lanes[None, :, 0, xy], axis=-1)
    last = np.linalg.norm(lanes[:, None, -1, xy] - route_lanes[None, :, -1, xy], axis=-1)
    return np.any((first < _OFFICIAL_ROUTE_MATCH_M) & (last < _OFFICIAL_ROUTE_MATCH_M), axis=1)
