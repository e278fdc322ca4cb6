"""The devkit-free scene: everything the planner knows at one planning instant, in global coordinates.

A :class:`Scene` is what both worlds produce: the nuPlan adapters convert devkit objects into it, the synthetic
world generates it directly. Units are SI (m, s, rad, m/s, m/s^2); poses are ``(x, y, heading)`` in the global map
frame; histories are ordered oldest first, the last row being the current frame.

Every scene object owns its data: the arrays are checked, copied and made read-only at construction
(:func:`~flowdrive_planner.validation.owned_array`), so what was validated is what is planned, whatever the caller
writes into its own arrays afterwards. Values beyond the plausibility limits of :mod:`flowdrive_planner.validation`
(:data:`~flowdrive_planner.validation.MAX_SPEED_MPS` and the others) are refused with a ``ValueError`` naming the
field and the limit.
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Dict, Iterator, Mapping, Optional, Tuple

import numpy as np

from flowdrive_planner.map_view import Lane, MapView
from flowdrive_planner.validation import (
    MAX_ACCELERATION_MPS2,
    MAX_OBJECT_SIZE_M,
    MAX_SPEED_MPS,
    MAX_STEERING_ANGLE_RAD,
    MAX_TIME_S,
    MAX_YAW_RATE_RADPS,
    MIN_FRAME_INTERVAL_S,
    check_bool_mask,
    check_box_sizes,
    check_enum_codes,
    check_global_poses,
    check_ids,
    check_magnitude,
    owned_array,
    read_only,
    set_field,
)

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
    """Ego vehicle geometry [m]; the defaults are the nuPlan Chrysler Pacifica (``get_pacifica_parameters``).

    Every dimension is a finite number in (0, MAX_OBJECT_SIZE_M].
    """

    width: float = 2.297
    front_length: float = 4.049
    rear_length: float = 1.127
    wheel_base: float = 3.089
    rear_axle_to_center: float = 1.461
    cog_position_from_rear_axle: float = 1.67
    height: float = 1.777

    def __post_init__(self) -> None:
        for item in dataclasses.fields(self):
            value = getattr(self, item.name)
            number = isinstance(value, numbers.Real) and not isinstance(value, bool)
            if not (number and 0 < float(value) <= MAX_OBJECT_SIZE_M):
                raise ValueError(
                    f"VehicleParameters.{item.name}: expected a finite number in (0, MAX_OBJECT_SIZE_M = "
                    f"{MAX_OBJECT_SIZE_M:g}] m, got {value!r}"
                )
            set_field(self, item.name, float(value))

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
        time_s = owned_array("EgoState.time_s", self.time_s, (None,))
        frames = time_s.shape[0]
        if frames < 1:
            raise ValueError("EgoState.time_s: expected shape [H >= 1], got [0]")
        check_magnitude("EgoState.time_s", time_s, MAX_TIME_S, "MAX_TIME_S", "s")
        steps = np.diff(time_s)
        if frames > 1 and not np.all(steps > 0):
            raise ValueError(f"EgoState.time_s: expected strictly increasing timestamps, got {time_s.tolist()}")
        if frames > 1 and not np.all(steps >= MIN_FRAME_INTERVAL_S):
            first = int(np.argmin(steps))
            raise ValueError(
                f"EgoState.time_s: expected frames at least MIN_FRAME_INTERVAL_S = {MIN_FRAME_INTERVAL_S:g} s apart, "
                f"got {steps[first]:g} s between frames {first} and {first + 1}"
            )
        set_field(self, "time_s", time_s)
        rear_axle = owned_array("EgoState.rear_axle", self.rear_axle, (frames, 3))
        check_global_poses("EgoState.rear_axle", rear_axle)
        set_field(self, "rear_axle", rear_axle)
        velocity = owned_array("EgoState.velocity", self.velocity, (frames, 2))
        check_magnitude("EgoState.velocity", velocity, MAX_SPEED_MPS, "MAX_SPEED_MPS", "m/s", "speeds", axis=True)
        set_field(self, "velocity", velocity)
        acceleration = owned_array("EgoState.acceleration", self.acceleration, (frames, 2))
        check_magnitude(
            "EgoState.acceleration",
            acceleration,
            MAX_ACCELERATION_MPS2,
            "MAX_ACCELERATION_MPS2",
            "m/s^2",
            "|acceleration|",
            axis=True,
        )
        set_field(self, "acceleration", acceleration)
        limits = (
            ("steering_angle", MAX_STEERING_ANGLE_RAD, "MAX_STEERING_ANGLE_RAD", "rad"),
            ("yaw_rate", MAX_YAW_RATE_RADPS, "MAX_YAW_RATE_RADPS", "rad/s"),
        )
        for name, limit, limit_name, unit in limits:
            value = getattr(self, name)
            value = read_only(np.zeros(frames)) if value is None else owned_array(f"EgoState.{name}", value, (frames,))
            check_magnitude(f"EgoState.{name}", value, limit, limit_name, unit)
            set_field(self, name, value)
        if not isinstance(self.vehicle, VehicleParameters):
            raise ValueError(f"EgoState.vehicle: expected VehicleParameters, got {type(self.vehicle).__name__}")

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
        ids = check_ids("AgentTracks.track_ids", self.track_ids)
        if len(set(ids)) != len(ids):
            raise ValueError(f"AgentTracks.track_ids: expected unique ids, got {len(ids) - len(set(ids))} duplicates")
        count = len(ids)
        set_field(self, "track_ids", ids)
        set_field(self, "types", check_enum_codes("AgentTracks.types", self.types, (count,), AgentType))
        poses = owned_array("AgentTracks.poses", self.poses, (count, None, 3))
        check_global_poses("AgentTracks.poses", poses)
        frames = poses.shape[1]
        set_field(self, "poses", poses)
        velocities = owned_array("AgentTracks.velocities", self.velocities, (count, frames, 2))
        check_magnitude(
            "AgentTracks.velocities", velocities, MAX_SPEED_MPS, "MAX_SPEED_MPS", "m/s", "speeds", axis=True
        )
        set_field(self, "velocities", velocities)
        sizes = owned_array("AgentTracks.sizes", self.sizes, (count, frames, 2))
        check_box_sizes("AgentTracks.sizes", sizes)
        set_field(self, "sizes", sizes)
        set_field(self, "valid", check_bool_mask("AgentTracks.valid", self.valid, (count, frames)))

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
        types = check_enum_codes("StaticObjects.types", self.types, (None,), StaticObjectType)
        count = types.shape[0]
        set_field(self, "types", types)
        poses = owned_array("StaticObjects.poses", self.poses, (count, 3))
        check_global_poses("StaticObjects.poses", poses)
        set_field(self, "poses", poses)
        sizes = owned_array("StaticObjects.sizes", self.sizes, (count, 2))
        check_box_sizes("StaticObjects.sizes", sizes)
        set_field(self, "sizes", sizes)

    @classmethod
    def empty(cls) -> StaticObjects:
        """No static objects."""
        return cls(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 2)))

    def __len__(self) -> int:
        return int(self.types.shape[0])


class _FrozenStatus(Mapping[str, TrafficLightStatus]):
    """A read-only lane id -> status mapping (picklable, equal to a dict with the same items)."""

    def __init__(self, items: Dict[str, TrafficLightStatus]) -> None:
        self._items = items

    def __getitem__(self, key: str) -> TrafficLightStatus:
        return self._items[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return repr(self._items)


@dataclass(frozen=True)
class TrafficLights:
    """Traffic-light states at the current frame, keyed by lane(-connector) id; absent ids are UNKNOWN.

    ``status`` is converted into a read-only mapping (``str`` ids, :class:`TrafficLightStatus` values).
    """

    status: Mapping[str, TrafficLightStatus] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.status, Mapping):
            raise ValueError(
                "TrafficLights.status: expected a mapping lane id -> TrafficLightStatus, "
                f"got {type(self.status).__name__}"
            )
        converted = {}
        for lane_id, status in self.status.items():
            try:
                converted[str(lane_id)] = TrafficLightStatus(status)
            except (TypeError, ValueError):
                raise ValueError(
                    f"TrafficLights.status[{lane_id!r}]: expected a TrafficLightStatus, got {status!r}"
                ) from None
        set_field(self, "status", _FrozenStatus(converted))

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
        route = check_ids("Scene.route_roadblock_ids", self.route_roadblock_ids, "roadblock ids")
        set_field(self, "route_roadblock_ids", route)
