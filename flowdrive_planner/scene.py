"""The devkit-free scene: everything the planner knows at one planning instant, in global coordinates.

A :class:`Scene` is what both worlds produce: the nuPlan adapters convert devkit objects into it, the synthetic
world generates it directly. Units are SI (m, s, rad, m/s, m/s^2); poses are ``(x, y, heading)`` in the global map
frame; histories are ordered oldest first, the last row being the current frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Mapping, Optional, Tuple

import numpy as np

from flowdrive_planner.map_view import Lane, MapView
from flowdrive_planner.validation import check_array, check_enum, set_field

__all__ = [
    "AgentTracks",
    "AgentType",
    "EgoState",
    "Lane",
    "MapView",
    "Scene",
    "StaticObjectType",
    "StaticObjects",
    "TrafficLightStatus",
    "TrafficLights",
    "VehicleParameters",
]


class AgentType(IntEnum):
    """Dynamic agent classes, in the order of the feature one-hot."""

    VEHICLE = 0
    PEDESTRIAN = 1
    BICYCLE = 2


class StaticObjectType(IntEnum):
    """Static object classes, in the order of the feature one-hot."""

    CZONE_SIGN = 0
    BARRIER = 1
    TRAFFIC_CONE = 2
    GENERIC_OBJECT = 3


class TrafficLightStatus(IntEnum):
    """Traffic-light states, in the order of the lane feature one-hot."""

    GREEN = 0
    YELLOW = 1
    RED = 2
    UNKNOWN = 3


@dataclass(frozen=True)
class VehicleParameters:
    """Ego vehicle geometry [m]; the defaults are the nuPlan Chrysler Pacifica (``get_pacifica_parameters``)."""

    width: float = 2.297
    front_length: float = 4.049
    rear_length: float = 1.127
    wheel_base: float = 3.089
    rear_axle_to_center: float = 1.461
    cog_position_from_rear_axle: float = 1.67
    height: float = 1.777

    @property
    def length(self) -> float:
        """Bumper-to-bumper length [m]."""
        return self.front_length + self.rear_length


@dataclass(frozen=True, eq=False)
class EgoState:
    """Ego history of ``H >= 1`` frames, oldest first; the last frame is the current one.

    Attributes:
        time_s: ``[H]`` timestamps [s], strictly increasing.
        rear_axle: ``[H, 3]`` global rear-axle poses (x [m], y [m], heading [rad]).
        velocity: ``[H, 2]`` rear-axle velocity in the body frame of each frame [m/s].
        acceleration: ``[H, 2]`` rear-axle acceleration in the body frame [m/s^2].
        steering_angle: ``[H]`` front-wheel steering angle [rad]; zeros if not given.
        yaw_rate: ``[H]`` yaw rate [rad/s]; zeros if not given.
        vehicle: geometry of the ego vehicle.
    """

    time_s: np.ndarray
    rear_axle: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    steering_angle: Optional[np.ndarray] = None
    yaw_rate: Optional[np.ndarray] = None
    vehicle: VehicleParameters = field(default_factory=VehicleParameters)

    def __post_init__(self) -> None:
        time_s = check_array("EgoState.time_s", self.time_s, (None,))
        frames = time_s.shape[0]
        if frames < 1:
            raise ValueError("EgoState.time_s: expected shape [H >= 1], got [0]")
        if frames > 1 and not np.all(np.diff(time_s) > 0):
            raise ValueError(f"EgoState.time_s: expected strictly increasing timestamps, got {time_s.tolist()}")
        set_field(self, "time_s", time_s)
        set_field(self, "rear_axle", check_array("EgoState.rear_axle", self.rear_axle, (frames, 3)))
        set_field(self, "velocity", check_array("EgoState.velocity", self.velocity, (frames, 2)))
        set_field(self, "acceleration", check_array("EgoState.acceleration", self.acceleration, (frames, 2)))
        for name in ("steering_angle", "yaw_rate"):
            value = getattr(self, name)
            value = np.zeros(frames) if value is None else check_array(f"EgoState.{name}", value, (frames,))
            set_field(self, name, value)

    @classmethod
    def from_current(
        cls,
        rear_axle: np.ndarray,
        velocity: np.ndarray = (0.0, 0.0),  # type: ignore[assignment]
        acceleration: np.ndarray = (0.0, 0.0),  # type: ignore[assignment]
        time_s: float = 0.0,
        vehicle: Optional[VehicleParameters] = None,
    ) -> EgoState:
        """A one-frame history (no past) at ``rear_axle`` (x, y, heading)."""
        return cls(
            time_s=np.array([time_s]),
            rear_axle=np.asarray(rear_axle, dtype=np.float64)[None],
            velocity=np.asarray(velocity, dtype=np.float64)[None],
            acceleration=np.asarray(acceleration, dtype=np.float64)[None],
            vehicle=vehicle or VehicleParameters(),
        )

    @property
    def num_frames(self) -> int:
        """Number of history frames ``H``, current included."""
        return int(self.time_s.shape[0])

    @property
    def pose(self) -> np.ndarray:
        """Current global rear-axle pose ``[3]``."""
        return self.rear_axle[-1]

    @property
    def speed(self) -> float:
        """Current speed [m/s] (norm of the body-frame velocity)."""
        return float(np.hypot(*self.velocity[-1]))


@dataclass(frozen=True, eq=False)
class AgentTracks:
    """Dynamic agents over ``H`` history frames, oldest first (last = current).

    Attributes:
        track_ids: ``Na`` unique identifiers.
        types: ``[Na]`` :class:`AgentType` values.
        poses: ``[Na, H, 3]`` global box-centre poses (x [m], y [m], heading [rad]).
        velocities: ``[Na, H, 2]`` global-frame velocities [m/s].
        sizes: ``[Na, H, 2]`` box (width, length) [m].
        valid: ``[Na, H]`` True where the agent was observed in that frame.
    """

    track_ids: Tuple[str, ...]
    types: np.ndarray
    poses: np.ndarray
    velocities: np.ndarray
    sizes: np.ndarray
    valid: np.ndarray

    def __post_init__(self) -> None:
        ids = tuple(str(track_id) for track_id in self.track_ids)
        if len(set(ids)) != len(ids):
            raise ValueError(f"AgentTracks.track_ids: expected unique ids, got {len(ids) - len(set(ids))} duplicates")
        count = len(ids)
        set_field(self, "track_ids", ids)
        types = check_array("AgentTracks.types", self.types, (count,))
        set_field(self, "types", check_enum("AgentTracks.types", types, AgentType))
        poses = check_array("AgentTracks.poses", self.poses, (count, None, 3))
        frames = poses.shape[1]
        set_field(self, "poses", poses)
        set_field(self, "velocities", check_array("AgentTracks.velocities", self.velocities, (count, frames, 2)))
        sizes = check_array("AgentTracks.sizes", self.sizes, (count, frames, 2))
        if np.any(sizes < 0):
            raise ValueError("AgentTracks.sizes: expected non-negative (width, length), got a negative size")
        set_field(self, "sizes", sizes)
        set_field(self, "valid", check_array("AgentTracks.valid", self.valid, (count, frames), dtype=bool))

    @classmethod
    def empty(cls, num_frames: int = 21) -> AgentTracks:
        """No agents, with ``num_frames`` history frames."""
        return cls(
            (),
            np.zeros(0),
            np.zeros((0, num_frames, 3)),
            np.zeros((0, num_frames, 2)),
            np.zeros((0, num_frames, 2)),
            np.zeros((0, num_frames), dtype=bool),
        )

    def __len__(self) -> int:
        return len(self.track_ids)

    @property
    def num_frames(self) -> int:
        """Number of history frames ``H``."""
        return int(self.poses.shape[1])


@dataclass(frozen=True, eq=False)
class StaticObjects:
    """Static obstacles at the current frame.

    Attributes:
        types: ``[Ns]`` :class:`StaticObjectType` values.
        poses: ``[Ns, 3]`` global box-centre poses.
        sizes: ``[Ns, 2]`` box (width, length) [m].
    """

    types: np.ndarray
    poses: np.ndarray
    sizes: np.ndarray

    def __post_init__(self) -> None:
        types = check_array("StaticObjects.types", self.types, (None,))
        count = types.shape[0]
        set_field(self, "types", check_enum("StaticObjects.types", types, StaticObjectType))
        set_field(self, "poses", check_array("StaticObjects.poses", self.poses, (count, 3)))
        sizes = check_array("StaticObjects.sizes", self.sizes, (count, 2))
        if np.any(sizes < 0):
            raise ValueError("StaticObjects.sizes: expected non-negative (width, length), got a negative size")
        set_field(self, "sizes", sizes)

    @classmethod
    def empty(cls) -> StaticObjects:
        """No static objects."""
        return cls(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 2)))

    def __len__(self) -> int:
        return int(self.types.shape[0])


@dataclass(frozen=True)
class TrafficLights:
    """Traffic-light states at the current frame, keyed by lane(-connector) id; absent ids are UNKNOWN."""

    status: Mapping[str, TrafficLightStatus] = field(default_factory=dict)

    def __post_init__(self) -> None:
        converted = {}
        for lane_id, status in self.status.items():
            try:
                converted[str(lane_id)] = TrafficLightStatus(status)
            except ValueError:
                raise ValueError(
                    f"TrafficLights.status[{lane_id!r}]: expected a TrafficLightStatus, got {status!r}"
                ) from None
        set_field(self, "status", converted)

    def status_of(self, lane_id: str) -> TrafficLightStatus:
        """State of the light controlling ``lane_id`` (UNKNOWN if none is reported)."""
        return self.status.get(lane_id, TrafficLightStatus.UNKNOWN)


@dataclass(frozen=True, eq=False)
class Scene:
    """One planning instant: ego history, agents, static objects, map, lights and route.

    Attributes:
        ego: ego history (last frame = now).
        agents: dynamic agents over the history.
        static_objects: static obstacles now.
        map: the map view around the ego.
        traffic_lights: light states now.
        route_roadblock_ids: roadblock ids of the mission route, in driving order.
    """

    ego: EgoState
    agents: AgentTracks = field(default_factory=AgentTracks.empty)
    static_objects: StaticObjects = field(default_factory=StaticObjects.empty)
    map: MapView = field(default_factory=MapView)
    traffic_lights: TrafficLights = field(default_factory=TrafficLights)
    route_roadblock_ids: Tuple[str, ...] = ()

    def __post_init__(self) -> None:
        checks = (
            ("ego", self.ego, EgoState),
            ("agents", self.agents, AgentTracks),
            ("static_objects", self.static_objects, StaticObjects),
            ("map", self.map, MapView),
            ("traffic_lights", self.traffic_lights, TrafficLights),
        )
        for name, value, expected in checks:
            if not isinstance(value, expected):
                raise ValueError(f"Scene.{name}: expected {expected.__name__}, got {type(value).__name__}")
        set_field(self, "route_roadblock_ids", tuple(str(roadblock) for roadblock in self.route_roadblock_ids))
