"""The synthetic road road_network: a :class:`~flowdrive_planner.scene.MapView` plus what the scene map does not carry
(crosswalks, pick-up/drop-off areas, intersections, signal plans, lane neighbours), and the builder both the road
and the intersection generators fill.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import shapely
from shapely.geometry import Polygon

from flowdrive_planner.scene import Lane, MapView
from flowdrive_planner.world.synthetic.path import ReferencePath
from flowdrive_planner.world.synthetic.signals import SignalPlan

__all__ = ["LaneSpec", "MapBuilder", "RoadNetwork", "offset_polyline"]

PATH_SPACING_M = 0.5  # arc-length step [m] of the reference paths built from lane sequences


def offset_polyline(points: np.ndarray, headings: np.ndarray, offset: float) -> np.ndarray:
    """Points ``[P, 2]`` shifted by ``offset`` [m] along the left normal of ``headings`` ``[P]`` (right if < 0)."""
    normal = np.stack([-np.sin(headings), np.cos(headings)], -1)
    return points + offset * normal


@dataclass
class LaneSpec:
    """A lane under construction (mutable; links are filled in before the :class:`Lane` is built)."""

    id: str
    centerline: np.ndarray
    left_boundary: np.ndarray
    right_boundary: np.ndarray
    roadblock_id: str
    width: float
    speed_limit_mps: Optional[float]
    is_connector: bool = False
    movement: Optional[str] = None  # "straight" | "left" | "right" for connectors
    successors: List[str] = field(default_factory=list)
    predecessors: List[str] = field(default_factory=list)


@dataclass(frozen=True, eq=False)
class RoadNetwork:
    """A generated road layout.

    Attributes:
        kind: layout family ("straight", "curved", "four_way", "t_junction").
        map: lanes, connectors and drivable area (roadblocks, intersection surfaces, pick-up/drop-off areas).
        crosswalks: crosswalk polygons.
        pickup_dropoff: pick-up/drop-off (car-park like) polygons, also part of ``map.drivable_area``.
        intersections: intersection surfaces.
        signals: the signal plan of the connectors (empty where there is no signal).
        left_neighbor / right_neighbor: lane id -> adjacent lane id with the same direction.
        lane_widths: lane id -> width [m].
        movements: connector id -> "straight" | "left" | "right".
    """

    kind: str
    map: MapView
    crosswalks: Tuple[Polygon, ...] = ()
    pickup_dropoff: Tuple[Polygon, ...] = ()
    intersections: Tuple[Polygon, ...] = ()
    signals: SignalPlan = field(default_factory=SignalPlan)
    left_neighbor: Mapping[str, str] = field(default_factory=dict)
    right_neighbor: Mapping[str, str] = field(default_factory=dict)
    lane_widths: Mapping[str, float] = field(default_factory=dict)
    movements: Mapping[str, str] = field(default_factory=dict)
    _paths: Dict[Tuple[str, ...], ReferencePath] = field(default_factory=dict, init=False, repr=False)
    _drivable: List[object] = field(default_factory=list, init=False, repr=False)

    def lane(self, lane_id: str) -> Lane:
        """The lane or connector ``lane_id``."""
        return self.map.lane(lane_id)

    def path(self, lane_ids: Sequence[str]) -> ReferencePath:
        """The reference path through the centrelines of ``lane_ids`` (consecutive lanes must be linked; cached)."""
        key = tuple(lane_ids)
        if not key:
            raise ValueError("RoadNetwork.path: expected at least one lane id, got none")
        if key not in self._paths:
            pieces = []
            for index, lane_id in enumerate(key):
                lane = self.lane(lane_id)
                if index and lane_id not in self.lane(key[index - 1]).successors:
                    raise ValueError(f"RoadNetwork.path: lane {lane_id!r} is not a successor of {key[index - 1]!r}")
                pieces.append(lane.centerline if index == 0 else lane.centerline[1:])
            self._paths[key] = ReferencePath.from_polyline(np.concatenate(pieces), PATH_SPACING_M)
        return self._paths[key]

    def drivable_union(self) -> object:
        """The union of the drivable-area polygons (shapely geometry, prepared, cached)."""
        if not self._drivable:
            union = shapely.union_all(list(self.map.drivable_area))
            shapely.prepare(union)
            self._drivable.append(union)
        return self._drivable[0]

    def roadblocks_of(self, lane_ids: Sequence[str]) -> Tuple[str, ...]:
        """Roadblock ids of ``lane_ids`` in order, consecutive duplicates removed."""
        roadblocks: List[str] = []
        for lane_id in lane_ids:
            roadblock = self.lane(lane_id).roadblock_id
            if not roadblocks or roadblocks[-1] != roadblock:
                roadblocks.append(roadblock)
        return tuple(roadblocks)

    def successors_by_movement(self, lane_id: str) -> Dict[str, str]:
        """Movement -> successor id; plain lanes map to "straight"."""
        result: Dict[str, str] = {}
        for successor in self.lane(lane_id).successors:
            result.setdefault(self.movements.get(successor, "straight"), successor)
        return result


class MapBuilder:
    """Collects lanes, links and areas, then builds a :class:`RoadNetwork`."""

    def __init__(self) -> None:
        self.lanes: Dict[str, LaneSpec] = {}
        self.drivable: List[Polygon] = []
        self.crosswalks: List[Polygon] = []
        self.pickup_dropoff: List[Polygon] = []
        self.intersections: List[Polygon] = []
        self.left_neighbor: Dict[str, str] = {}
        self.right_neighbor: Dict[str, str] = {}

    def add_lane(self, spec: LaneSpec) -> None:
        """Register a lane; ids must be unique."""
        if spec.id in self.lanes:
            raise ValueError(f"MapBuilder.add_lane: duplicate lane id {spec.id!r}")
        self.lanes[spec.id] = spec

    def link(self, before: str, after: str) -> None:
        """Make ``after`` a successor of ``before``."""
        if after not in self.lanes[before].successors:
            self.lanes[before].successors.append(after)
            self.lanes[after].predecessors.append(before)

    def set_neighbors(self, left: str, right: str) -> None:
        """``left`` lies immediately left of ``right`` (same direction)."""
        self.left_neighbor[right] = left
        self.right_neighbor[left] = right

    def build(self, kind: str, signals: Optional[SignalPlan] = None) -> RoadNetwork:
        """Freeze everything into a :class:`RoadNetwork`."""
        lanes = tuple(
            Lane(
                id=spec.id,
                centerline=spec.centerline,
                left_boundary=spec.left_boundary,
                right_boundary=spec.right_boundary,
                roadblock_id=spec.roadblock_id,
                speed_limit_mps=spec.speed_limit_mps,
                successors=tuple(spec.successors),
                predecessors=tuple(spec.predecessors),
                is_connector=spec.is_connector,
            )
            for spec in self.lanes.values()
        )
        movements = {spec.id: spec.movement for spec in self.lanes.values() if spec.movement is not None}
        return RoadNetwork(
            kind=kind,
            map=MapView(lanes=lanes, drivable_area=tuple(self.drivable) + tuple(self.pickup_dropoff)),
            crosswalks=tuple(self.crosswalks),
            pickup_dropoff=tuple(self.pickup_dropoff),
            intersections=tuple(self.intersections),
            signals=signals if signals is not None else SignalPlan(),
            left_neighbor=dict(self.left_neighbor),
            right_neighbor=dict(self.right_neighbor),
            lane_widths={spec.id: spec.width for spec in self.lanes.values()},
            movements=movements,
        )
