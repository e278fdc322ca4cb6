"""Devkit objects -> the devkit-free core: planner inputs / scenarios -> :class:`Scene`.

- :class:`SceneConverter` (one per scenario) turns ``PlannerInput`` + ``PlannerInitialization`` (simulation) or an
  ``AbstractScenario`` at an iteration (training, caching) into a :class:`~flowdrive_planner.scene.Scene`. Both
  paths use the same pieces, so the features of a scenario frame equal those of the simulation input built from
  it. The map comes from :class:`~flowdrive_planner.nuplan.simulation.maps.MapConverter` (lane cache), the route from
  :class:`~flowdrive_planner.nuplan.simulation.route.RouteCorrector` (repaired once, again when ego leaves it).
- The other direction, a plan -> devkit ``EgoState`` objects, is :mod:`flowdrive_planner.nuplan.simulation.trajectory`.

Conventions (``docs/nuplan.md``): ego times are relative to the current state [s]; agent poses are box centres with
world-frame velocities; traffic lights keep GREEN and RED only, like the devkit's encoding (YELLOW becomes UNKNOWN
unless ``keep_yellow_lights``), keyed by lane-connector id.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from nuplan.common.actor_state.ego_state import EgoState as DevkitEgoState
from nuplan.common.actor_state.tracked_objects_types import TrackedObjectType
from nuplan.common.maps.abstract_map import AbstractMap
from nuplan.common.maps.maps_datatypes import TrafficLightStatusData, TrafficLightStatusType
from nuplan.planning.scenario_builder.abstract_scenario import AbstractScenario
from nuplan.planning.simulation.planner.abstract_planner import PlannerInitialization, PlannerInput

from flowdrive_planner.config_mapping import check_types, from_mapping
from flowdrive_planner.nuplan.simulation.maps import MapConverter
from flowdrive_planner.nuplan.simulation.route import RouteCorrectionConfig, RouteCorrector
from flowdrive_planner.scene import (
    AgentTracks,
    AgentType,
    EgoState,
    Scene,
    StaticObjects,
    StaticObjectType,
    TrafficLights,
    TrafficLightStatus,
    VehicleParameters,
)
from flowdrive_planner.validation import check_fields, check_int, check_positive

__all__ = [
    "ConversionConfig",
    "SceneConverter",
    "agents_from_observations",
    "ego_history_from_states",
    "static_objects_from_observation",
    "traffic_lights_from_data",
    "vehicle_from_devkit",
]

LOG = logging.getLogger(__name__)

_AGENT_TYPES = {
    TrackedObjectType.VEHICLE: AgentType.VEHICLE,
    TrackedObjectType.PEDESTRIAN: AgentType.PEDESTRIAN,
    TrackedObjectType.BICYCLE: AgentType.BICYCLE,
}
_STATIC_TYPES = {
    TrackedObjectType.CZONE_SIGN: StaticObjectType.CZONE_SIGN,
    TrackedObjectType.BARRIER: StaticObjectType.BARRIER,
    TrackedObjectType.TRAFFIC_CONE: StaticObjectType.TRAFFIC_CONE,
    TrackedObjectType.GENERIC_OBJECT: StaticObjectType.GENERIC_OBJECT,
}


@dataclass(frozen=True)
class ConversionConfig:
    """Settings of the devkit -> Scene conversion (one YAML node; units in the comments)."""

    map_radius_m: float = 100.0  # [m] half-size of the map query window (>= the feature path's map_radius)
    history_frames: int = 21  # [frames] ego / agent history kept, current included (2 s at 10 Hz)
    past_time_horizon_s: float = 2.0  # [s] scenario path: history length asked from the scenario
    keep_yellow_lights: bool = False  # False: YELLOW -> UNKNOWN like the devkit encoding (released weights)
    route_correction: bool = True  # repair the mission route (flowdrive_official.md 1.6)
    reroute_when_off_route: bool = True  # repair again when no lane under ego is on the repaired route
    off_route_radius_m: float = 0.5  # [m] lanes this close to the rear axle count as "under ego"
    drivable_area: bool = True  # also convert roadblock / connector / car-park polygons (rendering, map_drivable_area)
    route: RouteCorrectionConfig = dataclasses.field(default_factory=RouteCorrectionConfig)

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_positive, ("map_radius_m", "past_time_horizon_s", "off_route_radius_m"))
        check_int("ConversionConfig.history_frames", self.history_frames, minimum=2)

    @classmethod
    def from_dict(cls, values: Optional[Mapping[str, Any]]) -> ConversionConfig:
        """Build from a plain mapping (None: defaults); unknown keys fail with their names."""
        return from_mapping(cls, values or {})


# ------------------------------------------------------------------------------------------------------------------
def vehicle_from_devkit(parameters: Any) -> VehicleParameters:
    """Our :class:`VehicleParameters` from a devkit ``VehicleParameters``."""
    return VehicleParameters(
        width=float(parameters.width),
        front_length=float(parameters.front_length),
        rear_length=float(parameters.rear_length),
        wheel_base=float(parameters.wheel_base),
        rear_axle_to_center=float(parameters.rear_axle_to_center),
        cog_position_from_rear_axle=float(parameters.cog_position_from_rear_axle),
        height=float(parameters.height) if parameters.height is not None else VehicleParameters.height,
    )


def ego_history_from_states(states: Sequence[DevkitEgoState], frames: int = 21) -> EgoState:
    """The last ``frames`` devkit ego states (oldest first) as our :class:`EgoState`.

    Rear-axle poses; body-frame rear-axle velocity and acceleration; tire steering angle; yaw rate from the
    devkit's angular velocity; times [s] relative to the last state. Repeated time stamps keep the later state.
    """
    states = list(states)[-frames:]
    if not states:
        raise ValueError("ego_history_from_states: states: expected at least one EgoState, got none")
    now_us = states[-1].time_us
    kept: Dict[int, DevkitEgoState] = {}
    for state in states:
        kept[int(state.time_us)] = state
    ordered = [kept[time_us] for time_us in sorted(kept)]
    dynamic = [state.dynamic_car_state for state in ordered]
    return EgoState(
        time_s=np.array([(state.time_us - now_us) * 1e-6 for state in ordered]),
        rear_axle=np.array([[s.rear_axle.x, s.rear_axle.y, s.rear_axle.heading] for s in ordered]),
        velocity=np.array([[d.rear_axle_velocity_2d.x, d.rear_axle_velocity_2d.y] for d in dynamic]),
        acceleration=np.array([[d.rear_axle_acceleration_2d.x, d.rear_axle_acceleration_2d.y] for d in dynamic]),
        steering_angle=np.array([float(state.tire_steering_angle) for state in ordered]),
        yaw_rate=np.array([float(d.angular_velocity) for d in dynamic]),
        vehicle=vehicle_from_devkit(ordered[-1].car_footprint.vehicle_parameters),
    )


def _tracked_objects(observation: Any) -> Any:
    """The ``TrackedObjects`` of a ``DetectionsTracks`` (or the object itself if it already is one)."""
    return getattr(observation, "tracked_objects", observation)


def agents_from_observations(observations: Sequence[Any], frames: int = 21) -> AgentTracks:
    """Vehicles, pedestrians and bicycles over the last ``frames`` observations (``DetectionsTracks``).

    Tracks are ordered by first appearance (oldest frame first); ``valid`` marks the frames an agent was seen.
    Poses are box centres (x, y, heading); velocities are world-frame (vx, vy); sizes are (width, length).
    """
    observations = list(observations)[-frames:]
    count = len(observations)
    rows: Dict[str, int] = {}
    types: List[int] = []
    entries: List[Tuple[int, int, Any]] = []
    for frame, observation in enumerate(observations):
        for agent in _tracked_objects(observation).get_tracked_objects_of_types(list(_AGENT_TYPES)):
            token = str(agent.track_token)
            if token not in rows:
                rows[token] = len(rows)
                types.append(int(_AGENT_TYPES[agent.tracked_object_type]))
            entries.append((rows[token], frame, agent))
    if not rows:
        return AgentTracks.empty(max(count, 1))
    poses = np.zeros((len(rows), count, 3))
    velocities = np.zeros((len(rows), count, 2))
    sizes = np.zeros((len(rows), count, 2))
    valid = np.zeros((len(rows), count), dtype=bool)
    for row, frame, agent in entries:
        centre, velocity = agent.center, agent.velocity
        poses[row, frame] = (centre.x, centre.y, centre.heading)
        velocities[row, frame] = (velocity.x, velocity.y) if velocity is not None else (0.0, 0.0)
        sizes[row, frame] = (agent.box.width, agent.box.length)
        valid[row, frame] = True
    velocities = np.nan_to_num(velocities, nan=0.0, posinf=0.0, neginf=0.0)
    return AgentTracks(tuple(rows), np.array(types), poses, velocities, sizes, valid)


def static_objects_from_observation(observation: Any) -> StaticObjects:
    """Cones, barriers, construction-zone signs and generic objects of one observation (box centres)."""
    objects = _tracked_objects(observation).get_tracked_objects_of_types(list(_STATIC_TYPES))
    if not objects:
        return StaticObjects.empty()
    return StaticObjects(
        types=np.array([int(_STATIC_TYPES[obj.tracked_object_type]) for obj in objects]),
        poses=np.array([[obj.center.x, obj.center.y, obj.center.heading] for obj in objects]),
        sizes=np.array([[obj.box.width, obj.box.length] for obj in objects]),
    )


def traffic_lights_from_data(
    data: Optional[Iterable[TrafficLightStatusData]], keep_yellow: bool = False
) -> TrafficLights:
    """Light states keyed by lane-connector id.

    Like the devkit's ``get_traffic_light_encoding``, only GREEN and RED are set (RED wins when a connector is
    reported twice); with ``keep_yellow`` YELLOW is kept too (between the two in precedence). Everything else is
    left out, i.e. UNKNOWN.
    """
    rank = {TrafficLightStatusType.GREEN: 1, TrafficLightStatusType.RED: 3}
    if keep_yellow:
        rank[TrafficLightStatusType.YELLOW] = 2
    chosen: Dict[str, TrafficLightStatusType] = {}
    for item in data or ():
        status = item.status
        if status not in rank:
            continue
        key = str(item.lane_connector_id)
        if key not in chosen or rank[status] > rank[chosen[key]]:
            chosen[key] = status
    return TrafficLights({key: TrafficLightStatus[status.name] for key, status in chosen.items()})


# ------------------------------------------------------------------------------------------------------------------
class SceneConverter:
    """Devkit inputs -> :class:`Scene` for one scenario (caches lanes, the map view and the repaired route).

    Args:
        config: conversion settings.
    """

    def __init__(self, config: Optional[ConversionConfig] = None) -> None:
        self.config = config if config is not None else ConversionConfig()
        self.maps = MapConverter(self.config.map_radius_m, self.config.drivable_area)
        self._map_api: Optional[AbstractMap] = None
        self._corrector: Optional[RouteCorrector] = None
        self._route_key: Optional[Tuple[str, ...]] = None
        self._route: Tuple[str, ...] = ()
        self._initialization: Optional[PlannerInitialization] = None

    def reset(self) -> None:
        """Forget the map caches and the repaired route (a new scenario)."""
        self.maps.clear()
        self._map_api, self._corrector = None, None
        self.reset_route()

    def reset_route(self) -> None:
        """Forget the repaired route (the next scene repairs it again at the ego pose)."""
        self._route_key, self._route = None, ()

    def _use_map(self, map_api: AbstractMap) -> None:
        if map_api is not self._map_api:
            self.reset()
            self._map_api = map_api
            self._corrector = RouteCorrector(map_api, self.config.route)

    # ----------------------------------------------------------------------------------------------------------------
    def from_planner_input(self, current_input: PlannerInput, initialization: PlannerInitialization) -> Scene:
        """The scene of a simulation step (the history buffer, the lights, the initialization's map and route)."""
        if initialization is not self._initialization:
            self.reset_route()
            self._initialization = initialization
        history = current_input.history
        return self.build(
            list(history.ego_states),
            list(history.observations),
            current_input.traffic_light_data,
            initialization.map_api,
            initialization.route_roadblock_ids,
        )

    def from_scenario(self, scenario: AbstractScenario, iteration: int = 0) -> Scene:
        """The scene of ``scenario`` at ``iteration`` (its past ``history_frames - 1`` samples plus the frame)."""
        config = self.config
        past = config.history_frames - 1
        horizon = config.past_time_horizon_s
        ego_states = list(scenario.get_ego_past_trajectory(iteration=iteration, time_horizon=horizon, num_samples=past))
        observations = list(
            scenario.get_past_tracked_objects(iteration=iteration, time_horizon=horizon, num_samples=past)
        )
        ego_states.append(scenario.get_ego_state_at_iteration(iteration))
        observations.append(scenario.get_tracked_objects_at_iteration(iteration))
        return self.build(
            ego_states,
            observations,
            list(scenario.get_traffic_light_status_at_iteration(iteration)),
            scenario.map_api,
            scenario.get_route_roadblock_ids(),
        )

    def build(
        self,
        ego_states: Sequence[DevkitEgoState],
        observations: Sequence[Any],
        traffic_light_data: Optional[Iterable[TrafficLightStatusData]],
        map_api: AbstractMap,
        route_roadblock_ids: Sequence[str],
    ) -> Scene:
        """The scene from its devkit parts (histories oldest first, the last entry being now)."""
        config = self.config
        self._use_map(map_api)
        ego = ego_history_from_states(ego_states, config.history_frames)
        agents = agents_from_observations(observations, config.history_frames)
        statics = static_objects_from_observation(observations[-1])
        pose = ego.pose
        view = self.maps.map_view(map_api, float(pose[0]), float(pose[1]))
        route = self.route(route_roadblock_ids, pose, view)
        lights = traffic_lights_from_data(traffic_light_data, config.keep_yellow_lights)
        return Scene(
            ego=ego, agents=agents, static_objects=statics, map=view, traffic_lights=lights, route_roadblock_ids=route
        )

    def route(self, route_roadblock_ids: Sequence[str], pose: np.ndarray, view: Any = None) -> Tuple[str, ...]:
        """The repaired route for ego at ``pose``: computed once per route, again when ego is off it."""
        ids = tuple(str(block_id) for block_id in route_roadblock_ids if str(block_id))
        if not self.config.route_correction or self._corrector is None or not ids:
            return ids
        stale = ids != self._route_key
        if not stale and self.config.reroute_when_off_route and view is not None:
            stale = self._off_route(view, pose)
        if stale:
            try:
                corrected = tuple(self._corrector.correct(ids, pose))
            except Exception as error:  # a broken map graph: use the route as given
                LOG.warning("route correction failed (%s: %s); using the route as given", type(error).__name__, error)
                corrected = ids
            self._route_key, self._route = ids, corrected or ids
        return self._route

    def _off_route(self, view: Any, pose: np.ndarray) -> bool:
        """True when lanes lie under ego and none of them is on the repaired route."""
        indices = view.lanes_within(pose[:2], self.config.off_route_radius_m)
        if len(indices) == 0:
            return False
        route = set(self._route)
        return not any(view.lanes[int(index)].roadblock_id in route for index in indices)
