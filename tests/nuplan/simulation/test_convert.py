"""Devkit -> Scene conversion and plan -> devkit states, on hand-built devkit objects with known answers."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("nuplan")

import numpy as np
from nuplan.common.actor_state.tracked_objects_types import TrackedObjectType
from nuplan.common.maps.maps_datatypes import TrafficLightStatusData, TrafficLightStatusType

from flowdrive_planner.nuplan.simulation.convert import (
    ConversionConfig,
    SceneConverter,
    agents_from_observations,
    ego_history_from_states,
    static_objects_from_observation,
    traffic_lights_from_data,
)
from flowdrive_planner.nuplan.simulation.maps import MapConverter
from flowdrive_planner.nuplan.simulation.trajectory import extend_constant_velocity, plan_to_ego_states
from flowdrive_planner.scene import AgentType, StaticObjectType, TrafficLightStatus
from tests.nuplan.devkit_world import (
    LANE_WIDTH,
    DevkitMap,
    agent,
    detections,
    ego_state,
    road_lanes,
    static_object,
)

T0 = 1_600_000_000_000_000  # [us]


def _history(frames: int = 22, speed: float = 8.0, y: float = -LANE_WIDTH / 2):
    return [
        ego_state(speed * (k - frames + 1) * 0.1, y, 0.0, speed, T0 + k * 100_000, ax=0.5, yaw_rate=0.01)
        for k in range(frames)
    ]


# ------------------------------------------------------------------------------------------------------------------
def test_ego_history_keeps_the_last_frames_relative_times_and_body_quantities() -> None:
    ego = ego_history_from_states(_history(22), frames=21)
    assert ego.num_frames == 21
    np.testing.assert_allclose(ego.time_s, np.arange(-20, 1) * 0.1, atol=1e-9)
    np.testing.assert_allclose(ego.pose, [0.0, -LANE_WIDTH / 2, 0.0], atol=1e-9)
    np.testing.assert_allclose(ego.velocity[-1], [8.0, 0.0])
    np.testing.assert_allclose(ego.acceleration[-1], [0.5, 0.0])
    np.testing.assert_allclose(ego.yaw_rate, 0.01)
    assert ego.vehicle.wheel_base == pytest.approx(3.089)
    assert ego.vehicle.rear_axle_to_center == pytest.approx(1.461)


def test_agents_are_ordered_by_first_appearance_with_validity_and_world_velocity() -> None:
    frames = [detections([agent("a", 10.0 + k, 0.0, 0.1, 5.0, 1.0)]) for k in range(3)]
    frames[2] = detections(
        [
            agent("a", 12.0, 0.0, 0.1, 5.0, 1.0),
            agent("p", 3.0, 4.0, 1.0, 0.0, 1.2, kind=TrackedObjectType.PEDESTRIAN, width=0.6, length=0.7),
            static_object("cone", 7.0, 1.0, TrackedObjectType.TRAFFIC_CONE),
        ]
    )
    tracks = agents_from_observations(frames, frames=21)
    assert tracks.track_ids == ("a", "p")
    assert tracks.types.tolist() == [AgentType.VEHICLE, AgentType.PEDESTRIAN]
    assert tracks.valid.tolist() == [[True, True, True], [False, False, True]]
    np.testing.assert_allclose(tracks.poses[0, :, 0], [10.0, 11.0, 12.0])
    np.testing.assert_allclose(tracks.velocities[0, 2], [5.0, 1.0])
    np.testing.assert_allclose(tracks.sizes[1, 2], [0.6, 0.7])  # (width, length)
    statics = static_objects_from_observation(frames[-1])
    assert statics.types.tolist() == [StaticObjectType.TRAFFIC_CONE]
    np.testing.assert_allclose(statics.poses, [[7.0, 1.0, 0.0]])


def test_no_agents_give_an_empty_track_set() -> None:
    tracks = agents_from_observations([detections([]), detections([])])
    assert len(tracks) == 0 and tracks.num_frames == 2


def _light(status: TrafficLightStatusType, lane_id: int) -> TrafficLightStatusData:
    return TrafficLightStatusData(status, lane_id, 0)


def test_traffic_lights_keep_green_and_red_only_and_red_wins() -> None:
    data = [
        _light(TrafficLightStatusType.GREEN, 1),
        _light(TrafficLightStatusType.YELLOW, 2),
        _light(TrafficLightStatusType.UNKNOWN, 3),
        _light(TrafficLightStatusType.GREEN, 4),
        _light(TrafficLightStatusType.RED, 4),
    ]
    lights = traffic_lights_from_data(iter(data))
    assert lights.status == {"1": TrafficLightStatus.GREEN, "4": TrafficLightStatus.RED}
    assert lights.status_of("2") == TrafficLightStatus.UNKNOWN
    kept = traffic_lights_from_data(data, keep_yellow=True)
    assert kept.status_of("2") == TrafficLightStatus.YELLOW
    assert traffic_lights_from_data(None).status == {}


# ------------------------------------------------------------------------------------------------------------------
def test_map_conversion_round_trips_the_lane_geometry_and_topology() -> None:
    lanes = road_lanes()
    world = DevkitMap(lanes)
    view = MapConverter(radius_m=200.0).map_view(world, 0.0, 0.0)
    assert sorted(lane.id for lane in view.lanes) == sorted(lane.id for lane in lanes)
    for original in lanes:
        converted = view.lane(original.id)
        np.testing.assert_allclose(converted.centerline, original.centerline)
        np.testing.assert_allclose(converted.left_boundary, original.left_boundary)
        np.testing.assert_allclose(converted.right_boundary, original.right_boundary)
        assert converted.roadblock_id == original.roadblock_id
        assert converted.speed_limit_mps == original.speed_limit_mps
        assert converted.successors == original.successors
        assert converted.predecessors == original.predecessors
        assert converted.is_connector == original.is_connector
        assert converted.polygon.equals(original.polygon)
    assert len(view.drivable_area) == 3  # rb0, rbc1, rb2


def test_map_window_filters_objects_and_the_view_is_reused_while_it_does_not_change() -> None:
    world = DevkitMap(road_lanes())
    converter = MapConverter(radius_m=10.0)
    near = converter.map_view(world, -10.0, 0.0)
    assert sorted(lane.id for lane in near.lanes) == ["l0_0", "l0_1"]  # connectors start at x = 30
    assert converter.map_view(world, -9.0, 0.0) is near
    farther = converter.map_view(world, 25.0, 0.0)
    assert sorted(lane.id for lane in farther.lanes) == ["c1_0", "c1_1", "l0_0", "l0_1"]
    assert farther.lane("l0_0") is near.lane("l0_0")  # lanes are converted once per id


def test_scene_converter_builds_the_scene_from_devkit_parts() -> None:
    world = DevkitMap(road_lanes())
    frames = [detections([agent("lead", 20.0 + 0.5 * k, -LANE_WIDTH / 2, 0.0, 5.0, 0.0)]) for k in range(22)]
    lights = [_light(TrafficLightStatusType.RED, 0)]
    converter = SceneConverter(ConversionConfig(map_radius_m=100.0))
    scene = converter.build(_history(22), frames, lights, world, ["rb0", "rb0", "rbc1", "rb2"])
    assert scene.ego.num_frames == 21 and scene.agents.num_frames == 21
    assert scene.route_roadblock_ids == ("rb0", "rbc1", "rb2")  # deduplicated
    assert scene.traffic_lights.status == {"0": TrafficLightStatus.RED}
    assert len(scene.map) == 6


# ------------------------------------------------------------------------------------------------------------------
def test_route_correction_prepends_the_blocks_from_ego_to_a_route_that_starts_ahead() -> None:
    converter = SceneConverter()
    scene = converter.build(_history(3), [detections([])] * 3, None, DevkitMap(road_lanes()), ["rb2"])
    assert scene.route_roadblock_ids == ("rb0", "rbc1", "rb2")


def test_route_correction_fills_gaps_and_drops_unknown_ids() -> None:
    converter = SceneConverter()
    scene = converter.build(_history(3), [detections([])] * 3, None, DevkitMap(road_lanes()), ["rb0", "zz", "rb2"])
    assert scene.route_roadblock_ids == ("rb0", "rbc1", "rb2")


def test_route_correction_cuts_a_loop_through_an_overlapping_connector() -> None:
    from shapely.geometry import box

    # rb2 links to a second connector block that covers the same intersection area as rbc1 (a U-turn back).
    world = DevkitMap(
        road_lanes(), extra_links={"rb2": ["loop"]}, extra_blocks={"loop": (box(32.0, -3.5, 48.0, 3.5), True)}
    )
    scene = SceneConverter().build(_history(3), [detections([])] * 3, None, world, ["rb0", "rbc1", "rb2", "loop"])
    assert scene.route_roadblock_ids == ("rb0", "rbc1", "rb2")


def test_route_correction_can_be_switched_off() -> None:
    config = ConversionConfig(route_correction=False)
    scene = SceneConverter(config).build(_history(3), [detections([])] * 3, None, DevkitMap(road_lanes()), ["rb2"])
    assert scene.route_roadblock_ids == ("rb2",)


def test_conversion_config_rejects_unknown_keys_and_bad_values() -> None:
    with pytest.raises(ValueError, match="unknown keys"):
        ConversionConfig.from_dict({"map_radius": 10.0})
    with pytest.raises(ValueError, match="history_frames"):
        ConversionConfig(history_frames=1)
    assert ConversionConfig.from_dict({"route": {"gap_depth": 5}}).route.gap_depth == 5


# ------------------------------------------------------------------------------------------------------------------
def test_plan_to_ego_states_on_a_straight_line_has_constant_body_velocity() -> None:
    current = ego_state(1.0, 2.0, 0.5, 6.0, T0)
    times = np.arange(41) * 0.1
    direction = np.array([math.cos(0.5), math.sin(0.5)])
    poses = np.concatenate([np.array([1.0, 2.0]) + 6.0 * times[:, None] * direction, np.full((41, 1), 0.5)], -1)
    states = plan_to_ego_states(poses, times, current)
    assert len(states) == 41 and states[0] is current
    assert [s.time_us - T0 for s in states[:3]] == [0, 100_000, 200_000]
    for state in states[1:]:
        velocity = state.dynamic_car_state.rear_axle_velocity_2d
        assert velocity.x == pytest.approx(6.0) and velocity.y == pytest.approx(0.0, abs=1e-9)
        assert state.dynamic_car_state.rear_axle_acceleration_2d.x == pytest.approx(0.0, abs=1e-6)
        assert state.tire_steering_angle == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose([states[-1].rear_axle.x, states[-1].rear_axle.y], poses[-1, :2])


def test_plan_to_ego_states_on_a_circle_has_the_curvature_steering_angle() -> None:
    radius, speed = 20.0, 5.0
    times = np.arange(41) * 0.1
    angles = speed * times / radius  # counter-clockwise around (0, radius), starting at the origin heading +x
    poses = np.stack([radius * np.sin(angles), radius - radius * np.cos(angles), angles], -1)
    states = plan_to_ego_states(poses, times, ego_state(0.0, 0.0, 0.0, speed, T0))
    middle = states[20]
    assert middle.dynamic_car_state.angular_velocity == pytest.approx(speed / radius, rel=1e-3)
    assert middle.tire_steering_angle == pytest.approx(math.atan(3.089 / radius), rel=1e-3)
    assert middle.dynamic_car_state.rear_axle_velocity_2d.x == pytest.approx(speed, rel=1e-3)
    assert middle.dynamic_car_state.rear_axle_acceleration_2d.y == pytest.approx(speed**2 / radius, rel=2e-2)


def test_plan_to_ego_states_rejects_bad_plans() -> None:
    current = ego_state(0.0, 0.0, 0.0, 1.0, T0)
    with pytest.raises(ValueError, match="poses"):
        plan_to_ego_states(np.zeros((1, 3)), np.zeros(1), current)
    with pytest.raises(ValueError, match="finite"):
        plan_to_ego_states(np.full((3, 3), np.nan), np.arange(3) * 0.1, current)


def test_constant_velocity_extension_continues_the_last_segment() -> None:
    times = np.arange(41) * 0.1
    poses = np.stack([3.0 * times, np.zeros(41), np.zeros(41)], -1)
    extended, extended_times = extend_constant_velocity(poses, times, 80)
    assert extended.shape == (81, 3)
    np.testing.assert_allclose(extended_times, np.arange(81) * 0.1)
    np.testing.assert_allclose(extended[:, 0], 3.0 * extended_times)
    same, _ = extend_constant_velocity(poses, times, 40)
    assert same is poses
