"""The devkit-free scene: validation messages naming the field, map queries, traffic lights."""

from __future__ import annotations

import pickle
from typing import Any, Callable, Dict

import numpy as np
import pytest
from shapely.geometry import Point

from flowdrive_planner.scene import (
    AgentTracks,
    AgentType,
    EgoState,
    Lane,
    MapView,
    Scene,
    StaticObjects,
    TrafficLights,
    TrafficLightStatus,
    VehicleParameters,
)


def _ego_args(frames: int = 3) -> Dict[str, Any]:
    return {
        "time_s": np.arange(frames) * 0.1,
        "rear_axle": np.zeros((frames, 3)),
        "velocity": np.zeros((frames, 2)),
        "acceleration": np.zeros((frames, 2)),
    }


def _agent_args(count: int = 2, frames: int = 3) -> Dict[str, Any]:
    return {
        "track_ids": tuple(f"t{i}" for i in range(count)),
        "types": np.zeros(count, dtype=int),
        "poses": np.zeros((count, frames, 3)),
        "velocities": np.zeros((count, frames, 2)),
        "sizes": np.ones((count, frames, 2)),
        "valid": np.ones((count, frames), dtype=bool),
    }


def _lane(lane_id: str, x0: float, x1: float, y: float = 0.0) -> Lane:
    centre = np.array([[x0, y], [x1, y]])
    return Lane(lane_id, centre, centre + np.array([0.0, 1.5]), centre - np.array([0.0, 1.5]), f"rb_{lane_id}")


def _with(args: Dict[str, Any], name: str, change: Callable[[np.ndarray], Any]) -> Dict[str, Any]:
    updated = dict(args)
    updated[name] = change(np.array(args[name], copy=True))
    return updated


def _set_item(index: tuple, value: float) -> Callable[[np.ndarray], np.ndarray]:
    def change(array: np.ndarray) -> np.ndarray:
        array[index] = value
        return array

    return change


@pytest.mark.parametrize(
    ("name", "change", "match"),
    [
        ("rear_axle", _set_item((1, 0), np.nan), "EgoState.rear_axle: expected finite"),
        ("velocity", _set_item((2, 1), np.inf), "EgoState.velocity: expected finite"),
        ("acceleration", _set_item((0, 0), -np.inf), "EgoState.acceleration: expected finite"),
        ("time_s", _set_item((0,), np.nan), "EgoState.time_s"),
        ("rear_axle", lambda a: a[:, :2], r"EgoState.rear_axle: expected shape \[3, 3\], got \[3, 2\]"),
        ("velocity", lambda a: a[:2], r"EgoState.velocity: expected shape \[3, 2\], got \[2, 2\]"),
        ("time_s", lambda a: a[::-1], "EgoState.time_s: expected strictly increasing"),
        ("time_s", lambda a: a[:0], "EgoState.time_s"),
    ],
)
def test_ego_bad_input(name: str, change: Callable, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        EgoState(**_with(_ego_args(), name, change))


def test_ego_defaults_and_properties() -> None:
    ego = EgoState.from_current(np.array([1.0, 2.0, 0.5]), np.array([3.0, 4.0]), time_s=2.0)
    assert ego.num_frames == 1 and ego.speed == pytest.approx(5.0)
    np.testing.assert_array_equal(ego.pose, [1.0, 2.0, 0.5])
    np.testing.assert_array_equal(ego.steering_angle, [0.0])
    np.testing.assert_array_equal(ego.yaw_rate, [0.0])
    assert ego.vehicle.wheel_base == pytest.approx(3.089)
    assert VehicleParameters().length == pytest.approx(4.049 + 1.127)
    with pytest.raises(ValueError, match=r"EgoState\.yaw_rate"):
        EgoState(**_ego_args(), yaw_rate=np.zeros(2))


@pytest.mark.parametrize(
    ("name", "change", "match"),
    [
        ("poses", _set_item((1, 2, 0), np.nan), "AgentTracks.poses: expected finite"),
        ("velocities", _set_item((0, 0, 1), np.inf), "AgentTracks.velocities: expected finite"),
        ("sizes", _set_item((0, 1, 0), np.nan), "AgentTracks.sizes: expected finite"),
        ("sizes", _set_item((0, 1, 0), -1.0), "AgentTracks.sizes: expected non-negative"),
        ("types", _set_item((1,), 7), "AgentTracks.types: .*unknown type 7"),
        ("types", lambda a: a[:1], r"AgentTracks.types: expected shape \[2\], got \[1\]"),
        ("poses", lambda a: a[..., :2], r"AgentTracks.poses: expected shape \[2, \*, 3\], got \[2, 3, 2\]"),
        ("velocities", lambda a: a[:, :2], r"AgentTracks.velocities: expected shape \[2, 3, 2\]"),
        ("valid", lambda a: a[:, :1], r"AgentTracks.valid: expected shape \[2, 3\]"),
        ("track_ids", lambda a: ("x", "x"), "AgentTracks.track_ids: expected unique"),
    ],
)
def test_agents_bad_input(name: str, change: Callable, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        AgentTracks(**_with(_agent_args(), name, change))


def test_agents_convert_and_empty() -> None:
    tracks = AgentTracks(**_with(_agent_args(), "types", _set_item((1,), AgentType.BICYCLE)))
    assert tracks.types.dtype == np.int64 and tracks.valid.dtype == bool
    assert tracks.track_ids == ("t0", "t1") and len(tracks) == 2 and tracks.num_frames == 3
    empty = AgentTracks.empty(5)
    assert len(empty) == 0 and empty.num_frames == 5


def test_static_objects_bad_input() -> None:
    with pytest.raises(ValueError, match=r"StaticObjects\.types: .*unknown type 4"):
        StaticObjects(np.array([4]), np.zeros((1, 3)), np.ones((1, 2)))
    with pytest.raises(ValueError, match=r"StaticObjects\.poses: expected finite"):
        StaticObjects(np.array([0]), np.array([[np.nan, 0.0, 0.0]]), np.ones((1, 2)))
    with pytest.raises(ValueError, match=r"StaticObjects.sizes: expected shape \[1, 2\]"):
        StaticObjects(np.array([0]), np.zeros((1, 3)), np.ones((1, 3)))
    assert len(StaticObjects.empty()) == 0


def test_lane_bad_input_and_polygon() -> None:
    with pytest.raises(ValueError, match=r"Lane\[l\].centerline: expected shape \[P >= 2, 2\]"):
        Lane("l", np.zeros((1, 2)), np.zeros((2, 2)), np.zeros((2, 2)), "rb")
    with pytest.raises(ValueError, match=r"Lane\[l\].left_boundary: expected finite"):
        Lane("l", np.zeros((2, 2)), np.array([[0.0, np.nan], [1.0, 1.0]]), np.zeros((2, 2)), "rb")
    with pytest.raises(ValueError, match=r"Lane\[l\].speed_limit_mps"):
        Lane("l", np.array([[0.0, 0.0], [1.0, 0.0]]), np.zeros((2, 2)), np.zeros((2, 2)), "rb", speed_limit_mps=-1.0)
    lane = _lane("a", 0.0, 10.0)
    assert lane.polygon is not None and lane.polygon.area == pytest.approx(30.0)
    assert lane.roadblock_id == "rb_a"


def test_map_queries() -> None:
    lanes = (_lane("far", 200.0, 210.0), _lane("near", 5.0, 15.0), _lane("mid", -60.0, -40.0, y=10.0))
    view = MapView(lanes)
    assert len(view) == 3 and view.index_of("mid") == 2 and view.lane("near") is lanes[1]
    with pytest.raises(KeyError, match="nope"):
        view.index_of("nope")
    np.testing.assert_array_equal(view.lanes_within(np.zeros(2), 100.0), [1, 2])
    np.testing.assert_array_equal(view.lanes_within(np.zeros(2), 4.0), [])
    np.testing.assert_allclose(
        view.min_centerline_distance(np.array([2, 0]), np.zeros(2)), [np.hypot(40.0, 10.0), 200.0]
    )
    with pytest.raises(ValueError, match=r"MapView\.lanes: expected unique"):
        MapView((lanes[0], lanes[0]))
    assert MapView().lanes_within(np.zeros(2), 100.0).shape == (0,)


def test_resampled_is_cached_and_oriented() -> None:
    centre = np.array([[0.0, 0.0], [4.0, 0.0], [10.0, 0.0]])
    lane = Lane("l", centre, (centre + np.array([0.0, 2.0]))[::-1], centre - np.array([0.0, 2.0]), "rb")
    view = MapView((lane,))
    first = view.resampled(6)
    assert view.resampled(6) is first
    centres, left, _ = first
    np.testing.assert_allclose(centres[0, :, 0], [0, 2, 4, 6, 8, 10])
    np.testing.assert_allclose(left[0], centres[0] + np.array([0.0, 2.0]))
    assert MapView().resampled(4)[0].shape == (0, 4, 2)


def test_traffic_lights() -> None:
    lights = TrafficLights({"a": 2, 7: TrafficLightStatus.GREEN})  # type: ignore[dict-item]
    assert lights.status_of("a") is TrafficLightStatus.RED
    assert lights.status_of("7") is TrafficLightStatus.GREEN
    assert lights.status_of("missing") is TrafficLightStatus.UNKNOWN
    with pytest.raises(ValueError, match=r"TrafficLights.status\['b'\]"):
        TrafficLights({"b": 9})  # type: ignore[dict-item]


def test_scene_checks_component_types() -> None:
    ego = EgoState(**_ego_args())
    with pytest.raises(ValueError, match=r"Scene\.agents: expected AgentTracks"):
        Scene(ego, agents="none")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"Scene\.ego: expected EgoState"):
        Scene(None)  # type: ignore[arg-type]
    scene = Scene(ego, route_roadblock_ids=[1, "b"])  # type: ignore[arg-type]
    assert scene.route_roadblock_ids == ("1", "b")


def test_scene_objects_own_read_only_copies() -> None:
    args, agent_args = _ego_args(), _agent_args()
    ego, agents = EgoState(**args), AgentTracks(**agent_args)
    lane_points = np.array([[0.0, 0.0], [10.0, 0.0]])
    lane = Lane("l", lane_points, lane_points + np.array([0.0, 1.5]), lane_points - np.array([0.0, 1.5]), "rb")
    statics = StaticObjects(np.array([0]), np.zeros((1, 3)), np.ones((1, 2)))
    # The caller's later writes do not reach the objects ...
    args["time_s"][-1], args["rear_axle"][-1, 0], agent_args["poses"][0, -1, 0] = np.nan, np.nan, np.nan
    lane_points[0, 0] = np.nan
    assert np.all(np.isfinite(ego.time_s)) and np.all(np.isfinite(ego.rear_axle)) and ego.time_s[-1] == 0.2
    assert np.all(np.isfinite(agents.poses)) and lane.centerline[0, 0] == 0.0
    # ... and nothing writes through them, nor makes them writable again.
    arrays = [ego.time_s, ego.rear_axle, ego.velocity, ego.acceleration, ego.steering_angle, ego.yaw_rate]
    arrays += [agents.types, agents.poses, agents.velocities, agents.sizes, agents.valid]
    arrays += [statics.types, statics.poses, statics.sizes, lane.centerline, lane.left_boundary, lane.right_boundary]
    arrays += list(MapView((lane,)).resampled(4))
    for array in arrays:
        with pytest.raises(ValueError, match="read-only"):
            array[...] = 0
        with pytest.raises(ValueError, match="WRITEABLE"):
            array.setflags(write=True)
    status = {"l": TrafficLightStatus.RED}
    lights = TrafficLights(status)
    status["l"] = TrafficLightStatus.GREEN
    assert lights.status_of("l") is TrafficLightStatus.RED and lights.status == {"l": TrafficLightStatus.RED}
    with pytest.raises(TypeError, match="does not support item assignment"):
        lights.status["l"] = TrafficLightStatus.GREEN  # type: ignore[index]
    assert pickle.loads(pickle.dumps(lights)) == lights


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (
            lambda: EgoState(**_with(_ego_args(), "velocity", _set_item((2, 0), 1e6))),
            "velocity: expected speeds <= MAX_SPEED_MPS = 100 m/s, got 1e\\+06 m/s",
        ),
        (
            lambda: EgoState(**_with(_ego_args(), "acceleration", _set_item((0, 1), -1e3))),
            "acceleration: .*MAX_ACCELERATION_MPS2 = 100",
        ),
        (lambda: EgoState(**_ego_args(), yaw_rate=np.full(3, 60.0)), r"yaw_rate: .*MAX_YAW_RATE_RADPS = 50 rad/s"),
        (lambda: EgoState(**_ego_args(), steering_angle=np.full(3, 2.0)), r"steering_angle: .*MAX_STEERING_ANGLE_RAD"),
        (
            lambda: EgoState(**_with(_ego_args(), "rear_axle", _set_item((1, 1), 2e7))),
            r"rear_axle: expected \|x\|, \|y\| <= MAX_COORDINATE_M",
        ),
        (
            lambda: EgoState(**_with(_ego_args(), "rear_axle", _set_item((1, 2), 1e9))),
            r"rear_axle: expected \|heading\| <= MAX_HEADING_RAD",
        ),
        (
            lambda: EgoState(**_with(_ego_args(), "time_s", lambda t: t * 1e-3)),
            r"time_s: expected frames at least MIN_FRAME_INTERVAL_S = 0.001 s apart, got 0.0001 s between frames 0 "
            "and 1",
        ),
        (lambda: EgoState(**_with(_ego_args(), "time_s", lambda t: t + 1e11)), r"time_s: .*MAX_TIME_S"),
        (lambda: EgoState(**_ego_args(), vehicle="car"), r"EgoState.vehicle: expected VehicleParameters"),  # type: ignore[arg-type]
        (
            lambda: VehicleParameters(width=float("nan")),
            r"VehicleParameters.width: expected a finite number in \(0, MAX_OBJECT_SIZE_M = 100\] m, got nan",
        ),
        (lambda: VehicleParameters(wheel_base=0.0), r"VehicleParameters.wheel_base"),
        (
            lambda: AgentTracks(**_with(_agent_args(), "velocities", _set_item((1, 0, 1), 500.0))),
            r"AgentTracks.velocities: .*MAX_SPEED_MPS",
        ),
        (
            lambda: AgentTracks(**_with(_agent_args(), "sizes", _set_item((0, 2, 1), 1e3))),
            r"AgentTracks.sizes: .*MAX_OBJECT_SIZE_M = 100 m",
        ),
        (
            lambda: AgentTracks(**_with(_agent_args(), "poses", _set_item((0, 0, 0), -1e8))),
            r"AgentTracks.poses: .*MAX_COORDINATE_M",
        ),
        (
            lambda: AgentTracks(**_with(_agent_args(), "valid", lambda v: np.where(v, np.nan, 0.0))),
            r"AgentTracks.valid: expected booleans",
        ),
        (
            lambda: AgentTracks(**_with(_agent_args(), "types", lambda t: np.array(["VEHICLE", "car"]))),
            r"AgentTracks.types: expected integer AgentType codes \(VEHICLE = 0, PEDESTRIAN = 1, BICYCLE = 2\), "
            "got <U7",
        ),
        (
            lambda: StaticObjects(np.array([0]), np.zeros((1, 3)), np.full((1, 2), 101.0)),
            r"StaticObjects.sizes: .*MAX_OBJECT_SIZE_M",
        ),
        (
            lambda: StaticObjects(np.array([0]), np.array([[0.0, 0.0, 1e4]]), np.ones((1, 2))),
            r"StaticObjects.poses: .*MAX_HEADING_RAD",
        ),
        (lambda: _lane("x", 0.0, 2e7), r"Lane\[x\].centerline: expected \|x\|, \|y\| <= MAX_COORDINATE_M = 1e\+07 m"),
        (
            lambda: Lane(
                "x",
                np.array([[0.0, 0.0], [1.0, 0.0]]),
                np.array([[0.0, 1.0], [1.0, 1.0]]),
                np.zeros((2, 2)),
                "rb",
                150.0,
            ),
            r"Lane\[x\].speed_limit_mps: .*MAX_SPEED_MPS = 100 m/s",
        ),
        (
            lambda: Scene(EgoState(**_ego_args()), route_roadblock_ids="rb0"),
            r"Scene.route_roadblock_ids: expected a sequence",
        ),  # type: ignore[arg-type]
        (lambda: MapView(drivable_area=(np.zeros((3, 2)),)), r"MapView.drivable_area\[0\]: expected a shapely Polygon"),  # type: ignore[arg-type]
    ],
)
def test_implausible_values_are_refused_naming_the_limit(build: Callable[[], object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        build()


@pytest.mark.parametrize(
    ("left", "right", "kind"),
    [
        ([[1.0, 2.0], [1.0, 2.0]], [[1.0, 2.0], [1.0, 2.0]], "Point"),  # every polyline collapses to one point
        ([[0.0, 0.0], [5.0, 0.0]], [[0.0, 0.0], [5.0, 0.0]], "LineString"),  # both boundaries on one line
    ],
)
def test_degenerate_lane_is_refused_at_construction(left: list, right: list, kind: str) -> None:
    centre = np.array(left)
    with pytest.raises(ValueError, match=rf"Lane\[d\].polygon: expected a lane area > 0 m\^2, got a {kind} of area 0"):
        Lane("d", centre, np.array(left), np.array(right), "rb")
    with pytest.raises(ValueError, match=r"Lane\[d\].polygon: expected a shapely Polygon or None, got Point"):
        Lane("d", np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), "rb", polygon=Point(0.0, 0.0))  # type: ignore[arg-type]


def test_plausible_limits_accept_real_values() -> None:
    times = 1.7e9 + np.arange(3) * 0.05  # devkit UNIX times, 20 Hz
    ego = EgoState(times, np.array([[6.6e5, 4.0e6, 3.1]] * 3), np.full((3, 2), 40.0), np.full((3, 2), 9.0))
    assert ego.speed == pytest.approx(np.hypot(40.0, 40.0))
    trucks = AgentTracks(**_with(_agent_args(), "sizes", lambda s: s * 25.0))
    assert trucks.sizes.max() == 25.0
