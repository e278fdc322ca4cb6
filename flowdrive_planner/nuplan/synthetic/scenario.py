"""The embedded world as devkit objects: :class:`SyntheticScenario` (an ``AbstractScenario`` over a generated
:class:`~flowdrive_planner.world.synthetic.scenario.Scenario`) and :class:`SyntheticScenarioBuilder` (the scenarios of a
suite, ``scenario_builder=synthetic``), so the devkit's own ``run_simulation`` runs without the nuPlan dataset.

Timing: iteration ``i`` is frame ``start_index + i`` of the log (0.1 s apart); 151 iterations give 150 simulated
steps (15 s); the 2 s before iteration 0 are the past. Time points are ``TIME_ORIGIN_US`` + the frame time.
Objects: ego as rear-axle devkit ``EgoState`` objects; agents (vehicles, pedestrians, bicycles) and static objects
as ``DetectionsTracks`` with ``track_token`` = our track id; lights on lane connectors (ids of the
:class:`~flowdrive_planner.nuplan.synthetic.map.SyntheticMap`); the route as devkit roadblock ids. A scenario
pickles as its ``(seed, type)`` and is regenerated (byte-identically) where it is unpickled.
"""

from __future__ import annotations

import functools
import hashlib
import logging
from typing import Any, Generator, List, Optional, Set, Tuple

import numpy as np
from nuplan.common.actor_state.agent import Agent
from nuplan.common.actor_state.ego_state import EgoState as DevkitEgoState
from nuplan.common.actor_state.oriented_box import OrientedBox
from nuplan.common.actor_state.scene_object import SceneObjectMetadata
from nuplan.common.actor_state.state_representation import StateSE2, StateVector2D, TimePoint
from nuplan.common.actor_state.static_object import StaticObject
from nuplan.common.actor_state.tracked_objects import TrackedObjects
from nuplan.common.actor_state.tracked_objects_types import TrackedObjectType
from nuplan.common.actor_state.vehicle_parameters import VehicleParameters as DevkitVehicleParameters
from nuplan.common.maps.maps_datatypes import (
    TrafficLightStatusData,
    TrafficLightStatuses,
    TrafficLightStatusType,
    Transform,
)
from nuplan.planning.scenario_builder.abstract_scenario import AbstractScenario
from nuplan.planning.simulation.observation.observation_type import DetectionsTracks, Sensors
from nuplan.planning.simulation.trajectory.trajectory_sampling import TrajectorySampling

from flowdrive_planner.nuplan.synthetic.map import SyntheticMap
from flowdrive_planner.scene import AgentType, StaticObjectType, TrafficLightStatus
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.world.synthetic.scenario import STEP_S, Scenario
from flowdrive_planner.world.synthetic.scenarios import generate_scenario

__all__ = ["SyntheticScenario", "scenario_token", "synthetic_world"]

LOG = logging.getLogger(__name__)

TIME_ORIGIN_US = 1_600_000_000_000_000  # [us] time point of the first log frame
MAP_PREFIX = "synthetic-"  # map names are MAP_PREFIX + "<seed>-<type>"
_AGENT_TYPES = {
    AgentType.VEHICLE: TrackedObjectType.VEHICLE,
    AgentType.PEDESTRIAN: TrackedObjectType.PEDESTRIAN,
    AgentType.BICYCLE: TrackedObjectType.BICYCLE,
}
_STATIC_TYPES = {
    StaticObjectType.CZONE_SIGN: TrackedObjectType.CZONE_SIGN,
    StaticObjectType.BARRIER: TrackedObjectType.BARRIER,
    StaticObjectType.TRAFFIC_CONE: TrackedObjectType.TRAFFIC_CONE,
    StaticObjectType.GENERIC_OBJECT: TrackedObjectType.GENERIC_OBJECT,
}
_LIGHTS = {
    TrafficLightStatus.GREEN: TrafficLightStatusType.GREEN,
    TrafficLightStatus.YELLOW: TrafficLightStatusType.YELLOW,
    TrafficLightStatus.RED: TrafficLightStatusType.RED,
    TrafficLightStatus.UNKNOWN: TrafficLightStatusType.UNKNOWN,
}
AGENT_HEIGHT_M = 1.5  # [m] box height of agents (not modelled by the embedded world)
STATIC_HEIGHT_M = 1.0  # [m] box height of static objects


@functools.lru_cache(maxsize=4)
def synthetic_world(seed: int, scenario_type: str) -> Tuple[Scenario, SyntheticMap]:
    """The generated scenario of ``(seed, scenario_type)`` and its devkit map (a few cached per process)."""
    scenario = generate_scenario(int(seed), scenario_type)
    return scenario, SyntheticMap(scenario.road_network, map_name=f"{MAP_PREFIX}{int(seed)}-{scenario_type}")


def scenario_token(seed: int, scenario_type: str) -> str:
    """A 16-hex-digit token of ``(seed, scenario_type)`` (the devkit's token format)."""
    return hashlib.sha256(f"{int(seed)}:{scenario_type}".encode()).hexdigest()[:16]


def _sample_offsets(time_horizon: float, num_samples: Optional[int]) -> List[int]:
    """Frame offsets ``[num, ..., 1] * step`` of ``num_samples`` samples spread over ``time_horizon`` [s]."""
    count = int(num_samples) if num_samples else round(time_horizon / STEP_S)
    if count <= 0:
        return []
    step = max(1, round(time_horizon / count / STEP_S))
    return [step * k for k in range(count, 0, -1)]


class SyntheticScenario(AbstractScenario):
    """A generated scenario of the embedded world seen as a devkit scenario (see the module docstring).

    Args:
        seed: the generator seed.
        scenario_type: the scenario type it is generated with.
    """

    def __init__(self, seed: int, scenario_type: str) -> None:
        self.seed = int(seed)
        self._type = str(scenario_type)
        self._token = scenario_token(self.seed, self._type)

    def __reduce__(self) -> Tuple[Any, Tuple[int, str]]:
        return SyntheticScenario, (self.seed, self._type)

    # --- the generated world (lazy, cached per process) -----------------------------------------------------------
    @property
    def source(self) -> Scenario:
        """The generated :class:`Scenario`."""
        return synthetic_world(self.seed, self._type)[0]

    @property
    def map_api(self) -> SyntheticMap:
        return synthetic_world(self.seed, self._type)[1]

    def frame(self, iteration: int) -> int:
        """The log frame of ``iteration``."""
        if not 0 <= iteration < self.get_number_of_iterations():
            raise ValueError(
                f"SyntheticScenario.iteration: expected 0 <= iteration < "
                f"{self.get_number_of_iterations()}, got {iteration}"
            )
        return self.source.start_index + int(iteration)

    def _time_point(self, frame: int) -> TimePoint:
        source = self.source
        return TimePoint(TIME_ORIGIN_US + round((source.time_s[frame] - source.time_s[0]) * 1e6))

    def _past_frames(self, iteration: int, time_horizon: float, num_samples: Optional[int]) -> List[int]:
        now = self.frame(iteration)
        return [now - k for k in _sample_offsets(time_horizon, num_samples) if now - k >= 0]

    def _future_frames(
        self, iteration: int, time_horizon: float, num_samples: Optional[int], strict: bool = True
    ) -> List[int]:
        """Future frames; the log ends 15 s after iteration 0, so a horizon past its end raises ``AssertionError``
        when ``strict`` (the error the devkit's log-replay planners catch to keep their previous plan)."""
        now = self.frame(iteration)
        last = self.source.num_frames - 1
        offsets = list(reversed(_sample_offsets(time_horizon, num_samples)))
        if strict and offsets and now + offsets[-1] > last:
            raise AssertionError(
                f"SyntheticScenario: the log ends {(last - now) * STEP_S:.1f} s after iteration {iteration}, "
                f"{time_horizon} s of future were asked"
            )
        return [now + k for k in offsets if now + k <= last]

    # --- identity -------------------------------------------------------------------------------------------------
    @property
    def token(self) -> str:
        return self._token

    @property
    def log_name(self) -> str:
        return f"synthetic_{self.seed}"

    @property
    def scenario_name(self) -> str:
        return self._token

    @property
    def scenario_type(self) -> str:
        return self._type

    @property
    def ego_vehicle_parameters(self) -> DevkitVehicleParameters:
        vehicle = self.source.vehicle
        return DevkitVehicleParameters(
            width=vehicle.width,
            front_length=vehicle.front_length,
            rear_length=vehicle.rear_length,
            cog_position_from_rear_axle=vehicle.cog_position_from_rear_axle,
            wheel_base=vehicle.wheel_base,
            vehicle_name="pacifica",
            vehicle_type="gen1",
            height=vehicle.height,
        )

    # --- timing ---------------------------------------------------------------------------------------------------
    @property
    def database_interval(self) -> float:
        return STEP_S

    def get_number_of_iterations(self) -> int:
        source = self.source
        return source.num_frames - source.start_index

    def get_time_point(self, iteration: int) -> TimePoint:
        return self._time_point(self.frame(iteration))

    def get_lidar_to_ego_transform(self) -> Transform:
        return np.eye(4)

    # --- route and goals ------------------------------------------------------------------------------------------
    def get_mission_goal(self) -> Optional[StateSE2]:
        x, y, heading = (float(v) for v in self.source.mission_goal)
        return StateSE2(x, y, heading)

    def get_route_roadblock_ids(self) -> List[str]:
        return [self.map_api.devkit_id(block) for block in self.source.route_roadblock_ids]

    def get_expert_goal_state(self) -> StateSE2:
        row = self.source.ego[-1]
        return StateSE2(float(row[StateIndex.X]), float(row[StateIndex.Y]), float(row[StateIndex.HEADING]))

    # --- ego ------------------------------------------------------------------------------------------------------
    def _ego(self, frame: int) -> DevkitEgoState:
        row = self.source.ego[frame]
        return DevkitEgoState.build_from_rear_axle(
            rear_axle_pose=StateSE2(float(row[StateIndex.X]), float(row[StateIndex.Y]), float(row[StateIndex.HEADING])),
            rear_axle_velocity_2d=StateVector2D(float(row[StateIndex.VELOCITY_X]), float(row[StateIndex.VELOCITY_Y])),
            rear_axle_acceleration_2d=StateVector2D(
                float(row[StateIndex.ACCELERATION_X]), float(row[StateIndex.ACCELERATION_Y])
            ),
            tire_steering_angle=float(row[StateIndex.STEERING_ANGLE]),
            time_point=self._time_point(frame),
            vehicle_parameters=self.ego_vehicle_parameters,
            angular_vel=float(row[StateIndex.ANGULAR_VELOCITY]),
            angular_accel=float(row[StateIndex.ANGULAR_ACCELERATION]),
            tire_steering_rate=float(row[StateIndex.STEERING_RATE]),
        )

    def get_ego_state_at_iteration(self, iteration: int) -> DevkitEgoState:
        return self._ego(self.frame(iteration))

    def get_expert_ego_trajectory(self) -> Generator[DevkitEgoState, None, None]:
        for iteration in range(self.get_number_of_iterations()):
            yield self.get_ego_state_at_iteration(iteration)

    def get_ego_trajectory_slice(self, start_idx: int, end_idx: int) -> Generator[DevkitEgoState, None, None]:
        for iteration in range(start_idx, end_idx):
            yield self.get_ego_state_at_iteration(iteration)

    def get_ego_past_trajectory(
        self, iteration: int, time_horizon: float, num_samples: Optional[int] = None
    ) -> Generator[DevkitEgoState, None, None]:
        for frame in self._past_frames(iteration, time_horizon, num_samples):
            yield self._ego(frame)

    def get_ego_future_trajectory(
        self, iteration: int, time_horizon: float, num_samples: Optional[int] = None
    ) -> Generator[DevkitEgoState, None, None]:
        for frame in self._future_frames(iteration, time_horizon, num_samples):
            yield self._ego(frame)

    def get_past_timestamps(
        self, iteration: int, time_horizon: float = 2.0, num_samples: Optional[int] = None
    ) -> Generator[TimePoint, None, None]:
        for frame in self._past_frames(iteration, time_horizon, num_samples):
            yield self._time_point(frame)

    def get_future_timestamps(
        self, iteration: int, time_horizon: float, num_samples: Optional[int] = None
    ) -> Generator[TimePoint, None, None]:
        for frame in self._future_frames(iteration, time_horizon, num_samples):
            yield self._time_point(frame)

    # --- tracked objects ------------------------------------------------------------------------------------------
    def _objects(self, frame: int, tokens: Optional[Set[str]] = None) -> List[Any]:
        source = self.source
        agents = source.agents
        time_us = self._time_point(frame).time_us
        objects: List[Any] = []
        for row in np.flatnonzero(agents.valid[:, frame]):
            track = agents.track_ids[row]
            if tokens is not None and track not in tokens:
                continue
            x, y, heading = (float(v) for v in agents.poses[row, frame])
            width, length = (float(v) for v in agents.sizes[row, frame])
            vx, vy = (float(v) for v in agents.velocities[row, frame])
            objects.append(
                Agent(
                    _AGENT_TYPES[AgentType(int(agents.types[row]))],
                    OrientedBox(StateSE2(x, y, heading), length, width, AGENT_HEIGHT_M),
                    StateVector2D(vx, vy),
                    SceneObjectMetadata(time_us, f"{track}@{frame}", None, track),
                )
            )
        statics = source.static_objects
        for index in range(len(statics)):
            track = f"static_{index}"
            if tokens is not None and track not in tokens:
                continue
            x, y, heading = (float(v) for v in statics.poses[index])
            width, length = (float(v) for v in statics.sizes[index])
            objects.append(
                StaticObject(
                    _STATIC_TYPES[StaticObjectType(int(statics.types[index]))],
                    OrientedBox(StateSE2(x, y, heading), length, width, STATIC_HEIGHT_M),
                    SceneObjectMetadata(time_us, f"{track}@{frame}", None, track),
                )
            )
        return objects

    def _detections(self, frame: int) -> DetectionsTracks:
        return DetectionsTracks(TrackedObjects(self._objects(frame)))

    def get_tracked_objects_at_iteration(
        self,
        iteration: int,
        future_trajectory_sampling: Optional[TrajectorySampling] = None,
    ) -> DetectionsTracks:
        return self._detections(self.frame(iteration))

    def get_tracked_objects_within_time_window_at_iteration(
        self,
        iteration: int,
        past_time_horizon: float,
        future_time_horizon: float,
        filter_track_tokens: Optional[Set[str]] = None,
        future_trajectory_sampling: Optional[TrajectorySampling] = None,
    ) -> DetectionsTracks:
        frames = [*self._past_frames(iteration, past_time_horizon, None), self.frame(iteration)]
        frames += self._future_frames(iteration, future_time_horizon, None, strict=False)
        objects = [obj for frame in frames for obj in self._objects(frame, filter_track_tokens)]
        return DetectionsTracks(TrackedObjects(objects))

    def get_past_tracked_objects(
        self,
        iteration: int,
        time_horizon: float,
        num_samples: Optional[int] = None,
        future_trajectory_sampling: Optional[TrajectorySampling] = None,
    ) -> Generator[DetectionsTracks, None, None]:
        for frame in self._past_frames(iteration, time_horizon, num_samples):
            yield self._detections(frame)

    def get_future_tracked_objects(
        self,
        iteration: int,
        time_horizon: float,
        num_samples: Optional[int] = None,
        future_trajectory_sampling: Optional[TrajectorySampling] = None,
    ) -> Generator[DetectionsTracks, None, None]:
        for frame in self._future_frames(iteration, time_horizon, num_samples):
            yield self._detections(frame)

    # --- sensors (none) -------------------------------------------------------------------------------------------
    def get_sensors_at_iteration(self, iteration: int, channels: Optional[List[Any]] = None) -> Sensors:
        self.frame(iteration)
        return Sensors(pointcloud=None, images=None)

    def get_past_sensors(
        self,
        iteration: int,
        time_horizon: float,
        num_samples: Optional[int] = None,
        channels: Optional[List[Any]] = None,
    ) -> Generator[Sensors, None, None]:
        for _ in self._past_frames(iteration, time_horizon, num_samples):
            yield Sensors(pointcloud=None, images=None)

    # --- traffic lights -------------------------------------------------------------------------------------------
    def _lights(self, frame: int) -> List[TrafficLightStatusData]:
        source = self.source
        time_us = self._time_point(frame).time_us
        return [
            TrafficLightStatusData(_LIGHTS[TrafficLightStatus(int(status))], int(self.map_api.devkit_id(lane)), time_us)
            for lane, status in zip(source.road_network.signals.lane_ids, source.light_status[frame])
        ]

    def get_traffic_light_status_at_iteration(self, iteration: int) -> Generator[TrafficLightStatusData, None, None]:
        yield from self._lights(self.frame(iteration))

    def get_past_traffic_light_status_history(
        self,
        iteration: int,
        time_horizon: float,
        num_samples: Optional[int] = None,
    ) -> Generator[TrafficLightStatuses, None, None]:
        for frame in self._past_frames(iteration, time_horizon, num_samples):
            yield TrafficLightStatuses(self._lights(frame))

    def get_future_traffic_light_status_history(
        self,
        iteration: int,
        time_horizon: float,
        num_samples: Optional[int] = None,
    ) -> Generator[TrafficLightStatuses, None, None]:
        for frame in self._future_frames(iteration, time_horizon, num_samples):
            yield TrafficLightStatuses(self._lights(frame))
