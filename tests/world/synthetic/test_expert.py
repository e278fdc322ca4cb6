"""The expert driver on hand-built situations: stopped lead, red light, parked car."""

from __future__ import annotations

import numpy as np
import pytest

from flowdrive_planner.scene import TrafficLightStatus
from flowdrive_planner.world.synthetic.agents import ObstacleKind, Obstacles
from flowdrive_planner.world.synthetic.expert import ExpertDriver, ExpertIntent
from flowdrive_planner.world.synthetic.intersections import IntersectionSpec, build_intersection
from flowdrive_planner.world.synthetic.placement import approach_lanes, junction_route, stop_line_s
from flowdrive_planner.world.synthetic.roads import RoadSpec, build_road


def _road_driver() -> ExpertDriver:
    road_network = build_road(
        RoadSpec(length=300.0, lanes_forward=1, lanes_backward=1, lane_width=3.5, speed_limit=13.4)
    )
    return ExpertDriver(road_network, ExpertIntent(tuple(f"r0:{k}:f0" for k in range(5))))


def _box(x: float, y: float, kind: ObstacleKind, length: float = 4.6) -> Obstacles:
    return Obstacles(
        ("o",),
        np.array([int(kind)]),
        np.array([[x, y]]),
        np.zeros(1),
        np.zeros((1, 2)),
        np.array([1.9]),
        np.array([length]),
    )


def test_stops_behind_a_stopped_vehicle() -> None:
    driver = _road_driver()
    plan = driver.plan(np.array([10.0, -1.75, 0.0]), 12.0, 0.0, 0.0, _box(90.0, -1.75, ObstacleKind.VEHICLE), {}, 120)
    front = plan.poses[-1, 0] + driver.vehicle.front_length
    assert plan.speed[-1] < 0.05
    assert 90.0 - 2.3 - 4.0 < front < 90.0 - 2.3  # stops a couple of metres before the car's rear
    assert plan.accel.min() > -4.0 and np.all(np.diff(plan.speed) <= 1e-9)


def test_stops_at_red_and_goes_on_green() -> None:
    spec = IntersectionSpec(arm_angles=(0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi), green_s=(10.0,) * 4)
    road_network = build_intersection(spec)
    approach = approach_lanes(road_network, "straight")[0]
    route = junction_route(road_network, approach, "straight")
    connector = road_network.successors_by_movement(approach)["straight"]
    driver = ExpertDriver(road_network, ExpertIntent(route))
    path = driver.info(route).path
    stop = stop_line_s(road_network, route)
    start = path.frenet_to_global(np.array(stop - 50.0), np.array(0.0))
    red = driver.plan(start, 8.0, 0.0, 0.0, Obstacles.concatenate([]), {connector: int(TrafficLightStatus.RED)}, 150)
    s, _ = path.project(red.poses[-1:, :2])
    assert red.speed[-1] < 0.05 and s[0] + driver.vehicle.front_length < stop
    driver = ExpertDriver(road_network, ExpertIntent(route))
    green = driver.plan(
        start, 8.0, 0.0, 0.0, Obstacles.concatenate([]), {connector: int(TrafficLightStatus.GREEN)}, 150
    )
    s, _ = path.project(green.poses[-1:, :2])
    assert s[0] > stop + 20.0


def test_nudges_around_a_parked_car() -> None:
    driver = _road_driver()
    parked = _box(60.0, -1.75 - 1.9 / 2 - 0.9 + 0.8, ObstacleKind.VEHICLE)  # 0.8 m into the lane from the right
    plan = driver.plan(np.array([10.0, -1.75, 0.0]), 8.0, 0.0, 0.0, parked, {}, 100)
    beside = np.abs(plan.poses[:, 0] - 60.0) < 2.0
    assert np.any(beside) and plan.speed.min() > 5.0
    lateral = plan.poses[beside, 1] - (-1.75)
    car_left_edge = parked.xy[0, 1] + 0.95
    assert np.all(plan.poses[beside, 1] - driver.vehicle.width / 2 > car_left_edge + 0.3)
    assert lateral.max() < 1.6 + 1e-6


def test_lane_change_switches_lanes() -> None:
    road_network = build_road(RoadSpec(length=300.0, lanes_forward=2, lanes_backward=1, lane_width=3.5))
    route = tuple(f"r0:{k}:f1" for k in range(5))
    driver = ExpertDriver(road_network, ExpertIntent(route, lane_change=(0.0, "left")))
    plan = driver.plan(np.array([10.0, -5.25, 0.0]), 10.0, 0.0, 0.0, Obstacles.concatenate([]), {}, 80)
    assert driver.lanes[0] == "r0:0:f0"
    assert plan.poses[-1, 1] == pytest.approx(-1.75, abs=0.1)
