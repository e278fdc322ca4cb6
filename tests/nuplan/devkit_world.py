"""A hand-built nuPlan world for the adapter tests: devkit map objects over our :class:`Lane` geometry.

Import only after ``pytest.importorskip("nuplan")``. The map subclasses the devkit's ``MockAbstractMap`` (so it is a
real ``AbstractMap``) and answers the calls the adapters make: ``get_proximal_map_objects`` (square window, polygon
intersection), ``get_map_object`` and ``get_distance_to_nearest_map_object``. Map objects are duck-typed with the
attributes of the devkit's lanes, lane connectors and roadblocks.

The road (``road_lanes``): three blocks along +x, two lanes each (lane 0 at y in [-3.5, 0], lane 1 above):
``rb0`` (x in [-30, 30], lanes ``l0_0`` / ``l0_1``) -> roadblock connector ``rbc1`` (x in [30, 50], connectors
``c1_0`` / ``c1_1``) -> ``rb2`` (x in [50, 110], lanes ``l2_0`` / ``l2_1``); speed limit 13 m/s except ``l2_1``
(none).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any, Dict, Iterable, Iterator, List, Optional, Sequence, Tuple

import numpy as np
from nuplan.common.actor_state.agent import Agent
from nuplan.common.actor_state.ego_state import EgoState as DevkitEgoState
from nuplan.common.actor_state.oriented_box import OrientedBox
from nuplan.common.actor_state.scene_object import SceneObjectMetadata
from nuplan.common.actor_state.state_representation import Point2D, StateSE2, StateVector2D, TimePoint
from nuplan.common.actor_state.static_object import StaticObject
from nuplan.common.actor_state.tracked_objects import TrackedObjects
from nuplan.common.actor_state.tracked_objects_types import TrackedObjectType
from nuplan.common.actor_state.vehicle_parameters import get_pacifica_parameters
from nuplan.common.maps.maps_datatypes import SemanticMapLayer, TrafficLightStatusData
from nuplan.planning.scenario_builder.test.mock_abstract_scenario import MockAbstractMap, MockAbstractScenario
from nuplan.planning.simulation.history.simulation_history_buffer import SimulationHistoryBuffer
from nuplan.planning.simulation.observation.observation_type import DetectionsTracks
from nuplan.planning.simulation.planner.abstract_planner import PlannerInitialization, PlannerInput
from nuplan.planning.simulation.simulation_time_controller.simulation_iteration import SimulationIteration
from shapely.geometry import LineString, Point, Polygon, box
from shapely.ops import unary_union

from flowdrive_planner.scene import Lane

LANE_WIDTH = 3.5  # [m]


class DevkitPath:
    """A polyline map object: ``discrete_path`` (StateSE2 with segment headings), ``linestring``, ``length``."""

    def __init__(self, points: np.ndarray) -> None:
        self.points = np.asarray(points, dtype=np.float64)
        deltas = np.diff(self.points, axis=0)
        headings = np.arctan2(deltas[:, 1], deltas[:, 0])
        headings = np.concatenate([headings, headings[-1:]])
        self.discrete_path = [StateSE2(float(x), float(y), float(h)) for (x, y), h in zip(self.points, headings)]
        self.linestring = LineString(self.points)
        self.length = float(self.linestring.length)


class DevkitLane:
    """A lane or lane connector with the devkit attributes the adapters read (edges resolved through the map)."""

    def __init__(self, lane: Lane, world: DevkitMap) -> None:
        self.id = lane.id
        self.source = lane
        self.world = world
        self.baseline_path = DevkitPath(lane.centerline)
        self.left_boundary = DevkitPath(lane.left_boundary)
        self.right_boundary = DevkitPath(lane.right_boundary)
        self.speed_limit_mps = lane.speed_limit_mps
        self.polygon = lane.polygon

    def get_roadblock_id(self) -> str:
        return self.source.roadblock_id

    @property
    def outgoing_edges(self) -> List[DevkitLane]:
        return [self.world.lanes[i] for i in self.source.successors if i in self.world.lanes]

    @property
    def incoming_edges(self) -> List[DevkitLane]:
        return [self.world.lanes[i] for i in self.source.predecessors if i in self.world.lanes]


class DevkitBlock:
    """A roadblock or roadblock connector: interior lanes, polygon, block-level edges."""

    def __init__(
        self, block_id: str, lanes: Sequence[DevkitLane], world: DevkitMap, polygon: Optional[Polygon] = None
    ) -> None:
        self.id = block_id
        self.interior_edges = list(lanes)
        self.world = world
        self.polygon = polygon if polygon is not None else unary_union([lane.polygon for lane in lanes]).convex_hull

    def _blocks(self, ids: Iterable[str]) -> List[DevkitBlock]:
        return [self.world.blocks[i] for i in dict.fromkeys(ids) if i in self.world.blocks and i != self.id]

    @property
    def outgoing_edges(self) -> List[DevkitBlock]:
        ids = [edge.get_roadblock_id() for lane in self.interior_edges for edge in lane.outgoing_edges]
        return self._blocks(ids + self.world.extra_links.get(self.id, []))

    @property
    def incoming_edges(self) -> List[DevkitBlock]:
        ids = [edge.get_roadblock_id() for lane in self.interior_edges for edge in lane.incoming_edges]
        extra = [source for source, targets in self.world.extra_links.items() if self.id in targets]
        return self._blocks(ids + extra)


class DevkitMap(MockAbstractMap):
    """A devkit ``AbstractMap`` over our lanes (connector lanes go to the connector layers).

    Args:
        lanes: the lanes; a block is a connector block when its lanes are connectors.
        block_polygons: optional polygons per block id (default: hull of the lane polygons).
        extra_links: additional block -> block links (``{source: [targets]}``).
        extra_blocks: blocks without lanes ``{id: (polygon, is_connector)}``.
    """

    def __init__(
        self,
        lanes: Sequence[Lane],
        block_polygons: Optional[Dict[str, Polygon]] = None,
        extra_links: Optional[Dict[str, List[str]]] = None,
        extra_blocks: Optional[Dict[str, Tuple[Polygon, bool]]] = None,
    ) -> None:
        self.extra_links = dict(extra_links or {})
        self.lanes: Dict[str, DevkitLane] = {lane.id: DevkitLane(lane, self) for lane in lanes}
        grouped: Dict[str, List[DevkitLane]] = defaultdict(list)
        for lane in self.lanes.values():
            grouped[lane.get_roadblock_id()].append(lane)
        polygons = dict(block_polygons or {})
        self.blocks: Dict[str, DevkitBlock] = {
            block_id: DevkitBlock(block_id, members, self, polygons.get(block_id))
            for block_id, members in grouped.items()
        }
        self.connector_blocks = {b for b, members in grouped.items() if all(m.source.is_connector for m in members)}
        for block_id, (polygon, is_connector) in (extra_blocks or {}).items():
            self.blocks[block_id] = DevkitBlock(block_id, [], self, polygon)
            if is_connector:
                self.connector_blocks.add(block_id)
        self.calls: Dict[str, int] = defaultdict(int)

    @property
    def map_name(self) -> str:
        return "flowdrive_test_map"

    def _layer_objects(self, layer: SemanticMapLayer) -> List[object]:
        if layer == SemanticMapLayer.LANE:
            return [lane for lane in self.lanes.values() if not lane.source.is_connector]
        if layer == SemanticMapLayer.LANE_CONNECTOR:
            return [lane for lane in self.lanes.values() if lane.source.is_connector]
        if layer == SemanticMapLayer.ROADBLOCK:
            return [block for block in self.blocks.values() if block.id not in self.connector_blocks]
        if layer == SemanticMapLayer.ROADBLOCK_CONNECTOR:
            return [block for block in self.blocks.values() if block.id in self.connector_blocks]
        return []

    def get_proximal_map_objects(
        self, point: Point2D, radius: float, layers: List[SemanticMapLayer]
    ) -> Dict[SemanticMapLayer, List[object]]:
        self.calls["get_proximal_map_objects"] += 1
        window = box(point.x - radius, point.y - radius, point.x + radius, point.y + radius)
        result: Dict[SemanticMapLayer, List[object]] = defaultdict(list)
        for layer in layers:
            result[layer] = [obj for obj in self._layer_objects(layer) if obj.polygon.intersects(window)]  # type: ignore[attr-defined]
        return result

    def get_map_object(self, object_id: str, layer: SemanticMapLayer) -> Optional[object]:
        self.calls["get_map_object"] += 1
        for obj in self._layer_objects(layer):
            if obj.id == object_id:  # type: ignore[attr-defined]
                return obj
        return None

    def get_distance_to_nearest_map_object(
        self, point: Point2D, layer: SemanticMapLayer
    ) -> Tuple[Optional[str], Optional[float]]:
        objects = self._layer_objects(layer)
        if not objects:
            return None, None
        distances = [obj.polygon.distance(Point(point.x, point.y)) for obj in objects]  # type: ignore[attr-defined]
        index = int(np.argmin(distances))
        return objects[index].id, float(distances[index])  # type: ignore[attr-defined]


def _straight_lane(
    lane_id: str,
    x0: float,
    x1: float,
    index: int,
    block: str,
    limit: Optional[float],
    successors: Tuple[str, ...],
    predecessors: Tuple[str, ...],
    connector: bool,
) -> Lane:
    xs = np.linspace(x0, x1, int(np.rint(x1 - x0)) + 1)
    low = (index - 1) * LANE_WIDTH
    return Lane(
        id=lane_id,
        centerline=np.stack([xs, np.full_like(xs, low + LANE_WIDTH / 2)], -1),
        left_boundary=np.stack([xs, np.full_like(xs, low + LANE_WIDTH)], -1),
        right_boundary=np.stack([xs, np.full_like(xs, low)], -1),
        roadblock_id=block,
        speed_limit_mps=limit,
        successors=successors,
        predecessors=predecessors,
        is_connector=connector,
    )


def road_lanes() -> Tuple[Lane, ...]:
    """The test road of the module docstring."""
    lanes = []
    for index in range(2):
        lanes.append(_straight_lane(f"l0_{index}", -30, 30, index, "rb0", 13.0, (f"c1_{index}",), (), False))
        lanes.append(
            _straight_lane(f"c1_{index}", 30, 50, index, "rbc1", 13.0, (f"l2_{index}",), (f"l0_{index}",), True)
        )
        limit = 13.0 if index == 0 else None
        lanes.append(_straight_lane(f"l2_{index}", 50, 110, index, "rb2", limit, (), (f"c1_{index}",), False))
    return tuple(lanes)


# ------------------------------------------------------------------------------------------------------------------
def ego_state(
    x: float,
    y: float,
    heading: float,
    vx: float,
    time_us: int,
    ax: float = 0.0,
    yaw_rate: float = 0.0,
    steering: float = 0.0,
) -> DevkitEgoState:
    """A devkit ego state at the rear axle (Pacifica), body-frame velocity (vx, 0)."""
    return DevkitEgoState.build_from_rear_axle(
        rear_axle_pose=StateSE2(x, y, heading),
        rear_axle_velocity_2d=StateVector2D(vx, 0.0),
        rear_axle_acceleration_2d=StateVector2D(ax, 0.0),
        tire_steering_angle=steering,
        time_point=TimePoint(time_us),
        vehicle_parameters=get_pacifica_parameters(),
        angular_vel=yaw_rate,
    )


def agent(
    token: str,
    x: float,
    y: float,
    heading: float,
    vx: float,
    vy: float,
    kind: TrackedObjectType = TrackedObjectType.VEHICLE,
    width: float = 2.0,
    length: float = 4.5,
    time_us: int = 0,
) -> Agent:
    """A devkit agent (box centre pose, world velocity)."""
    return Agent(
        kind,
        OrientedBox(StateSE2(x, y, heading), length, width, 1.5),
        StateVector2D(vx, vy),
        SceneObjectMetadata(time_us, token, None, token),
    )


def static_object(
    token: str, x: float, y: float, kind: TrackedObjectType, width: float = 0.5, length: float = 0.5
) -> StaticObject:
    """A devkit static object."""
    return StaticObject(
        kind, OrientedBox(StateSE2(x, y, 0.0), length, width, 1.0), SceneObjectMetadata(0, token, None, token)
    )


def detections(objects: Sequence[object]) -> DetectionsTracks:
    """A ``DetectionsTracks`` observation of ``objects``."""
    return DetectionsTracks(TrackedObjects(list(objects)))  # type: ignore[arg-type]


class RoadScenario(MockAbstractScenario):
    """The devkit's mock scenario (ego straight along +x at 8 m/s, 0.1 s steps) on the test road, with a route,
    a red light on ``c1_0`` and two vehicles ahead (each frame), instead of the mock's empty map."""

    def __init__(
        self, route: Sequence[str] = ("rb0", "rbc1", "rb2"), start_x: float = 0.0, future_iterations: int = 60
    ) -> None:
        super().__init__(
            time_step=0.1,
            number_of_past_iterations=25,
            number_of_future_iterations=future_iterations,
            initial_velocity=StateVector2D(8.0, 0.0),
            initial_ego_state=StateSE2(start_x, -LANE_WIDTH / 2, 0.0),
            number_of_detections=0,
        )
        self._road_map = DevkitMap(road_lanes())
        self._route = list(route)
        frames = []
        for state in self._ego_states:
            t = state.time_point.time_s - self._ego_states[self._current_iteration].time_point.time_s
            frames.append(
                detections(
                    [
                        agent("lead", start_x + 20.0 + 5.0 * t, -LANE_WIDTH / 2, 0.0, 5.0, 0.0),
                        agent("left", start_x + 5.0 + 8.0 * t, LANE_WIDTH / 2, 0.0, 8.0, 0.0),
                        static_object("cone", start_x + 40.0, LANE_WIDTH - 0.3, TrackedObjectType.TRAFFIC_CONE),
                    ]
                )
            )
        self._tracked_objects = frames

    @property
    def map_api(self) -> DevkitMap:
        return self._road_map

    def get_route_roadblock_ids(self) -> List[str]:
        return list(self._route)

    def get_traffic_light_status_at_iteration(self, iteration: int):  # type: ignore[no-untyped-def]
        from nuplan.common.maps.maps_datatypes import TrafficLightStatusType

        yield TrafficLightStatusData(TrafficLightStatusType.RED, "c1_0", 0)  # type: ignore[arg-type]
        yield TrafficLightStatusData(TrafficLightStatusType.GREEN, "c1_1", 0)  # type: ignore[arg-type]


def simulation_input(scenario: MockAbstractScenario) -> Tuple[PlannerInput, PlannerInitialization]:
    """The planner input and initialization nuPlan's ``Simulation`` builds at iteration 0 (a 22-frame buffer from
    the scenario's past with the current state appended, the lights of iteration 0)."""
    buffer = SimulationHistoryBuffer.initialize_from_scenario(22, scenario, DetectionsTracks)
    buffer.append(scenario.initial_ego_state, scenario.initial_tracked_objects)
    iteration = SimulationIteration(scenario.get_time_point(0), 0)
    lights = list(scenario.get_traffic_light_status_at_iteration(0))
    initialization = PlannerInitialization(
        scenario.get_route_roadblock_ids(), scenario.get_mission_goal(), scenario.map_api
    )
    return PlannerInput(iteration, buffer, lights), initialization


def simulation_steps(scenario: Any, count: int) -> Iterator[Tuple[PlannerInput, PlannerInitialization]]:
    """``count`` log-replay steps of ``scenario`` as nuPlan's ``Simulation`` feeds a planner: one initialization, one
    history buffer that each step appends the iteration's ego state and objects to, a new ``PlannerInput`` per step
    with the iteration's lights. Step 0 equals :func:`simulation_input`."""
    buffer = SimulationHistoryBuffer.initialize_from_scenario(22, scenario, DetectionsTracks)
    initialization = PlannerInitialization(
        scenario.get_route_roadblock_ids(), scenario.get_mission_goal(), scenario.map_api
    )
    for index in range(count):
        buffer.append(scenario.get_ego_state_at_iteration(index), scenario.get_tracked_objects_at_iteration(index))
        iteration = SimulationIteration(scenario.get_time_point(index), index)
        lights = list(scenario.get_traffic_light_status_at_iteration(index))
        yield PlannerInput(iteration, buffer, lights), initialization
