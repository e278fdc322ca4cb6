"""The inputs of ``benchmarks/fuzz.py``: base scenes, a scene as plain writable arguments (:class:`Parts`), and
one mutation per defect class (:data:`CLASSES`), each drawing its variant from a numpy generator."""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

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
from flowdrive_planner.validation import (
    MAX_ACCELERATION_MPS2,
    MAX_COORDINATE_M,
    MAX_OBJECT_SIZE_M,
    MAX_SPEED_MPS,
    MAX_YAW_RATE_RADPS,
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


# --- mutations ----------------------------------------------------------------------------------------------------
Mutation = Callable[[Parts, Rng], Optional[Callable[[Scene, Parts], None]]]
"""Edits ``parts`` before construction; may return a hook that writes into the scene / the parts afterwards."""

FLOAT_FIELDS = (
    ("ego", "time_s"),
    ("ego", "rear_axle"),
    ("ego", "velocity"),
    ("ego", "acceleration"),
    ("ego", "steering_angle"),
    ("ego", "yaw_rate"),
    ("agents", "poses"),
    ("agents", "velocities"),
    ("agents", "sizes"),
    ("statics", "poses"),
    ("statics", "sizes"),
    ("lane", "centerline"),
    ("lane", "left_boundary"),
    ("lane", "right_boundary"),
)


def _pick_array(parts: Parts, rng: Rng) -> Tuple[Dict[str, Any], str]:
    """A random non-empty float array field of ``parts`` (its owning dict and key)."""
    while True:
        group, name = FLOAT_FIELDS[int(rng.integers(len(FLOAT_FIELDS)))]
        if group == "lane":
            lanes = parts.lane_list()
            if not lanes:
                continue
            owner = lanes[int(rng.integers(len(lanes)))]
        else:
            owner = getattr(parts, group)
        if np.asarray(owner[name]).size:
            return owner, name


def _set_random(array: np.ndarray, rng: Rng, value: float) -> None:
    array[tuple(int(rng.integers(size)) for size in array.shape)] = value


def _special(rng: Rng) -> float:
    return float(rng.choice([np.nan, np.inf, -np.inf]))


def nan_before(parts: Parts, rng: Rng) -> None:
    """NaN / inf in one entry of a float field (or a lane speed limit) before construction."""
    if rng.random() < 0.1 and parts.lane_list():
        parts.lane_list()[0]["speed_limit_mps"] = _special(rng)
        return None
    owner, name = _pick_array(parts, rng)
    array = np.array(owner[name], dtype=np.float64)
    _set_random(array, rng, _special(rng))
    owner[name] = array
    return None


AFTER_TARGETS = (
    "ego.time_s",
    "ego.yaw_rate",
    "ego.rear_axle",
    "ego.velocity",
    "ego.steering_angle",
    "agents.poses",
    "agents.valid",
    "static_objects.poses",
    "map.centerline",
    "map.resampled",
    "traffic_lights.status",
)


def nan_after(parts: Parts, rng: Rng) -> Callable[[Scene, Parts], None]:
    """NaN / inf written after construction: into the caller's arrays and through the scene's own."""
    target = AFTER_TARGETS[int(rng.integers(len(AFTER_TARGETS)))]
    value = _special(rng)
    how = int(rng.integers(3))

    def write(scene: Scene, source: Parts) -> None:
        group, name = target.split(".")
        if group == "traffic_lights":
            for status in (scene.traffic_lights.status, source.lights):
                with contextlib.suppress(TypeError):  # a read-only mapping: the expected outcome
                    status[scene.map.lanes[0].id if scene.map.lanes else "x"] = "garbage"  # type: ignore[index]
            return
        if group == "map":
            if not scene.map.lanes:
                return
            arrays = [scene.map.lanes[0].centerline] if name == "centerline" else list(scene.map.resampled(20))
            caller = None
        else:
            holder = getattr(scene, group)
            arrays = [getattr(holder, name)]
            caller = {"ego": source.ego, "agents": source.agents, "static_objects": source.statics}[group].get(name)
        for array in arrays:
            if array.size == 0:
                continue
            written = True if array.dtype == bool else value
            try:
                if how == 0:
                    array[-1] = written
                elif how == 1:
                    array.setflags(write=True)
                    array[...] = written
                else:
                    np.copyto(array, written)
            except ValueError:
                pass  # the scene refuses writes (read-only): the expected outcome
        if isinstance(caller, np.ndarray) and caller.size and caller.flags.writeable:
            caller[...] = True if caller.dtype == bool else value  # the caller's own array, after construction

    return write


def absurd_magnitude(parts: Parts, rng: Rng) -> None:
    """One entry, or a whole field, multiplied by 10^k or set to +-10^k (k up to 308)."""
    owner, name = _pick_array(parts, rng)
    array = np.array(owner[name], dtype=np.float64)
    magnitude = 10.0 ** float(rng.uniform(2, 308))
    if rng.random() < 0.5:
        _set_random(array, rng, magnitude * float(rng.choice([-1.0, 1.0])))
    else:
        with np.errstate(over="ignore"):
            array = array * magnitude
    owner[name] = array
    return None


def plausible_extremes(parts: Parts, rng: Rng) -> None:
    """Values just inside the limits: fast, hard-braking, spinning ego, huge agents, far-away coordinates."""
    choice = int(rng.integers(6))
    ego, agents = parts.ego, parts.agents
    if choice == 0:
        ego["velocity"] = np.array(ego["velocity"]) * 0 + [MAX_SPEED_MPS * 0.99, 0.0]
    elif choice == 1:
        ego["acceleration"] = np.array(ego["acceleration"]) * 0 - [MAX_ACCELERATION_MPS2 * 0.99, 0.0]
    elif choice == 2:
        ego["yaw_rate"] = np.full_like(np.asarray(ego["yaw_rate"], dtype=float), MAX_YAW_RATE_RADPS * 0.99)
        ego["steering_angle"] = np.full_like(np.asarray(ego["steering_angle"], dtype=float), 1.5)
    elif choice == 3 and np.asarray(agents["sizes"]).size:
        agents["sizes"] = np.full_like(np.asarray(agents["sizes"], dtype=float), MAX_OBJECT_SIZE_M * 0.99)
    elif choice == 4 and np.asarray(agents["velocities"]).size:
        agents["velocities"] = np.array(agents["velocities"]) * 0 - MAX_SPEED_MPS * 0.7
    else:  # shift the whole scene near the coordinate limit
        offset = rng.uniform(-1, 1, 2) * MAX_COORDINATE_M * 0.9
        shift = np.array([*offset, 0.0])
        ego["rear_axle"] = np.array(ego["rear_axle"]) + shift
        agents["poses"] = np.array(agents["poses"]) + shift
        parts.statics["poses"] = np.array(parts.statics["poses"]) + shift
        for lane in parts.lane_list():
            for key in ("centerline", "left_boundary", "right_boundary"):
                lane[key] = lane[key] + offset
        parts.drivable_area = ()
    return None


def frameless_agents(parts: Parts, rng: Rng) -> None:
    """Agents with 0 history frames, agents never valid, valid only in the past, or a one-frame history."""
    agents = parts.agents
    count = max(len(agents["track_ids"]), 1 + int(rng.integers(4)))
    choice = int(rng.integers(4))
    if choice == 0:
        frames = 0
    elif choice == 3:
        frames = 1
    else:
        frames = HISTORY
    parts.agents = {
        "track_ids": tuple(f"z{index}" for index in range(count)),
        "types": rng.integers(0, 3, count),
        "poses": np.concatenate([rng.normal(10.0, 10.0, (count, frames, 2)), np.zeros((count, frames, 1))], -1),
        "velocities": rng.normal(0.0, 3.0, (count, frames, 2)),
        "sizes": np.ones((count, frames, 2)),
        "valid": np.ones((count, frames), dtype=bool),
    }
    if choice == 1:
        parts.agents["valid"][:] = False
    elif choice == 2:
        parts.agents["valid"][:, -1] = False
    return None


def _collapse(lane: Dict[str, Any], rng: Rng) -> None:
    choice = int(rng.integers(7))
    first = np.array(lane["centerline"][0], dtype=np.float64)
    if choice == 0:  # every polyline collapses to one point
        for key in ("centerline", "left_boundary", "right_boundary"):
            lane[key] = np.tile(first, (int(rng.integers(2, 5)), 1))
    elif choice == 1:  # the boundaries on one line
        lane["left_boundary"] = np.array(lane["centerline"])
        lane["right_boundary"] = np.array(lane["centerline"])
    elif choice == 2:  # only the centreline collapses
        lane["centerline"] = np.tile(first, (2, 1))
    elif choice == 3:  # crossing boundaries (a bow tie)
        lane["left_boundary"] = np.array(lane["left_boundary"])[::-1]
    elif choice == 4:  # two points only
        for key in ("centerline", "left_boundary", "right_boundary"):
            lane[key] = np.array(lane[key])[[0, -1]]
    elif choice == 5:  # duplicated vertices everywhere
        for key in ("centerline", "left_boundary", "right_boundary"):
            lane[key] = np.repeat(np.array(lane[key]), 3, axis=0)
    else:  # a one-point polyline
        key = ("centerline", "left_boundary", "right_boundary")[int(rng.integers(3))]
        lane[key] = np.array(lane[key])[:1]


def degenerate_lanes(parts: Parts, rng: Rng) -> None:
    """One to three lanes collapsed (to a point, a line), crossed, shortened or with duplicated vertices."""
    lanes = parts.lane_list()
    for _ in range(1 + int(rng.integers(3))):
        if lanes:
            _collapse(lanes[int(rng.integers(len(lanes)))], rng)
    return None


def empty_map(parts: Parts, rng: Rng) -> None:
    """No lanes; lanes only far away; or no drivable area."""
    choice = int(rng.integers(3))
    if choice == 0:
        parts.lanes, parts.drivable_area = [], ()
    elif choice == 1:
        for lane in parts.lane_list():
            for key in ("centerline", "left_boundary", "right_boundary"):
                lane[key] = lane[key] + 500.0
    else:
        parts.drivable_area = ()
    return None


def missing_route(parts: Parts, rng: Rng) -> None:
    """An empty route, unknown roadblocks, a reversed or repeated route, or a route of the wrong type."""
    route = list(parts.route)
    options: List[Any] = [
        (),
        ("nowhere", "none"),
        tuple(reversed(route)),
        tuple(route * 3),
        tuple(route[1:]),
        "rb0",
        None,
        [1, 2, 3],
        (None,),
        7,
    ]
    parts.route = options[int(rng.integers(len(options)))]
    return None


def huge_counts(parts: Parts, rng: Rng) -> None:
    """Hundreds to thousands of agents or static objects, or hundreds of lanes."""
    choice = int(rng.integers(3))
    if choice == 0:
        count = int(rng.integers(300, 3000))
        frames = HISTORY
        parts.agents = {
            "track_ids": tuple(f"h{index}" for index in range(count)),
            "types": rng.integers(0, 3, count),
            "poses": np.concatenate(
                [rng.uniform(-80, 80, (count, frames, 2)), rng.uniform(-3, 3, (count, frames, 1))], -1
            ),
            "velocities": rng.normal(0.0, 5.0, (count, frames, 2)),
            "sizes": rng.uniform(0.3, 5.0, (count, frames, 2)),
            "valid": rng.random((count, frames)) < 0.9,
        }
    elif choice == 1:
        count = int(rng.integers(100, 2000))
        parts.statics = {
            "types": rng.integers(0, 4, count),
            "poses": np.concatenate([rng.uniform(-80, 80, (count, 2)), rng.uniform(-3, 3, (count, 1))], -1),
            "sizes": rng.uniform(0.1, 3.0, (count, 2)),
        }
    else:
        lanes = parts.lane_list()
        copies = []
        for repeat in range(1, int(rng.integers(5, 40))):
            for lane in lanes:
                shifted = dict(lane, id=f"{lane['id']}#{repeat}", roadblock_id=f"{lane['roadblock_id']}#{repeat}")
                shift = np.array([0.0, repeat * 0.7])
                for key in ("centerline", "left_boundary", "right_boundary"):
                    shifted[key] = lane[key] + shift
                copies.append(shifted)
        lanes.extend(copies)
    return None


def wrong_dtypes_shapes(parts: Parts, rng: Rng) -> None:
    """A field transposed, cut, given an extra axis, made a scalar, None, a ragged list, strings, complex, objects,
    or a torch tensor; or a non-numeric scalar where a number or a sequence belongs."""
    choice = int(rng.integers(12))
    if choice >= 10:
        scalar_options: List[Tuple[Dict[str, Any], str, Any]] = [
            (parts.ego, "vehicle", (2.0, 4.0)),
            (parts.agents, "track_ids", 5),
            (parts.agents, "track_ids", None),
            (parts.ego, "vehicle", None),
        ]
        if parts.lane_list():
            lane = parts.lane_list()[0]
            scalar_options += [
                (lane, "speed_limit_mps", "fast"),
                (lane, "successors", None),
                (lane, "successors", "l1_0"),
                (lane, "id", None),
            ]
        owner, name, value = scalar_options[int(rng.integers(len(scalar_options)))]
        owner[name] = value
        return None
    owner, name = _pick_array(parts, rng)
    array = np.asarray(owner[name], dtype=np.float64)
    replacements: List[Any] = [
        array.T,
        array[..., :-1] if array.ndim > 1 else array[:-1],
        array[None],
        float(array.flat[0]),
        None,
        [*[list(row) for row in np.atleast_2d(array)][:1], [1.0]],
        array.astype(str),
        array.astype(np.complex128) + 1j,
        np.array([object()] * array.size, dtype=object).reshape(array.shape),
        torch.from_numpy(array.astype(np.float32)),
    ]
    owner[name] = replacements[choice]
    return None


def string_types(parts: Parts, rng: Rng) -> None:
    """Agent or static types as names, unknown codes, fractions, negative codes or booleans."""
    key = "agents" if rng.random() < 0.6 else "statics"
    owner = getattr(parts, key)
    count = len(np.asarray(owner["types"]))
    if count == 0:
        count = 1
        if key == "agents":
            frameless_agents(parts, rng)
            owner = parts.agents
            count = len(owner["track_ids"])
        else:
            owner.update(types=np.zeros(1), poses=np.array([[5.0, 0.0, 0.0]]), sizes=np.ones((1, 2)))
    names = ["VEHICLE", "car", "PEDESTRIAN", "0", "1.0", ""]
    options: List[Any] = [
        np.array([names[int(i)] for i in rng.integers(len(names), size=count)]),
        np.full(count, 7),
        np.full(count, -1),
        np.full(count, 0.5),
        np.ones(count, dtype=bool),
        [AgentType.VEHICLE] * count,
        np.full(count, 2**40),
    ]
    owner["types"] = options[int(rng.integers(len(options)))]
    return None


def time_anomalies(parts: Parts, rng: Rng) -> None:
    """Timestamps reversed, repeated, too close, huge, negative, or a one-frame ego history."""
    ego = parts.ego
    times = np.asarray(ego["time_s"], dtype=np.float64)
    choice = int(rng.integers(6))
    if choice == 0:
        ego["time_s"] = times[::-1]
    elif choice == 1 and times.size > 1:
        times = times.copy()
        times[-1] = times[-2]
        ego["time_s"] = times
    elif choice == 2:
        ego["time_s"] = times * 1e-4
    elif choice == 3:
        ego["time_s"] = times + float(rng.choice([1.7e9, 1e11, -1e9]))
    elif choice == 4:
        for key in ("time_s", "rear_axle", "velocity", "acceleration", "steering_angle", "yaw_rate"):
            ego[key] = np.asarray(ego[key])[-1:]
    else:  # 0.05 s frames (20 Hz) instead of 0.1 s
        ego["time_s"] = times * 0.5
    return None


def odd_lights(parts: Parts, rng: Rng) -> None:
    """Lights with unknown states, names instead of codes, integer keys, every lane red, or not a mapping."""
    ids = [lane.id for lane in parts.base_map.lanes] or ["x"]
    options: List[Any] = [
        {ids[0]: 9},
        {ids[0]: "RED"},
        {ids[0]: None},
        {index: 2 for index in range(len(ids))},
        dict.fromkeys(ids, TrafficLightStatus.RED),
        dict.fromkeys(ids, TrafficLightStatus.YELLOW),
        [("a", 1)],
        None,
    ]
    parts.lights = options[int(rng.integers(len(options)))]
    return None


def ego_off_map(parts: Parts, rng: Rng) -> None:
    """Ego far from the lanes, reversed, across the road, or inside another agent."""
    ego = parts.ego
    poses = np.array(ego["rear_axle"], dtype=np.float64)
    choice = int(rng.integers(4))
    if choice == 0:
        poses[:, :2] += rng.uniform(60, 5000) * np.array([np.cos(rng.uniform(0, 6.3)), np.sin(rng.uniform(0, 6.3))])
    elif choice == 1:
        poses[:, 2] += np.pi
    elif choice == 2:
        poses[:, 2] += np.pi / 2
    else:
        agent_poses = np.asarray(parts.agents["poses"])
        if agent_poses.size:
            poses[-1, :2] = agent_poses[0, -1, :2]
    ego["rear_axle"] = poses
    return None


def odd_vehicle(parts: Parts, rng: Rng) -> None:
    """Ego vehicle dimensions zero, negative, NaN, huge, tiny, or a wheel base longer than the car."""
    name = [item.name for item in dataclasses.fields(VehicleParameters)][int(rng.integers(7))]
    value: Any = [0.0, -1.0, np.nan, 1e6, 1e-3, 50.0, "2.0", True][int(rng.integers(8))]
    parts.ego["vehicle"] = {name: value}  # VehicleParameters(**...) at construction
    if rng.random() < 0.3:
        parts.ego["vehicle"] = {"wheel_base": 4.0, "front_length": 1.0, "rear_length": 0.5}
    return None


def duplicates_and_links(parts: Parts, rng: Rng) -> None:
    """Duplicate track or lane ids, successors to missing lanes, a lane its own successor, a cycle."""
    choice = int(rng.integers(4))
    ids = list(parts.agents["track_ids"])
    lanes = parts.lane_list()
    if choice == 0 and len(ids) > 1:
        parts.agents["track_ids"] = tuple([ids[0]] * len(ids))
    elif choice == 1 and len(lanes) > 1:
        lanes[1]["id"] = lanes[0]["id"]
    elif choice == 2 and lanes:
        lanes[0]["successors"] = ("missing", lanes[0]["id"])
    elif lanes:
        for lane in lanes:
            lane["successors"] = tuple(other["id"] for other in lanes[:3])
            lane["predecessors"] = tuple(other["id"] for other in lanes[-3:])
    return None


def crowding(parts: Parts, rng: Rng) -> None:
    """Agents and cones on top of ego, zero-size agents, agents moving backwards fast, pedestrians everywhere."""
    ego_pose = np.asarray(parts.ego["rear_axle"], dtype=np.float64)[-1]
    count = 1 + int(rng.integers(20))
    choice = int(rng.integers(3))
    poses = np.tile(ego_pose, (count, HISTORY, 1)) + rng.normal(0.0, 1.0, (count, HISTORY, 3))
    sizes = np.zeros((count, HISTORY, 2)) if choice == 1 else rng.uniform(0.3, 6.0, (count, HISTORY, 2))
    parts.agents = {
        "track_ids": tuple(f"c{index}" for index in range(count)),
        "types": np.full(count, AgentType.PEDESTRIAN) if choice == 2 else rng.integers(0, 3, count),
        "poses": poses,
        "velocities": rng.normal(-20.0 if choice == 0 else 0.0, 5.0, (count, HISTORY, 2)),
        "sizes": sizes,
        "valid": np.ones((count, HISTORY), dtype=bool),
    }
    parts.statics = {
        "types": rng.integers(0, 4, count),
        "poses": poses[:, -1] + rng.normal(0.0, 2.0, (count, 3)),
        "sizes": rng.uniform(0.0, 3.0, (count, 2)),
    }
    return None


def mixed(parts: Parts, rng: Rng) -> Optional[Callable[[Scene, Parts], None]]:
    """Two or three mutations of the other classes, one after the other (the last write hook kept; a mutation that
    cannot apply to what an earlier one left, e.g. ids of a ``None`` track list, is skipped)."""
    names = [name for name in CLASSES if name != "mixed"]
    hook = None
    for index in rng.choice(len(names), size=int(rng.integers(2, 4)), replace=False):
        with contextlib.suppress(TypeError, ValueError, IndexError, KeyError, AttributeError):
            hook = CLASSES[names[int(index)]](parts, rng) or hook
    return hook


CLASSES: Dict[str, Mutation] = {
    "nan_before_construction": nan_before,
    "nan_after_construction": nan_after,
    "absurd_magnitude": absurd_magnitude,
    "plausible_extremes": plausible_extremes,
    "frameless_agents": frameless_agents,
    "degenerate_lanes": degenerate_lanes,
    "empty_map": empty_map,
    "missing_route": missing_route,
    "huge_counts": huge_counts,
    "wrong_dtypes_shapes": wrong_dtypes_shapes,
    "string_types": string_types,
    "time_anomalies": time_anomalies,
    "odd_traffic_lights": odd_lights,
    "ego_off_map": ego_off_map,
    "odd_vehicle": odd_vehicle,
    "duplicates_and_links": duplicates_and_links,
    "crowding": crowding,
    "mixed": mixed,
}
