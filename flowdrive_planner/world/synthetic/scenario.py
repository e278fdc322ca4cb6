"""A generated scenario: the logged world (ego, agents, static objects, lights) over 2 s of history and 15 s of
scenario at 0.1 s, with the map and route, and the scene at any frame.

Frame ``start_index`` (20) is scenario time 0; frames before it are the initial history. The ego log is an
``[T, 11]`` state array in the order of :class:`~flowdrive_planner.state_index.StateIndex` (rear axle,
body-frame velocity and acceleration).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Dict, Tuple

import numpy as np

from flowdrive_planner.scene import (
    AgentTracks,
    EgoState,
    Scene,
    StaticObjects,
    TrafficLights,
    TrafficLightStatus,
    VehicleParameters,
)
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.world.synthetic.agents import VehicleSpec
from flowdrive_planner.world.synthetic.expert import ExpertIntent
from flowdrive_planner.world.synthetic.map_styles import DEFAULT_MAP_STYLE
from flowdrive_planner.world.synthetic.road_network import RoadNetwork

__all__ = ["HISTORY_FRAMES", "SCENARIO_STEPS", "STEP_S", "Scenario"]

STEP_S = 0.1  # log and simulation step [s]
HISTORY_FRAMES = 21  # frames of history given to a planner, current included (2 s)
SCENARIO_STEPS = 150  # simulated steps (15 s)


@dataclass(frozen=True, eq=False)
class Scenario:
    """A logged synthetic scenario.

    Attributes:
        token: unique name.
        scenario_type: nuPlan-style type label.
        seed: generator seed.
        road_network: roads, lanes, crosswalks and signals.
        time_s: ``[T]`` frame times [s] (``T = 171``: -2.0 ... 15.0).
        ego: ``[T, 11]`` expert ego states (StateIndex order).
        agents: tracks over all ``T`` frames (vehicles, bicycles, pedestrians, parked vehicles).
        static_objects: static obstacles (constant over the scenario).
        light_status: ``[T, n]`` TrafficLightStatus values of ``road_network.signals.lane_ids``.
        route_roadblock_ids: the mission route.
        intent: the expert's route and behaviour (used by the expert planner).
        fleet_specs: behaviour of the path-following agents, for reactive simulation.
        fleet_rows: ``[n]`` rows of those agents in ``agents``.
        fleet_state: ``[T, n, 3]`` their (arc length [m], speed [m/s], acceleration [m/s^2]) along their paths.
        vehicle: ego geometry.
        start_index: frame of scenario time 0.
        map_style: name of the map style its road or junction was drawn from
            (:mod:`~flowdrive_planner.world.synthetic.map_styles`; ``generate_scenario(seed, scenario_type,
            map_style)`` regenerates it).
    """

    token: str
    scenario_type: str
    seed: int
    road_network: RoadNetwork
    time_s: np.ndarray
    ego: np.ndarray
    agents: AgentTracks
    static_objects: StaticObjects
    light_status: np.ndarray
    route_roadblock_ids: Tuple[str, ...]
    intent: ExpertIntent
    fleet_specs: Tuple[VehicleSpec, ...]
    fleet_rows: np.ndarray
    fleet_state: np.ndarray
    vehicle: VehicleParameters = field(default_factory=VehicleParameters)
    start_index: int = HISTORY_FRAMES - 1
    map_style: str = DEFAULT_MAP_STYLE

    @property
    def num_frames(self) -> int:
        """``T``."""
        return int(self.time_s.shape[0])

    @property
    def mission_goal(self) -> np.ndarray:
        """``[3]`` goal pose: the end of the expert's route."""
        path = self.road_network.path(self.intent.lane_ids)
        return np.concatenate([path.position(np.array(path.length)), [float(path.heading_at(np.array(path.length)))]])

    def traffic_lights(self, index: int) -> TrafficLights:
        """Light states at frame ``index``."""
        statuses = (TrafficLightStatus(int(v)) for v in self.light_status[index])
        return TrafficLights(dict(zip(self.road_network.signals.lane_ids, statuses)))

    def ego_history(self, index: int, frames: int = HISTORY_FRAMES) -> EgoState:
        """Expert ego history of ``frames`` frames ending at ``index`` (fewer at the start of the log)."""
        first = max(0, index - frames + 1)
        rows = self.ego[first : index + 1]
        return EgoState(
            time_s=self.time_s[first : index + 1],
            rear_axle=rows[:, StateIndex.X : StateIndex.HEADING + 1],
            velocity=rows[:, StateIndex.VELOCITY_X : StateIndex.VELOCITY_Y + 1],
            acceleration=rows[:, StateIndex.ACCELERATION_X : StateIndex.ACCELERATION_Y + 1],
            steering_angle=rows[:, StateIndex.STEERING_ANGLE],
            yaw_rate=rows[:, StateIndex.ANGULAR_VELOCITY],
            vehicle=self.vehicle,
        )

    def agents_window(self, index: int, frames: int = HISTORY_FRAMES) -> AgentTracks:
        """Agent tracks over the ``frames`` frames ending at ``index``; agents absent in all of them dropped."""
        first = max(0, index - frames + 1)
        valid = self.agents.valid[:, first : index + 1]
        keep = np.flatnonzero(valid.any(axis=1))
        return AgentTracks(
            track_ids=tuple(self.agents.track_ids[i] for i in keep),
            types=self.agents.types[keep],
            poses=self.agents.poses[keep, first : index + 1],
            velocities=self.agents.velocities[keep, first : index + 1],
            sizes=self.agents.sizes[keep, first : index + 1],
            valid=valid[keep],
        )

    def scene_at(self, index: int, frames: int = HISTORY_FRAMES) -> Scene:
        """The logged scene at frame ``index`` (expert ego history, agents, lights, map, route)."""
        if not 0 <= index < self.num_frames:
            raise ValueError(f"Scenario.scene_at.index: expected 0 <= index < {self.num_frames}, got {index}")
        return Scene(
            ego=self.ego_history(index, frames),
            agents=self.agents_window(index, frames),
            static_objects=self.static_objects,
            map=self.road_network.map,
            traffic_lights=self.traffic_lights(index),
            route_roadblock_ids=self.route_roadblock_ids,
        )

    def arrays(self) -> Dict[str, np.ndarray]:
        """Every logged array (for hashing and export)."""
        return {
            "time_s": self.time_s,
            "ego": self.ego,
            "agent_types": self.agents.types,
            "agent_poses": self.agents.poses,
            "agent_velocities": self.agents.velocities,
            "agent_sizes": self.agents.sizes,
            "agent_valid": self.agents.valid,
            "static_types": self.static_objects.types,
            "static_poses": self.static_objects.poses,
            "static_sizes": self.static_objects.sizes,
            "light_status": self.light_status,
            "fleet_state": self.fleet_state,
        }

    def digest(self) -> str:
        """SHA-256 over the logged arrays, ids, type, route and lane geometry (equal digests = identical logs)."""
        hasher = hashlib.sha256()
        for name, array in self.arrays().items():
            hasher.update(name.encode())
            hasher.update(np.ascontiguousarray(array).tobytes())
        text = "|".join(
            [self.token, self.scenario_type, ",".join(self.agents.track_ids), ",".join(self.route_roadblock_ids)]
        )
        hasher.update(text.encode())
        for lane in self.road_network.map.lanes:
            hasher.update(lane.id.encode())
            hasher.update(np.ascontiguousarray(lane.centerline).tobytes())
        return hasher.hexdigest()
