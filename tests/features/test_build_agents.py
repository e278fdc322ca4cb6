"""Neighbour and static-object features: frame transform, selection, history filling, padding."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from flowdrive_planner.features.agents import fill_history, select_agents
from flowdrive_planner.features.build import build_features
from flowdrive_planner.features.config import FeatureConfig
from flowdrive_planner.features.layout import AgentChannel, StaticChannel
from flowdrive_planner.scene import AgentTracks, AgentType, Scene, StaticObjects


def _current(features: np.ndarray, row: int = 0) -> np.ndarray:
    return features[row, -1]


def test_agent_ahead_with_ego_at_origin(kit: SimpleNamespace) -> None:
    tracks = kit.agents([(10.0, 0.0, np.pi / 2)], velocities=[(0.0, 5.0)], sizes=[(2.0, 4.5)], num_frames=21)
    agents = build_features(Scene(kit.ego_at((0.0, 0.0, 0.0)), tracks)).neighbor_agents_past.numpy()
    np.testing.assert_allclose(_current(agents), [10, 0, 0, 1, 0, 5, 2.0, 4.5, 1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(agents[0], np.repeat(agents[0, -1:], 21, axis=0))  # constant history
    assert not agents[1:].any()


@pytest.mark.parametrize("ego_pose", [(100.0, -50.0, 0.7), (-3.0, 8.0, -2.9), (0.0, 0.0, np.pi)])
def test_agent_ahead_with_moved_and_rotated_ego(kit: SimpleNamespace, ego_pose: tuple) -> None:
    x, y, heading = ego_pose
    forward = np.array([np.cos(heading), np.sin(heading)])
    left = np.array([-forward[1], forward[0]])
    position = np.array([x, y]) + 10.0 * forward
    tracks = kit.agents([(*position, heading + np.pi / 2)], velocities=[5.0 * left])
    agents = build_features(Scene(kit.ego_at(ego_pose), tracks)).neighbor_agents_past.numpy()
    np.testing.assert_allclose(_current(agents)[:6], [10, 0, 0, 1, 0, 5], atol=1e-5)


def test_pedestrian_and_bicycle_one_hot_on_every_frame(kit: SimpleNamespace) -> None:
    tracks = kit.agents(
        [(5.0, 0.0, 0.0), (6.0, 0.0, 0.0)], types=[AgentType.PEDESTRIAN, AgentType.BICYCLE], num_frames=21
    )
    agents = build_features(Scene(kit.ego_at((0.0, 0.0, 0.0)), tracks)).neighbor_agents_past.numpy()
    np.testing.assert_array_equal(agents[0, :, AgentChannel.VEHICLE :], np.tile([0, 1, 0], (21, 1)))
    np.testing.assert_array_equal(agents[1, :, AgentChannel.VEHICLE :], np.tile([0, 0, 1], (21, 1)))


def test_rows_sorted_nearest_first_and_absent_agents_dropped(kit: SimpleNamespace) -> None:
    xs = [30.0, -5.0, 12.0, 7.0]
    valid = np.ones((4, 3), dtype=bool)
    valid[2, -1] = False  # not observed now -> not a candidate
    tracks = kit.agents([(x, 0.0, 0.0) for x in xs], num_frames=3, valid=valid)
    agents = build_features(Scene(kit.ego_at((0.0, 0.0, 0.0)), tracks)).neighbor_agents_past.numpy()
    np.testing.assert_allclose(agents[:3, -1, AgentChannel.X], [-5.0, 7.0, 30.0])
    assert not agents[3:].any()


def _line_of_agents(kit: SimpleNamespace, distances: list, types: list) -> AgentTracks:
    return kit.agents([(d, 0.0, 0.0) for d in distances], types=types)


def test_over_capacity_keeps_ten_nearest_ped_bikes_and_nearest_vehicles(kit: SimpleNamespace) -> None:
    # 15 pedestrians/bicycles at 1..15 m, 25 vehicles at 20..44 m: 10 ped/bikes + 25 vehicles = 35 > 32,
    # so the 3 farthest of those (vehicles at 42, 43, 44 m) are cut; ped/bikes at 11..15 m never get in.
    ped_distances = [float(d) for d in range(1, 16)]
    vehicle_distances = [float(d) for d in range(20, 45)]
    types = [AgentType.PEDESTRIAN if d % 2 else AgentType.BICYCLE for d in range(1, 16)] + [AgentType.VEHICLE] * 25
    tracks = _line_of_agents(kit, ped_distances + vehicle_distances, types)
    agents = build_features(Scene(kit.ego_at((0.0, 0.0, 0.0)), tracks)).neighbor_agents_past.numpy()
    expected = [float(d) for d in range(1, 11)] + [float(d) for d in range(20, 42)]
    np.testing.assert_allclose(agents[:, -1, AgentChannel.X], expected)
    assert agents[:10, -1, AgentChannel.VEHICLE].sum() == 0 and agents[10:, -1, AgentChannel.VEHICLE].all()


def test_over_capacity_refills_free_slots_with_further_pedestrians(kit: SimpleNamespace) -> None:
    # 30 pedestrians at 1..30 m and 5 vehicles at 100..104 m: 10 + 5 = 15, refilled with pedestrians 11..27 m.
    distances = [float(d) for d in range(1, 31)] + [float(d) for d in range(100, 105)]
    tracks = _line_of_agents(kit, distances, [AgentType.PEDESTRIAN] * 30 + [AgentType.VEHICLE] * 5)
    agents = build_features(Scene(kit.ego_at((0.0, 0.0, 0.0)), tracks)).neighbor_agents_past.numpy()
    expected = [float(d) for d in range(1, 28)] + [float(d) for d in range(100, 105)]
    np.testing.assert_allclose(agents[:, -1, AgentChannel.X], expected)


def test_within_capacity_keeps_everyone_without_ped_bike_cap(kit: SimpleNamespace) -> None:
    distances = [float(d) for d in range(1, 26)]
    tracks = _line_of_agents(kit, distances, [AgentType.PEDESTRIAN] * 20 + [AgentType.VEHICLE] * 5)
    agents = build_features(Scene(kit.ego_at((0.0, 0.0, 0.0)), tracks)).neighbor_agents_past.numpy()
    np.testing.assert_allclose(agents[:25, -1, AgentChannel.X], distances)
    assert not agents[25:].any()


def test_select_agents_direct() -> None:
    distances = np.array([5.0, 1.0, 3.0, 2.0, 4.0])
    is_ped = np.array([True, True, False, True, False])
    np.testing.assert_array_equal(select_agents(distances, is_ped, 10, 0), [1, 3, 2, 4, 0])
    # 3 slots, at most 1 ped: ped@1 + vehicles@3,4 -> [1, 2, 4]
    np.testing.assert_array_equal(select_agents(distances, is_ped, 3, 1), [1, 2, 4])
    # 4 slots, at most 1 ped: ped@1 + vehicles@3,4, refilled with ped@2 -> [1, 3, 2, 4]
    np.testing.assert_array_equal(select_agents(distances, is_ped, 4, 1), [1, 3, 2, 4])


def test_fill_history_uses_nearest_later_frame_and_pads_front() -> None:
    valid = np.array([[False, True, False, False, True], [True, False, True, True, True]])
    np.testing.assert_array_equal(fill_history(valid, 5), [[1, 1, 4, 4, 4], [0, 2, 2, 3, 4]])
    np.testing.assert_array_equal(fill_history(valid, 3), [[4, 4, 4], [2, 3, 4]])
    np.testing.assert_array_equal(fill_history(valid, 7), [[1, 1, 1, 1, 4, 4, 4], [0, 0, 0, 2, 2, 3, 4]])


def test_history_gaps_short_and_long_histories(kit: SimpleNamespace) -> None:
    frames = 5
    poses = np.zeros((1, frames, 3))
    poses[0, :, 0] = np.arange(frames) + 10.0  # x = 10, 11, 12, 13, 14
    valid = np.array([[False, True, False, True, True]])
    tracks = AgentTracks(("a",), np.array([0]), poses, np.zeros((1, frames, 2)), np.ones((1, frames, 2)), valid)
    scene = Scene(kit.ego_at((0.0, 0.0, 0.0)), tracks)
    config = FeatureConfig(history_frames=8)
    xs = build_features(scene, config).neighbor_agents_past.numpy()[0, :, AgentChannel.X]
    np.testing.assert_allclose(xs, [11, 11, 11, 11, 11, 13, 13, 14])
    xs = build_features(scene, FeatureConfig(history_frames=2)).neighbor_agents_past.numpy()[0, :, AgentChannel.X]
    np.testing.assert_allclose(xs, [13, 14])


def test_velocity_is_rotated_not_made_relative(kit: SimpleNamespace) -> None:
    tracks = kit.agents([(0.0, 20.0, 0.0)], velocities=[(3.0, 4.0)])
    ego = kit.ego_at((0.0, 0.0, np.pi / 2), velocity=(10.0, 0.0))
    agents = build_features(Scene(ego, tracks)).neighbor_agents_past.numpy()
    np.testing.assert_allclose(_current(agents)[AgentChannel.X : AgentChannel.VY + 1], [20, 0, 0, -1, 4, -3], atol=1e-5)


def test_static_objects_nearest_five_with_one_hot(kit: SimpleNamespace) -> None:
    xs = np.array([40.0, 3.0, 25.0, -8.0, 60.0, 15.0, -1.0])
    poses = np.stack([xs, np.zeros(7), np.full(7, 0.5)], -1)
    objects = StaticObjects(types=np.array([0, 1, 2, 3, 0, 1, 2]), poses=poses, sizes=np.tile([1.0, 2.0], (7, 1)))
    ego = kit.ego_at((0.0, 0.0, 0.0))
    statics = build_features(Scene(ego, static_objects=objects)).static_objects.numpy()
    np.testing.assert_allclose(statics[:, StaticChannel.X], [-1, 3, -8, 15, 25])
    np.testing.assert_allclose(statics[:, StaticChannel.COS], np.cos(0.5), rtol=1e-6)
    np.testing.assert_allclose(statics[:, StaticChannel.SIN], np.sin(0.5), rtol=1e-6)
    np.testing.assert_array_equal(statics[:, StaticChannel.WIDTH : StaticChannel.LENGTH + 1], np.tile([1, 2], (5, 1)))
    np.testing.assert_array_equal(statics[:, StaticChannel.CZONE_SIGN :], np.eye(4)[[2, 1, 3, 1, 2]])


def test_static_padding_rows_zero(kit: SimpleNamespace) -> None:
    objects = StaticObjects(types=np.array([3]), poses=np.array([[5.0, 5.0, 0.0]]), sizes=np.ones((1, 2)))
    statics = build_features(Scene(kit.ego_at((0.0, 0.0, 0.0)), static_objects=objects)).static_objects.numpy()
    np.testing.assert_allclose(statics[0], [5, 5, 1, 0, 1, 1, 0, 0, 0, 1])
    assert not statics[1:].any()
