"""The reference path and the IDM proposal generator: closed forms, counts, horizons, leaders, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Point, box

from flowdrive_planner.planning.idm_proposals import (
    IDMProposalConfig,
    IDMProposals,
    LeaderObstacles,
    idm_policy_acceleration,
)
from flowdrive_planner.planning.proposal_path import ProposalPath
from flowdrive_planner.scene import VehicleParameters

VEHICLE = VehicleParameters()
LINE = ProposalPath.from_points(np.stack([np.arange(-20.0, 301.0), np.full(321, -1.75)], axis=-1))


def _no_obstacles(steps: int = 81) -> LeaderObstacles:
    return LeaderObstacles(np.zeros((steps, 0, 4, 2)), np.zeros(0), np.zeros(0), np.zeros(0, bool))


def _boxes(centres_x: list, speeds: list, steps: int = 81, y: float = -1.75) -> LeaderObstacles:
    """Boxes 4.8 x 2 m along +x at ``centres_x`` now, moving at ``speeds`` (no hold)."""
    times = np.arange(steps) * 0.1
    corners = np.zeros((steps, len(centres_x), 4, 2))
    for index, (x, speed) in enumerate(zip(centres_x, speeds)):
        base = np.array([[x + 2.4, y + 1.0], [x - 2.4, y + 1.0], [x - 2.4, y - 1.0], [x + 2.4, y - 1.0]])
        corners[:, index] = base[None] + times[:, None, None] * np.array([speed, 0.0])
    return LeaderObstacles(corners, np.array(speeds, float), np.zeros(len(speeds)), np.ones(len(speeds), bool))


def _generator(obstacles: LeaderObstacles, speed: float = 8.0, limit: float = 13.0) -> IDMProposals:
    return IDMProposals(LINE, obstacles, np.array([0.0, -1.75, 0.0]), speed, limit, VEHICLE)


def test_reference_path_interpolates_projects_and_offsets() -> None:
    path = ProposalPath.from_points(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))
    assert path.points.shape == (3, 2) and path.length == pytest.approx(20.0)  # the repeated vertex is merged
    poses = path.interpolate(np.array([-1.0, 5.0, 15.0, 25.0]))
    assert np.allclose(poses[:, :2], [[0.0, 0.0], [5.0, 0.0], [10.0, 5.0], [10.0, 10.0]])  # clipped at both ends
    assert poses[0, 2] == pytest.approx(0.0) and poses[-1, 2] == pytest.approx(np.pi / 2)
    assert np.allclose(path.project(np.array([[3.0, 1.0], [11.0, 4.0]])), [3.0, 14.0])
    left = LINE.offset(1.0)
    assert np.allclose(left.points[:, 1], -0.75) and left.length == pytest.approx(LINE.length)
    corridor = LINE.corridor(10.0, 30.0, VEHICLE.width / 2)
    assert not corridor.contains(Point(-15.0, -1.75)) and corridor.contains(Point(0.0, -0.7))  # x in [-10, 10]
    half = VEHICLE.width / 2
    assert corridor.bounds == pytest.approx((-10.0 - half, -1.75 - half, 10.0 + half, -1.75 + half))  # square caps


def test_idm_acceleration_closed_form() -> None:
    config = IDMProposalConfig()
    # v = 10, v0 = 12, gap 30 m to a leader at 6 m/s: s* = 1 + 15 + 10 * 4 / (2 sqrt(4.5)).
    s_star = 1.0 + 10.0 * 1.5 + 10.0 * 4.0 / (2.0 * np.sqrt(1.5 * 3.0))
    expected = 1.5 * (1.0 - (10.0 / 12.0) ** 10 - (s_star / 30.0) ** 2)
    assert idm_policy_acceleration(np.array([10.0]), np.array([12.0]), np.array([30.0]), np.array([6.0]), config)[
        0
    ] == (pytest.approx(expected, rel=1e-12))
    # The clamps: a_max from standstill on a free road, -b_max when the gap is below s0.
    free = idm_policy_acceleration(np.array([0.0]), np.array([10.0]), np.array([1e9]), np.array([0.0]), config)
    assert free[0] == pytest.approx(1.5)
    jammed = idm_policy_acceleration(np.array([10.0]), np.array([10.0]), np.array([0.2]), np.array([0.0]), config)
    assert jammed[0] == -3.0


def test_fifteen_proposals_lateral_major_over_forty_steps_extended_to_eighty() -> None:
    generator = _generator(_no_obstacles())
    proposals = generator.proposals()
    assert proposals.shape == (15, 41, 3)
    offsets = np.repeat([0.0, -1.0, 1.0], 5)  # path 0 is the centreline, then the -1 m and +1 m paths
    assert np.allclose(proposals[:, :, 1], -1.75 + offsets[:, None])
    assert np.allclose(generator.target_mps, np.tile([0.2, 0.4, 0.6, 0.8, 1.0], 3) * 13.0)
    assert np.allclose(proposals[:, 0, 0], 0.0) and np.allclose(proposals[:, 0, 1], -1.75 + offsets)  # on the path
    trajectory = generator.trajectory(9)
    assert trajectory.shape == (81, 3)
    assert np.array_equal(trajectory[:41], proposals[9])  # the same policy and path, continued
    with pytest.raises(ValueError, match="index"):
        generator.trajectory(15)


def test_free_road_accelerates_toward_the_target_and_never_exceeds_it() -> None:
    generator = _generator(_no_obstacles(), speed=0.0)
    generator.proposals()
    velocity = generator.velocity[:, :41]
    target = generator.target_mps[:, None]
    # Up toward the target (the gap term to the path's far end takes off a few um/s near it), never above it.
    assert np.all(np.diff(velocity, axis=1) > -1e-6) and np.all(velocity <= target)
    assert np.all(velocity[:, -1] > 0.95 * np.minimum(target[:, 0], 4.0 * 1.5))  # 4 s at up to a_max = 1.5 m/s^2
    # First step in closed form: the leader is the path's end (l_rear = half the ego length).
    gap = LINE.length - 20.0 - VEHICLE.length / 2
    first = idm_policy_acceleration(
        np.zeros(15), generator.target_mps, np.full(15, gap), np.zeros(15), IDMProposalConfig()
    )
    assert np.allclose(generator.velocity[:, 1], 0.1 * first, rtol=0, atol=1e-15)
    assert np.allclose(np.diff(generator.progress[:, :41], axis=1), 0.1 * velocity[:, :-1], atol=1e-12)


def test_faster_than_the_target_it_slows_down() -> None:
    generator = _generator(_no_obstacles(), speed=12.0)
    generator.proposals()
    assert np.all(np.diff(generator.velocity[:4, :41], axis=1) < 0)  # targets 2.6 ... 10.4 m/s


def test_stops_behind_a_stopped_box_and_a_static_polygon() -> None:
    stopped = _generator(_boxes([30.0], [0.0]))
    trajectory = stopped.trajectory(4)
    front = trajectory[:, 0] + VEHICLE.rear_axle_to_center + VEHICLE.length / 2
    assert front.max() < 30.0 - 2.4 and stopped.velocity[4, -1] < 0.5  # bumper short of the box's rear at 27.6
    red = LeaderObstacles(np.zeros((81, 0, 4, 2)), np.zeros(0), np.zeros(0), np.zeros(0, bool), (box(40, -3.5, 60, 0),))
    light = _generator(red).trajectory(14)
    assert (light[:, 0] + VEHICLE.rear_axle_to_center + VEHICLE.length / 2).max() < 40.0
    moving = _generator(_boxes([30.0], [8.0]))
    moving.proposals()
    assert moving.leader[4, 1] == pytest.approx(8.0) and moving.leader[4, 2] == 0.0  # followed at its speed


def test_inactive_and_behind_obstacles_are_not_followed() -> None:
    obstacles = _boxes([30.0, -15.0], [0.0, 0.0])
    ignored = LeaderObstacles(obstacles.corners, obstacles.speeds, obstacles.headings, np.array([False, True]))
    generator = _generator(ignored)
    generator.proposals()
    assert np.allclose(generator.leader[:, 0], LINE.length)  # free road: the box ahead is ignored, one behind


def test_generation_is_deterministic() -> None:
    first = _generator(_boxes([35.0], [3.0]))
    second = _generator(_boxes([35.0], [3.0]))
    assert first.proposals().tobytes() == second.proposals().tobytes()
    assert first.trajectory(7).tobytes() == second.trajectory(7).tobytes()
