"""A synthetic :class:`~flowdrive_planner.world.synthetic.road_network.RoadNetwork` as a devkit ``AbstractMap``:
:class:`SyntheticMap`.

Layers: LANE and LANE_CONNECTOR (our lanes, by ``is_connector``), ROADBLOCK and ROADBLOCK_CONNECTOR (our lanes grouped
by ``roadblock_id``; a block is a connector block when its lanes are connectors), INTERSECTION (the intersection
surfaces), CROSSWALK, CARPARK_AREA (pick-up/drop-off areas) and DRIVABLE_AREA (the network's drivable polygons).
There are no stop lines, stop signs or rasters.

Map-object ids are numeric strings, like nuPlan's (the devkit's ``TrafficLightStatusData`` keeps lane-connector ids
as ints): :meth:`SyntheticMap.devkit_id` and :meth:`SyntheticMap.source_id` translate between our ids and them.
A block polygon is the union of its lane polygons plus the drivable surface within 1 m of them (shoulders, curb
allowances), so the roadblock, connector and car-park polygons cover the drivable area like nuPlan's do.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import shapely
from nuplan.common.actor_state.state_representation import Point2D
from nuplan.common.maps.abstract_map import AbstractMap, MapObject
from nuplan.common.maps.abstract_map_objects import (
    LaneGraphEdgeMapObject,
    PolygonMapObject,
)
from nuplan.common.maps.maps_datatypes import RasterLayer, SemanticMapLayer
from shapely.geometry import Point, Polygon

from flowdrive_planner.nuplan.synthetic.map_objects import (
    BLOCK_MARGIN_M,
    SyntheticArea,
    SyntheticBlock,
    SyntheticIntersection,
    SyntheticLane,
    SyntheticLaneConnector,
)
from flowdrive_planner.world.synthetic.road_network import RoadNetwork

__all__ = ["SyntheticMap"]


class SyntheticMap(AbstractMap):
    """A devkit map over one synthetic road network (see the module docstring for the layers and ids).

    Args:
        road_network: the network (its ``map`` is the :class:`MapView` answered here).
        map_name: the name reported as ``map_name``.
    """

    def __init__(self, road_network: RoadNetwork, map_name: str = "synthetic") -> None:
        self.road_network = road_network
        self._name = str(map_name)
        view = road_network.map
        blocks: Dict[str, List[str]] = defaultdict(list)
        for lane in view.lanes:
            blocks[lane.roadblock_id].append(lane.id)
        self._ids: Dict[str, str] = {}
        self._sources: Dict[str, str] = {}
        for source in list(blocks) + [lane.id for lane in view.lanes]:
            self._register(source)
        self.signalled = frozenset(road_network.signals.lane_ids)
        self._lanes: Dict[str, LaneGraphEdgeMapObject] = {}
        for lane in view.lanes:
            cls = SyntheticLaneConnector if lane.is_connector else SyntheticLane
            self._lanes[lane.id] = cls(self._ids[lane.id], lane, self)
        drivable = shapely.union_all(list(view.drivable_area)) if view.drivable_area else Polygon()
        self._blocks: Dict[str, SyntheticBlock] = {}
        connector_blocks = set()
        for block_id, lane_ids in blocks.items():
            lanes_union = shapely.union_all([self._lanes[i].polygon for i in lane_ids])
            margin = shapely.intersection(lanes_union.buffer(BLOCK_MARGIN_M), drivable)
            polygon = _largest_polygon(shapely.union(lanes_union, margin))
            self._blocks[block_id] = SyntheticBlock(self._ids[block_id], block_id, lane_ids, polygon, self)
            if all(view.lane(i).is_connector for i in lane_ids):
                connector_blocks.add(block_id)
        counter = [len(self._ids)]

        def areas(polygons: Sequence[Polygon]) -> List[PolygonMapObject]:
            found: List[PolygonMapObject] = []
            for polygon in polygons:
                counter[0] += 1
                found.append(SyntheticArea(str(counter[0]), polygon))
            return found

        intersections: List[MapObject] = []
        for polygon in road_network.intersections:
            counter[0] += 1
            inside = [b for k, b in self._blocks.items() if k in connector_blocks and b.polygon.intersects(polygon)]
            signalled = any(i in self.signalled for b in inside for i in b.lane_ids)
            intersections.append(SyntheticIntersection(str(counter[0]), polygon, inside, signalled))
        lanes = [self._lanes[lane.id] for lane in view.lanes]
        self._layers: Dict[SemanticMapLayer, List[MapObject]] = {
            SemanticMapLayer.LANE: [lane for lane in lanes if isinstance(lane, SyntheticLane)],
            SemanticMapLayer.LANE_CONNECTOR: [lane for lane in lanes if isinstance(lane, SyntheticLaneConnector)],
            SemanticMapLayer.ROADBLOCK: [b for k, b in self._blocks.items() if k not in connector_blocks],
            SemanticMapLayer.ROADBLOCK_CONNECTOR: [b for k, b in self._blocks.items() if k in connector_blocks],
            SemanticMapLayer.INTERSECTION: intersections,
            SemanticMapLayer.CROSSWALK: list(areas(road_network.crosswalks)),
            SemanticMapLayer.CARPARK_AREA: list(areas(road_network.pickup_dropoff)),
            SemanticMapLayer.DRIVABLE_AREA: list(areas(view.drivable_area)),
        }
        self._trees = {
            layer: shapely.STRtree([_geometry(obj) for obj in objects]) for layer, objects in self._layers.items()
        }
        self._by_id = {layer: {str(obj.id): obj for obj in objects} for layer, objects in self._layers.items()}

    def _register(self, source: str) -> None:
        if source not in self._ids:
            devkit_id = str(len(self._ids) + 1)
            self._ids[source] = devkit_id
            self._sources[devkit_id] = source

    # --- id translation -------------------------------------------------------------------------------------------
    def devkit_id(self, source_id: str) -> str:
        """The devkit id of our lane or roadblock id ``source_id``."""
        try:
            return self._ids[source_id]
        except KeyError:
            raise ValueError(f"SyntheticMap.devkit_id: no lane or roadblock {source_id!r} in the network") from None

    def source_id(self, devkit_id: str) -> str:
        """Our lane or roadblock id of devkit id ``devkit_id`` (unknown ids are returned unchanged)."""
        return self._sources.get(str(devkit_id), str(devkit_id))

    def has_lane(self, source_id: str) -> bool:
        """Whether our lane id ``source_id`` is in the network."""
        return source_id in self._lanes

    def lane_object(self, source_id: str) -> LaneGraphEdgeMapObject:
        """The devkit lane / lane connector of our lane id."""
        return self._lanes[source_id]

    def block_object(self, source_id: str) -> SyntheticBlock:
        """The devkit roadblock / roadblock connector of our roadblock id."""
        return self._blocks[source_id]

    # --- AbstractMap ----------------------------------------------------------------------------------------------
    @property
    def map_name(self) -> str:
        return self._name

    def get_available_map_objects(self) -> List[SemanticMapLayer]:
        return list(self._layers)

    def get_available_raster_layers(self) -> List[SemanticMapLayer]:
        return []

    def get_raster_map_layer(self, layer: SemanticMapLayer) -> RasterLayer:
        raise NotImplementedError(f"SyntheticMap.get_raster_map_layer: the synthetic map has no raster ({layer})")

    def get_raster_map(self, layers: List[SemanticMapLayer]) -> Any:
        raise NotImplementedError(f"SyntheticMap.get_raster_map: the synthetic map has no raster ({layers})")

    def initialize_all_layers(self) -> None:
        return None

    def _query(self, layer: SemanticMapLayer, geometry: Any, predicate: str) -> List[MapObject]:
        if layer not in self._layers:
            return []
        hits = np.sort(self._trees[layer].query(geometry, predicate=predicate))
        return [self._layers[layer][int(i)] for i in hits]

    def get_all_map_objects(self, point: Point2D, layer: SemanticMapLayer) -> List[MapObject]:
        return self._query(layer, Point(point.x, point.y), "intersects")

    def get_one_map_object(self, point: Point2D, layer: SemanticMapLayer) -> Optional[MapObject]:
        objects = self.get_all_map_objects(point, layer)
        return objects[0] if objects else None

    def is_in_layer(self, point: Point2D, layer: SemanticMapLayer) -> bool:
        return bool(self.get_all_map_objects(point, layer))

    def get_proximal_map_objects(
        self, point: Point2D, radius: float, layers: List[SemanticMapLayer]
    ) -> Dict[SemanticMapLayer, List[MapObject]]:
        window = shapely.box(point.x - radius, point.y - radius, point.x + radius, point.y + radius)
        return {layer: self._query(layer, window, "intersects") for layer in layers}

    def get_map_object(self, object_id: str, layer: SemanticMapLayer) -> Optional[MapObject]:
        return self._by_id.get(layer, {}).get(str(object_id))

    def get_distance_to_nearest_map_object(
        self, point: Point2D, layer: SemanticMapLayer
    ) -> Tuple[Optional[str], Optional[float]]:
        objects = self._layers.get(layer, [])
        if not objects:
            return None, None
        here = Point(point.x, point.y)
        index = int(self._trees[layer].nearest(here))
        return str(objects[index].id), float(_geometry(objects[index]).distance(here))

    def get_distance_to_nearest_raster_layer(self, point: Point2D, layer: SemanticMapLayer) -> float:
        raise NotImplementedError(f"SyntheticMap.get_distance_to_nearest_raster_layer: no raster ({layer})")

    def get_distances_matrix_to_nearest_map_object(
        self, points: List[Point2D], layer: SemanticMapLayer
    ) -> Optional[np.ndarray]:
        objects = self._layers.get(layer, [])
        if not objects:
            return None
        union = shapely.union_all([_geometry(obj) for obj in objects])
        return np.array([union.distance(Point(p.x, p.y)) for p in points], dtype=np.float64)


def _geometry(obj: Any) -> Any:
    return obj.polygon


def _largest_polygon(geometry: Any) -> Polygon:
    if isinstance(geometry, Polygon):
        return geometry
    parts = [g for g in getattr(geometry, "geoms", []) if isinstance(g, Polygon)]
    return max(parts, key=lambda g: g.area) if parts else Polygon()
