"""Lane features: query and ranking, resampling, channels, traffic lights, speed limits, route pruning."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from flowdrive_planner.features.build import build_features
from flowdrive_planner.features.config import FeatureConfig
from flowdrive_planner.features.lanes import prune_route
from flowdrive_planner.features.layout import LaneChannel
from flowdrive_planner.scene import Lane, MapView, Scene, TrafficLights, TrafficLightStatus

XY = slice(LaneChannel.X, LaneChannel.Y + 1)
DXY = slice(LaneChannel.DX, LaneChannel.DY + 1)
LEFT = slice(LaneChannel.LEFT_DX, LaneChannel.LEFT_DY + 1)
RIGHT = slice(LaneChannel.RIGHT_DX, LaneChannel.RIGHT_DY + 1)
LIGHT = slice(LaneChannel.GREEN, LaneChannel.UNKNOWN + 1)


def _scene(kit: SimpleNamespace, lanes: list, ego_pose: tuple = (0.0, 0.0, 0.0), **kwargs: object) -> Scene:
    return Scene(kit.ego_at(ego_pose), map=MapView(tuple(lanes)), **kwargs)  # type: ignore[arg-type]


def test_straight_lane_channels_in_rotated_ego_frame(kit: SimpleNamespace) -> None:
    # Ego at (10, 10) facing +y; a lane from (10, 20) to (10, 58) with irregular vertex spacing is straight ahead.
    centre = np.array([[10.0, 20.0], [10.0, 21.0], [10.0, 40.0], [10.0, 58.0]])
    lane = Lane("l", centre, centre + np.array([-1.5, 0.0]), centre + np.array([2.0, 0.0]), "rb")
    lanes = build_features(_scene(kit, [lane], (10.0, 10.0, np.pi / 2))).lanes.numpy()
    expected_x = 10.0 + 2.0 * np.arange(20)  # 38 m in 19 equal steps
    np.testing.assert_allclose(lanes[0, :, LaneChannel.X], expected_x, atol=1e-5)
    np.testing.assert_allclose(lanes[0, :, LaneChannel.Y], 0.0, atol=1e-5)
    np.testing.assert_allclose(lanes[0, :-1, DXY], np.tile([2.0, 0.0], (19, 1)), atol=1e-5)
    np.testing.assert_array_equal(lanes[0, -1, DXY], [0.0, 0.0])
    np.testing.assert_allclose(lanes[0, :, LEFT], np.tile([0.0, 1.5], (20, 1)), atol=1e-5)
    np.testing.assert_allclose(lanes[0, :, RIGHT], np.tile([0.0, -2.0], (20, 1)), atol=1e-5)
    np.testing.assert_array_equal(lanes[0, :, LIGHT], np.tile([0, 0, 0, 1], (20, 1)))
    assert not lanes[1:].any()


def test_curved_lane_resampled_to_equal_arc_length_with_endpoints(kit: SimpleNamespace) -> None:
    angles = np.sort(np.concatenate([[0.0, np.pi / 2], np.random.default_rng(0).uniform(0, np.pi / 2, 300)]))
    radius = 30.0
    centre = radius * np.stack([np.sin(angles), 1.0 - np.cos(angles)], -1)  # quarter circle, starts at the ego
    lane = Lane("arc", centre, centre * 0.9, centre * 1.1, "rb")
    row = build_features(_scene(kit, [lane])).lanes.numpy()[0]
    np.testing.assert_allclose(row[0, XY], centre[0], atol=1e-5)
    np.testing.assert_allclose(row[-1, XY], centre[-1], atol=1e-4)
    chords = np.linalg.norm(row[:-1, DXY], axis=-1)
    expected_chord = 2 * radius * np.sin(np.pi / 4 / 19)  # 19 equal arcs of (pi/2 * r) / 19
    np.testing.assert_allclose(chords, expected_chord, rtol=2e-3)


def test_reversed_boundaries_are_oriented_like_the_centreline(kit: SimpleNamespace) -> None:
    centre = np.array([[0.0, 0.0], [30.0, 0.0]])
    lane = Lane("l", centre, (centre + np.array([0.0, 2.0]))[::-1], (centre - np.array([0.0, 2.0]))[::-1], "rb")
    row = build_features(_scene(kit, [lane])).lanes.numpy()[0]
    np.testing.assert_allclose(row[:, LEFT], np.tile([0.0, 2.0], (20, 1)), atol=1e-5)
    np.testing.assert_allclose(row[:, RIGHT], np.tile([0.0, -2.0], (20, 1)), atol=1e-5)


def test_query_radius_and_ranking_by_nearest_centreline_vertex(kit: SimpleNamespace) -> None:
    # "sparse" passes 5 m from the ego but its vertices are 50 m away; "short" has a vertex 20 m away.
    sparse = kit.straight_lane("sparse", (-50.0, 5.0), (50.0, 5.0), num_points=2)
    short = kit.straight_lane("short", (20.0, -10.0), (30.0, -10.0), num_points=2)
    outside = kit.straight_lane("outside", (104.0, 0.0), (150.0, 0.0))  # polygon starts 104 m away
    touching = kit.straight_lane("touching", (98.5, 20.0), (98.5, 60.0), width=3.0)  # polygon edge at 97 m
    scene = _scene(kit, [outside, sparse, touching, short])
    lanes = build_features(scene).lanes.numpy()
    np.testing.assert_allclose(lanes[:3, 0, XY], [[20.0, -10.0], [-50.0, 5.0], [98.5, 20.0]], atol=1e-5)
    assert not lanes[3:].any()


def test_keeps_the_nearest_num_lanes(kit: SimpleNamespace) -> None:
    lanes = [kit.straight_lane(f"l{i}", (2.0 + i, -1.0), (2.0 + i, 1.0)) for i in range(12)][::-1]
    built = build_features(_scene(kit, lanes), FeatureConfig(num_lanes=5)).lanes.numpy()
    np.testing.assert_allclose(built[:, 0, LaneChannel.X], [2, 3, 4, 5, 6], atol=1e-5)


def test_traffic_lights_and_speed_limits(kit: SimpleNamespace) -> None:
    lanes = [
        kit.straight_lane(f"l{i}", (5.0 * i + 1, 0.0), (5.0 * i + 4, 0.0), speed_limit_mps=limit)
        for i, limit in enumerate([None, 13.4, 0.0, 20.0])
    ]
    lights = TrafficLights({"l0": TrafficLightStatus.RED, "l1": TrafficLightStatus.YELLOW, "l3": 0})  # type: ignore[dict-item]
    features = build_features(_scene(kit, lanes, traffic_lights=lights))
    lane_lights = features.lanes.numpy()[:4, :, LIGHT]
    for row, one_hot in enumerate(np.eye(4)[[2, 1, 3, 0]]):
        np.testing.assert_array_equal(lane_lights[row], np.tile(one_hot, (20, 1)))
    np.testing.assert_allclose(features.lanes_speed_limit.numpy()[:5, 0], [0.0, 13.4, 0.0, 20.0, 0.0], rtol=1e-6)
    np.testing.assert_array_equal(features.lanes_has_speed_limit.numpy()[:5, 0], [False, True, True, True, False])


@pytest.mark.parametrize(
    ("route", "present", "expected"),
    [
        (["A", "B", "C", "D", "E"], {"B", "C", "E"}, ["B", "C"]),
        (["A", "B", "C"], {"A", "C"}, ["A"]),
        (["A", "B", "C"], {"C", "B", "A"}, ["A", "B", "C"]),
        (["A", "B"], {"X"}, []),
        ([], {"A"}, []),
        (["X", "Y", "A", "A", "B"], {"A", "B"}, ["A", "A", "B"]),
    ],
)
def test_prune_route_first_connected_run(route: list, present: set, expected: list) -> None:
    assert prune_route(route, present) == expected


def _route_scene(kit: SimpleNamespace, route: tuple) -> Scene:
    # Nearest first: a@rbA (2 m), b@rbX (4 m), c@rbB (6 m), d@rbA (8 m), e@rbC (10 m), f@rbB (12 m).
    specs = [("a", "rbA"), ("b", "rbX"), ("c", "rbB"), ("d", "rbA"), ("e", "rbC"), ("f", "rbB")]
    lanes = [
        kit.straight_lane(name, (2.0 * i + 2, -1.0), (2.0 * i + 2, 1.0), roadblock, speed_limit_mps=float(i))
        for i, (name, roadblock) in enumerate(specs)
    ]
    return _scene(kit, lanes, route_roadblock_ids=route)


def test_route_lanes_and_is_route(kit: SimpleNamespace) -> None:
    # rbD is not in the query, so the route run is rbA, rbB; rbC comes after the break.
    features = build_features(_route_scene(kit, ("rbZ", "rbA", "rbB", "rbD", "rbC")))
    np.testing.assert_array_equal(features.lanes_is_route.numpy()[:7, 0], [1, 0, 1, 1, 0, 1, 0])
    route_lanes, lanes = features.route_lanes.numpy(), features.lanes.numpy()
    np.testing.assert_array_equal(route_lanes[:4], lanes[[0, 2, 3, 5]])
    assert not route_lanes[4:].any()
    np.testing.assert_array_equal(features.route_lanes_speed_limit.numpy()[:5, 0], [0, 2, 3, 5, 0])
    np.testing.assert_array_equal(features.route_lanes_has_speed_limit.numpy()[:5, 0], [1, 1, 1, 1, 0])


def test_is_route_beyond_stored_route_lanes_default_and_official(kit: SimpleNamespace) -> None:
    scene = _route_scene(kit, ("rbA", "rbB"))
    fixed = build_features(scene, FeatureConfig(num_route_lanes=2))
    np.testing.assert_array_equal(fixed.lanes_is_route.numpy()[:6, 0], [1, 0, 1, 1, 0, 1])
    official = build_features(scene, FeatureConfig(num_route_lanes=2, official_is_route=True))
    np.testing.assert_array_equal(official.lanes_is_route.numpy()[:6, 0], [1, 0, 1, 0, 0, 0])
    np.testing.assert_array_equal(official.route_lanes.numpy(), fixed.route_lanes.numpy())


def test_no_route_gives_no_route_lanes(kit: SimpleNamespace) -> None:
    features = build_features(_route_scene(kit, ()))
    assert not features.lanes_is_route.numpy().any() and not features.route_lanes.numpy().any()
