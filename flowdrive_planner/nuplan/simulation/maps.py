"""Devkit map -> :class:`~flowdrive_planner.scene.MapView`: :class:`MapConverter`.

Each step queries the devkit map around the ego rear axle for lanes and lane connectors (centre, left and right
boundary discrete paths, polygon, speed limit, roadblock id, successors and predecessors) and for the drivable
surface (roadblock, roadblock-connector and car-park polygons). Converted :class:`Lane` objects are cached per map
object id, and the whole :class:`MapView` (with its STRtree and resampled polylines) is reused while the set of
objects in the query window does not change, which is most steps.
"""

from __future__ import annotations

import logging
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
from nuplan.common.actor_state.state_representation import Point2D
from nuplan.common.maps.abstract_map import AbstractMap
from nuplan.common.maps.maps_datatypes import SemanticMapLayer
from shapely.geometry import Polygon

from flowdrive_planner.scene import Lane, MapView

__all__ = ["MapConverter", "lane_from_devkit"]

LOG = logging.getLogger(__name__)

LANE_LAYERS = (SemanticMapLayer.LANE, SemanticMapLayer.LANE_CONNECTOR)
AREA_LAYERS = (SemanticMapLayer.ROADBLOCK, SemanticMapLayer.ROADBLOCK_CONNECTOR, SemanticMapLayer.CARPARK_AREA)


def _path_points(path: Any) -> np.ndarray:
    """``[P, 2]`` points of a devkit polyline map object (its ``discrete_path`` of StateSE2)."""
    return np.array([[state.x, state.y] for state in path.discrete_path], dtype=np.float64).reshape(-1, 2)


def _edge_ids(edges: Any) -> Tuple[str, ...]:
    return tuple(str(edge.id) for edge in (edges or ()))


def lane_from_devkit(lane: Any, is_connector: bool) -> Optional[Lane]:
    """Our :class:`Lane` for a devkit lane or lane connector; None (with a debug log) if its geometry is unusable.

    The devkit polygon is kept when it is a valid :class:`Polygon`; otherwise the lane builds one from its
    boundaries. ``speed_limit_mps`` None stays None.
    """
    try:
        polygon = lane.polygon
        if not isinstance(polygon, Polygon) or polygon.is_empty or not polygon.is_valid:
            polygon = None
        limit = lane.speed_limit_mps
        if limit is not None and not (np.isfinite(limit) and limit >= 0):
            limit = None
        return Lane(
            id=str(lane.id),
            centerline=_path_points(lane.baseline_path),
            left_boundary=_path_points(lane.left_boundary),
            right_boundary=_path_points(lane.right_boundary),
            roadblock_id=str(lane.get_roadblock_id()),
            speed_limit_mps=limit,
            successors=_edge_ids(lane.outgoing_edges),
            predecessors=_edge_ids(lane.incoming_edges),
            is_connector=is_connector,
            polygon=polygon,
        )
    except (ValueError, AttributeError, TypeError) as error:
        LOG.debug("skipping map object %s: %s", getattr(lane, "id", "?"), error)
        return None


class MapConverter:
    """Builds the :class:`MapView` around a point of one devkit map (make one per scenario).

    Args:
        radius_m: half-size [m] of the square query window (the devkit's proximal query); use at least the
            feature path's map radius.
        drivable_area: also convert the drivable polygons (roadblocks, connectors, car parks).
    """

    def __init__(self, radius_m: float = 100.0, drivable_area: bool = True) -> None:
        if not radius_m > 0:
            raise ValueError(f"MapConverter.radius_m: expected > 0, got {radius_m!r}")
        self.radius_m = float(radius_m)
        self.drivable_area = bool(drivable_area)
        self._lanes: Dict[Tuple[str, str], Optional[Lane]] = {}
        self._areas: Dict[Tuple[int, str], Optional[Polygon]] = {}
        self._key: Optional[Tuple[Any, ...]] = None
        self._view: Optional[MapView] = None

    def clear(self) -> None:
        """Drop every cached object (call when the map changes)."""
        self._lanes.clear()
        self._areas.clear()
        self._key, self._view = None, None

    def map_view(self, map_api: AbstractMap, x: float, y: float) -> MapView:
        """The lanes, connectors and drivable polygons within the window around ``(x, y)`` [m]."""
        layers: List[SemanticMapLayer] = list(LANE_LAYERS) + (list(AREA_LAYERS) if self.drivable_area else [])
        objects = map_api.get_proximal_map_objects(Point2D(float(x), float(y)), self.radius_m, layers)
        lane_objects = [(layer, obj) for layer in LANE_LAYERS for obj in objects.get(layer, [])]
        area_objects = [(layer, obj) for layer in layers[len(LANE_LAYERS) :] for obj in objects.get(layer, [])]
        key = (
            getattr(map_api, "map_name", None),
            tuple((int(layer), str(obj.id)) for layer, obj in lane_objects),
            tuple((int(layer), str(obj.id)) for layer, obj in area_objects),
        )
        if key == self._key and self._view is not None:
            return self._view
        lanes: List[Lane] = []
        seen = set()
        for layer, obj in lane_objects:
            cache_key = (layer.name, str(obj.id))
            if cache_key not in self._lanes:
                self._lanes[cache_key] = lane_from_devkit(obj, layer == SemanticMapLayer.LANE_CONNECTOR)
            lane = self._lanes[cache_key]
            if lane is None or lane.id in seen:
                continue
            seen.add(lane.id)
            lanes.append(lane)
        areas: List[Polygon] = []
        for layer, obj in area_objects:
            cache_key = (int(layer), str(obj.id))
            if cache_key not in self._areas:
                polygon = getattr(obj, "polygon", None)
                self._areas[cache_key] = polygon if isinstance(polygon, Polygon) and not polygon.is_empty else None
            polygon = self._areas[cache_key]
            if polygon is not None:
                areas.append(polygon)
        self._key, self._view = key, MapView(tuple(lanes), tuple(areas))
        return self._view
