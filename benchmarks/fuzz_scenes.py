"""The scenes ``benchmarks/fuzz.py`` mutates: the base scenes (:func:`base_scenes`) and a scene as plain
writable constructor arguments (:class:`Parts`, :func:`parts_of`, :func:`build_scene`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from flowdrive_planner.scene import (
    AgentTracks,
    AgentType,
    EgoState,
    Lane,
    MapView,
    Scene,
    StaticObjects,
    StaticObjectType,
    TrafficLights,
    TrafficLightStatus,
    VehicleParameters,
)

HISTORY = 21
LANE_WIDTH = 3.5  # [m]
GENERATED_TYPES = ("starting_left_turn", "waiting_for_pedestrian_to_cross", "traversing_pickup_dropoff")

Rng = np.random.Generator


# --- the mutable description of a scene --------------------------------------------------------------------------
@dataclass
class Parts:
    """A scene as plain, writable constructor arguments (``lanes`` None: the base map object is reused)."""

    ego: Dict[str, Any]
    agents: Dict[str, Any]
    statics: Dict[str, Any]
    base_map: MapView
    lanes: Optional[List[Dict[str, Any]]] = None
    drivable_area: Optional[Tuple[Any, ...]] = None
    lights: Any = field(default_factory=dict)
    route: Any = ()

    def lane_list(self) -> List[Dict[str, Any]]:
        """The lanes as editable argument dicts (materialized on first use)."""
        if self.lanes is None:
            self.lanes = [
                {
                    "id": lane.id,
                    "centerline": np.array(lane.centerline),
                    "left_boundary": np.array(lane.left_boundary),
                    "right_boundary": np.array(lane.right_boundary),
                    "roadblock_id": lane.roadblock_id,
                    "speed_limit_mps": lane.speed_limit_mps,
                    "successors": lane.successors,
                    "predecessors": lane.predecessors,
                    "is_connector": lane.is_connector,
                }
                for lane in self.base_map.lanes
            ]
        return self.lanes


def parts_of(scene: Scene) -> Parts:
    """Writable copies of everything in ``scene``."""
    ego, agents, statics = scene.ego, scene.agents, scene.static_objects
    return Parts(
        ego={
            "time_s": np.array(ego.time_s),
            "rear_axle": np.array(ego.rear_axle),
            "velocity": np.array(ego.velocity),
            "acceleration": np.array(ego.acceleration),
            "steering_angle": np.array(ego.steering_angle),
            "yaw_rate": np.array(ego.yaw_rate),
            "vehicle": ego.vehicle,
        },
        agents={
            "track_ids": agents.track_ids,
            "types": np.array(agents.types),
            "poses": np.array(agents.poses),
            "velocities": np.array(agents.velocities),
            "sizes": np.array(agents.sizes),
            "valid": np.array(agents.valid),
        },
        statics={
            "types": np.array(scene.static_objects.types),
            "poses": np.array(statics.poses),
            "sizes": np.array(statics.sizes),
        },
        base_map=scene.map,
        lights=dict(scene.traffic_lights.status),
        route=scene.route_roadblock_ids,
    )


def build_scene(parts: Parts) -> Scene:
    """The scene of ``parts`` (the constructors validate; a refusal is their ``ValueError``)."""
    if parts.lanes is None and parts.drivable_area is None:
        map_view = parts.base_map
    else:
        lanes = parts.base_map.lanes if parts.lanes is None else tuple(Lane(**args) for args in parts.lanes)
        area = parts.base_map.drivable_area if parts.drivable_area is None else parts.drivable_area
        map_view = MapView(tuple(lanes), area)
    ego = dict(parts.ego)
    if isinstance(ego.get("vehicle"), dict):
        ego["vehicle"] = VehicleParameters(**ego["vehicle"])
    return Scene(
        ego=EgoState(**ego),
        agents=AgentTracks(**parts.agents),
        static_objects=StaticObjects(**parts.statics),
        map=map_view,
        traffic_lights=TrafficLights(parts.lights),
        route_roadblock_ids=parts.route,
    )


# --- base scenes ---------------------------------------------------------------------------------------------------
def _road(segments: int = 3, across: int = 2) -> Tuple[Lane, ...]:
    lanes = []
    for segment in range(segments):
        xs = np.arange(-30.0 + 60.0 * segment, 30.0 + 60.0 * segment + 1e-9, 1.0)
        for lane in range(across):
            low = (lane - 1) * LANE_WIDTH
            lanes.append(
                Lane(
                    f"l{segment}_{lane}",
                    np.stack([xs, np.full_like(xs, low + LANE_WIDTH / 2)], -1),
                    np.stack([xs, np.full_like(xs, low + LANE_WIDTH)], -1),
                    np.stack([xs, np.full_like(xs, low)], -1),
                    f"rb{segment}",
                    13.0,
                    (f"l{segment + 1}_{lane}",) if segment + 1 < segments else (),
                    (f"l{segment - 1}_{lane}",) if segment else (),
                )
            )
    return tuple(lanes)


def _ego(speed: float, y: float = -LANE_WIDTH / 2) -> EgoState:
    times = np.arange(-(HISTORY - 1), 1) * 0.1
    poses = np.stack([times * speed, np.full(HISTORY, y), np.zeros(HISTORY)], -1)
    return EgoState(times, poses, np.tile([speed, 0.0], (HISTORY, 1)), np.zeros((HISTORY, 2)))


def _agents(rows: Sequence[Tuple[float, float, float, AgentType]]) -> AgentTracks:
    times = np.arange(-(HISTORY - 1), 1) * 0.1
    count = len(rows)
    poses, velocities = np.zeros((count, HISTORY, 3)), np.zeros((count, HISTORY, 2))
    for index, (x, y, speed, _) in enumerate(rows):
        poses[index, :, 0], poses[index, :, 1], velocities[index, :, 0] = x + times * speed, y, speed
    sizes = np.array([[0.6, 0.6] if kind == AgentType.PEDESTRIAN else [2.0, 4.8] for *_, kind in rows])
    return AgentTracks(
        tuple(f"a{index}" for index in range(count)),
        np.array([int(kind) for *_, kind in rows]),
        poses,
        velocities,
        np.repeat(sizes[:, None], HISTORY, axis=1),
        np.ones((count, HISTORY), dtype=bool),
    )


def base_scenes(generated: bool) -> List[Tuple[str, Scene]]:
    """Two hand-built roads (a lead vehicle, a pedestrian, a cone; a stationary ego in traffic) and, with
    ``generated``, one scene of each of :data:`GENERATED_TYPES`."""
    road = MapView(_road())
    cone = StaticObjects(np.array([StaticObjectType.TRAFFIC_CONE]), np.array([[40.0, 1.5, 0.0]]), np.full((1, 2), 0.5))
    scenes = [
        (
            "lead_vehicle",
            Scene(
                _ego(8.0),
                _agents([(25.0, -1.75, 5.0, AgentType.VEHICLE), (15.0, 3.0, 0.0, AgentType.PEDESTRIAN)]),
                cone,
                road,
                TrafficLights({"l1_0": TrafficLightStatus.GREEN}),
                ("rb0", "rb1", "rb2"),
            ),
        ),
        (
            "stationary_in_traffic",
            Scene(
                _ego(0.0),
                _agents([(7.0, -1.75, 0.0, AgentType.VEHICLE), (-8.0, -1.75, 0.0, AgentType.VEHICLE)]),
                map=road,
                route_roadblock_ids=("rb0", "rb1", "rb2"),
            ),
        ),
    ]
    if generated:
        from flowdrive_planner.world.synthetic.scenarios import generate_scenario

        for seed, kind in enumerate(GENERATED_TYPES):
            scenario = generate_scenario(seed, kind)
            scenes.append((kind, scenario.scene_at(scenario.start_index + 10)))
    return scenes
