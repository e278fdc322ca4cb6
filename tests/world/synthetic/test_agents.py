"""IDM, the vehicle fleet (leaders, lights, scripted stops) and the box overlap test."""

from __future__ import annotations

import numpy as np
import pytest

from flowdrive_planner.boxes import box_corners, boxes_overlap
from flowdrive_planner.scene import AgentType
from flowdrive_planner.world.synthetic.agents import (
    IDMParameters,
    ObstacleKind,
    Obstacles,
    VehicleFleet,
    VehicleSpec,
    idm_acceleration,
)
from flowdrive_planner.world.synthetic.path import ReferencePath


def test_idm_closed_forms() -> None:
    params = IDMParameters(accel_max=1.5, decel_comfort=2.0, decel_max=8.0, headway_s=1.5, min_gap_m=2.0)
    assert float(idm_acceleration(0.0, 10.0, np.inf, 0.0, params)) == pytest.approx(1.5)
    assert float(idm_acceleration(10.0, 10.0, np.inf, 0.0, params)) == pytest.approx(0.0)
    # At standstill the interaction term is (s0 / gap)^2.
    assert float(idm_acceleration(0.0, 10.0, 4.0, 0.0, params)) == pytest.approx(1.5 * (1 - 0.25))
    assert float(idm_acceleration(10.0, 10.0, 3.0, 0.0, params)) == -8.0


def _fleet(specs: list) -> VehicleFleet:
    path = ReferencePath.from_polyline(np.array([[0.0, 0.0], [300.0, 0.0]]))
    limits = np.full(151, 15.0)
    return VehicleFleet(specs, [path] * len(specs), [limits] * len(specs), [[(120.0, 0)]] * len(specs))


def _empty() -> Obstacles:
    return Obstacles.concatenate([])


def test_follower_stops_behind_a_stopped_obstacle() -> None:
    fleet = _fleet([VehicleSpec("a", AgentType.VEHICLE, ("x",), 10.0, 10.0, 1.9, 4.5)])
    wall = Obstacles(
        ("w",),
        np.array([ObstacleKind.STATIC]),
        np.array([[80.0, 0.0]]),
        np.zeros(1),
        np.zeros((1, 2)),
        np.array([2.0]),
        np.array([1.0]),
    )
    for _ in range(300):
        fleet.step(0.1, wall, np.array([0]), 0.0, np.array([-1]))
    front = fleet.s[0] + 2.25
    assert fleet.v[0] == pytest.approx(0.0, abs=1e-3)
    assert 79.5 - 4.0 < front < 79.5  # stopped within a few metres before the obstacle's near edge


def test_red_light_and_scripted_stop() -> None:
    red = np.array([2])  # TrafficLightStatus.RED
    fleet = _fleet([VehicleSpec("a", AgentType.VEHICLE, ("x",), 60.0, 8.0, 1.9, 4.5)])
    for _ in range(250):
        fleet.step(0.1, _empty(), red, 0.0, np.array([-1]))
    assert fleet.s[0] + 2.25 < 120.0 and fleet.v[0] < 0.05
    scripted = _fleet(
        [VehicleSpec("b", AgentType.VEHICLE, ("x",), 10.0, 8.0, 1.9, 4.5, stop_s=50.0, stop_window_s=(0.0, 10.0))]
    )
    for step in range(200):
        scripted.step(0.1, _empty(), np.array([0]), step * 0.1, np.array([-1]))
    assert scripted.s[0] > 60.0  # released after 10 s


def test_leader_detection_ignores_other_lanes_and_itself() -> None:
    fleet = _fleet([VehicleSpec("a", AgentType.VEHICLE, ("x",), 10.0, 10.0, 1.9, 4.5)])
    ahead = Obstacles(
        ("a", "same", "side"),
        np.zeros(3, np.int64),
        np.array([[10.0, 0.0], [30.0, 0.2], [20.0, 3.5]]),
        np.zeros(3),
        np.array([[10.0, 0.0], [5.0, 0.0], [0.0, 0.0]]),
        np.full(3, 1.9),
        np.full(3, 4.5),
    )
    gap, speed = fleet.leaders(ahead, np.array([0]))
    assert gap[0] == pytest.approx(30.0 - 10.0 - 4.5, abs=0.1)
    assert speed[0] == pytest.approx(5.0)


def test_boxes_overlap() -> None:
    a = box_corners(np.array([0.0, 0.0]), np.array(0.0), np.array([2.0, 4.0]))
    assert boxes_overlap(a, box_corners(np.array([3.9, 0.0]), np.array(0.0), np.array([2.0, 4.0])))
    assert not boxes_overlap(a, box_corners(np.array([4.1, 0.0]), np.array(0.0), np.array([2.0, 4.0])))
    # A 45-degree box whose corner reaches towards a's corner but stays clear of it.
    assert not boxes_overlap(a, box_corners(np.array([3.5, 2.5]), np.array(np.pi / 4), np.array([1.0, 1.0])))
    batch = boxes_overlap(a[None], np.stack([a, a + 10.0]))
    assert batch.tolist() == [True, False]
