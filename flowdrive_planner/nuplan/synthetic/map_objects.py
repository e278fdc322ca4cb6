"""Devkit map objects over the embedded world's lanes, blocks and areas.

The objects ask their map for the lane graph through :class:`MapObjectOwner`, which
:class:`~flowdrive_planner.nuplan.synthetic.map.SyntheticMap` implements; this module does not import the map.
"""

from __future__ import annotations

import math
from typing import AbstractSet, Any, Dict, List, Optional, Protocol, Sequence, Tuple

import numpy as np
from nuplan.common.actor_state.state_representation import Point2D, StateSE2
from nuplan.common.maps.abstract_map_objects import (
    GraphEdgeMapObject,
    Intersection,
    Lane,
    LaneConnector,
    LaneGraphEdgeMapObject,
    PolygonMapObject,
    PolylineMapObject,
    RoadBlockGraphEdgeMapObject,
    StopLine,
)
from nuplan.common.maps.maps_datatypes import IntersectionType, LaneConnectorType
from shapely.geometry import LineString, Point, Polygon

from flowdrive_planner.map_view import Lane as OurLane
from flowdrive_planner.world.synthetic.road_network import RoadNetwork

__all__ = [
    "BLOCK_MARGIN_M",
    "MapObjectOwner",
    "SyntheticArea",
    "SyntheticBlock",
    "SyntheticIntersection",
    "SyntheticLane",
    "SyntheticLaneConnector",
    "SyntheticPolyline",
]

BLOCK_MARGIN_M = 1.0  # [m] drivable surface this close to a block's lanes belongs to the block
_TURNS = {"straight": LaneConnectorType.STRAIGHT, "left": LaneConnectorType.LEFT, "right": LaneConnectorType.RIGHT}


class MapObjectOwner(Protocol):
    """What a map object asks of the map that owns it (ids are our lane / roadblock ids unless named devkit)."""

    @property
    def road_network(self) -> RoadNetwork:
        """The network the objects describe."""

    @property
    def signalled(self) -> AbstractSet[str]:
        """Our ids of the lanes with a traffic light."""

    def devkit_id(self, source_id: str) -> str:
        """The devkit id of our lane or roadblock id."""

    def source_id(self, devkit_id: str) -> str:
        """Our lane or roadblock id of a devkit id."""

    def has_lane(self, source_id: str) -> bool:
        """Whether our lane id is in the network."""

    def lane_object(self, source_id: str) -> LaneGraphEdgeMapObject:
        """The devkit lane / lane connector of our lane id."""

    def block_object(self, source_id: str) -> SyntheticBlock:
        """The devkit roadblock / roadblock connector of our roadblock id."""


class SyntheticPolyline(PolylineMapObject):
    """A polyline (``[P, 2]`` points [m]) with segment headings and finite-difference curvature."""

    def __init__(self, path_id: str, points: np.ndarray) -> None:
        super().__init__(path_id)
        self._points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self._line = LineString(self._points)
        deltas = np.diff(self._points, axis=0)
        headings = np.arctan2(deltas[:, 1], deltas[:, 0])
        self._headings = np.concatenate([headings, headings[-1:]])
        self._arc = np.concatenate([[0.0], np.cumsum(np.hypot(deltas[:, 0], deltas[:, 1]))])
        turn = np.diff(np.unwrap(headings)) if len(headings) > 1 else np.zeros(0)
        spans = 0.5 * (self._arc[2:] - self._arc[:-2])
        curvature = np.divide(turn, spans, out=np.zeros_like(turn), where=spans > 1e-9)
        self._curvature = np.concatenate(
            [[curvature[0] if len(curvature) else 0.0], curvature, [curvature[-1] if len(curvature) else 0.0]]
        )

    @property
    def points(self) -> np.ndarray:
        """``[P, 2]`` points [m]."""
        return self._points

    @property
    def linestring(self) -> LineString:
        return self._line

    @property
    def length(self) -> float:
        return float(self._line.length)

    @property
    def discrete_path(self) -> List[StateSE2]:
        return [StateSE2(float(x), float(y), float(h)) for (x, y), h in zip(self._points, self._headings)]

    def get_nearest_arc_length_from_position(self, point: Point2D) -> float:
        return float(self._line.project(Point(point.x, point.y)))

    def get_nearest_pose_from_position(self, point: Point2D) -> StateSE2:
        arc = self.get_nearest_arc_length_from_position(point)
        nearest = self._line.interpolate(arc)
        index = int(np.clip(np.searchsorted(self._arc, arc, side="right") - 1, 0, len(self._points) - 1))
        return StateSE2(float(nearest.x), float(nearest.y), float(self._headings[index]))

    def get_curvature_at_arc_length(self, arc_length: float) -> float:
        return float(np.interp(arc_length, self._arc, self._curvature))


class _LaneMixin:
    """The lane-graph behaviour shared by :class:`SyntheticLane` and :class:`SyntheticLaneConnector`."""

    id: str
    world: MapObjectOwner
    source: OurLane

    def _setup(self, lane: OurLane, world: MapObjectOwner) -> None:
        self.source = lane
        self.world = world
        self._polygon = lane.polygon if lane.polygon is not None else Polygon()
        self._baseline = SyntheticPolyline(self.id, lane.centerline)
        self._left = SyntheticPolyline(self.id, lane.left_boundary)
        self._right = SyntheticPolyline(self.id, lane.right_boundary)

    def _lanes(self, ids: Sequence[str]) -> List[LaneGraphEdgeMapObject]:
        return [self.world.lane_object(i) for i in ids if self.world.has_lane(i)]

    @property
    def polygon(self) -> Polygon:
        return self._polygon

    @property
    def incoming_edges(self) -> List[LaneGraphEdgeMapObject]:
        return self._lanes(self.source.predecessors)

    @property
    def outgoing_edges(self) -> List[LaneGraphEdgeMapObject]:
        return self._lanes(self.source.successors)

    @property
    def parallel_edges(self) -> List[GraphEdgeMapObject]:
        return [lane for lane in self.parent().interior_edges if lane.id != self.id]

    @property
    def baseline_path(self) -> PolylineMapObject:
        return self._baseline

    @property
    def left_boundary(self) -> PolylineMapObject:
        return self._left

    @property
    def right_boundary(self) -> PolylineMapObject:
        return self._right

    @property
    def speed_limit_mps(self) -> Optional[float]:
        return self.source.speed_limit_mps

    def get_roadblock_id(self) -> str:
        return self.world.devkit_id(self.source.roadblock_id)

    def parent(self) -> RoadBlockGraphEdgeMapObject:
        return self.world.block_object(self.source.roadblock_id)

    def has_traffic_lights(self) -> bool:
        return self.source.id in self.world.signalled

    @property
    def stop_lines(self) -> List[StopLine]:
        return []

    def _neighbor(self, table: Dict[str, str]) -> Optional[LaneGraphEdgeMapObject]:
        other = table.get(self.source.id)
        return self.world.lane_object(other) if other is not None and self.world.has_lane(other) else None

    def is_left_of(self, other: Any) -> bool:
        return self.world.road_network.left_neighbor.get(self.world.source_id(str(other.id))) == self.source.id

    def is_right_of(self, other: Any) -> bool:
        return self.world.road_network.right_neighbor.get(self.world.source_id(str(other.id))) == self.source.id

    @property
    def adjacent_edges(self) -> Tuple[Optional[LaneGraphEdgeMapObject], Optional[LaneGraphEdgeMapObject]]:
        road_network = self.world.road_network
        return self._neighbor(dict(road_network.left_neighbor)), self._neighbor(dict(road_network.right_neighbor))

    def get_width_left_right(self, point: Point2D, include_outside: bool = False) -> Tuple[float, float]:
        here = Point(point.x, point.y)
        if not include_outside and not self._polygon.intersects(here):
            return math.nan, math.nan
        return float(self._left.linestring.distance(here)), float(self._right.linestring.distance(here))

    def oriented_distance(self, point: Point2D) -> float:
        return float(self._polygon.distance(Point(point.x, point.y)))


class SyntheticLane(_LaneMixin, Lane):
    """A lane of the synthetic network (devkit ``Lane``)."""

    def __init__(self, devkit_id: str, lane: OurLane, world: MapObjectOwner) -> None:
        Lane.__init__(self, devkit_id)
        self._setup(lane, world)

    def index(self) -> int:
        return [lane.id for lane in self.parent().interior_edges].index(self.id)


class SyntheticLaneConnector(_LaneMixin, LaneConnector):
    """A lane connector of the synthetic network (devkit ``LaneConnector``)."""

    def __init__(self, devkit_id: str, lane: OurLane, world: MapObjectOwner) -> None:
        LaneConnector.__init__(self, devkit_id)
        self._setup(lane, world)

    @property
    def turn_type(self) -> LaneConnectorType:
        return _TURNS.get(self.world.road_network.movements.get(self.source.id, "straight"), LaneConnectorType.STRAIGHT)


class SyntheticBlock(RoadBlockGraphEdgeMapObject):
    """A roadblock or roadblock connector: the lanes of one ``roadblock_id``."""

    def __init__(
        self, devkit_id: str, source_id: str, lane_ids: Sequence[str], polygon: Polygon, world: MapObjectOwner
    ) -> None:
        super().__init__(devkit_id)
        self.source_id = source_id
        self.lane_ids = tuple(lane_ids)
        self.world = world
        self._polygon = polygon

    @property
    def polygon(self) -> Polygon:
        return self._polygon

    def _blocks(self, lane_ids: Sequence[str]) -> List[RoadBlockGraphEdgeMapObject]:
        blocks = dict.fromkeys(self.world.road_network.lane(i).roadblock_id for i in lane_ids if self.world.has_lane(i))
        return [self.world.block_object(b) for b in blocks if b != self.source_id]

    @property
    def incoming_edges(self) -> List[RoadBlockGraphEdgeMapObject]:
        return self._blocks([p for i in self.lane_ids for p in self.world.road_network.lane(i).predecessors])

    @property
    def outgoing_edges(self) -> List[RoadBlockGraphEdgeMapObject]:
        return self._blocks([s for i in self.lane_ids for s in self.world.road_network.lane(i).successors])

    @property
    def parallel_edges(self) -> List[GraphEdgeMapObject]:
        return []

    @property
    def interior_edges(self) -> List[LaneGraphEdgeMapObject]:
        return [self.world.lane_object(i) for i in self.lane_ids]

    @property
    def children_stop_lines(self) -> List[StopLine]:
        return []

    def intersection(self) -> Optional[Intersection]:
        return None


class SyntheticArea(PolygonMapObject):
    """A plain polygon map object (drivable area, crosswalk, car park)."""

    def __init__(self, object_id: str, polygon: Polygon) -> None:
        super().__init__(object_id)
        self._polygon = polygon

    @property
    def polygon(self) -> Polygon:
        return self._polygon


class SyntheticIntersection(Intersection):
    """An intersection surface (signalised when any connector on it has a light)."""

    def __init__(
        self, object_id: str, polygon: Polygon, blocks: Sequence[RoadBlockGraphEdgeMapObject], signalled: bool
    ) -> None:
        super().__init__(object_id, IntersectionType.TRAFFIC_LIGHT if signalled else IntersectionType.DEFAULT)
        self._polygon = polygon
        self._blocks = list(blocks)
        self._signalled = signalled

    @property
    def polygon(self) -> Polygon:
        return self._polygon

    @property
    def interior_edges(self) -> List[RoadBlockGraphEdgeMapObject]:
        return list(self._blocks)

    @property
    def incoming_edges(self) -> List[Lane]:
        return []

    @property
    def is_signaled(self) -> bool:
        return self._signalled
