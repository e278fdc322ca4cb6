"""Road and intersection geometry, lane graph, signal plans."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Point

from flowdrive_planner.scene import TrafficLightStatus
from flowdrive_planner.world.synthetic.intersections import (
    IntersectionSpec,
    build_intersection,
    random_intersection_spec,
)
from flowdrive_planner.world.synthetic.roads import RoadSpec, build_road, random_road_spec
from flowdrive_planner.world.synthetic.signals import SignalPlan


def test_straight_road_lanes_links_and_areas() -> None:
    spec = RoadSpec(
        length=180.0,
        lanes_forward=2,
        lanes_backward=1,
        lane_width=3.5,
        speed_limit=13.4,
        segment_length=60.0,
        crosswalks=(90.0,),
        pickup_dropoff=(40.0, 70.0),
    )
    road_network = build_road(spec)
    ids = {lane.id for lane in road_network.map.lanes}
    assert ids == {f"r0:{seg}:{lane}" for seg in range(3) for lane in ("f0", "f1", "b0")}
    lane = road_network.lane("r0:1:f1")
    width = np.linalg.norm(lane.left_boundary - lane.right_boundary, axis=-1)
    assert np.allclose(width, 3.5)
    assert lane.centerline[0, 1] == pytest.approx(-5.25)  # forward lanes right of the median (heading 0)
    assert road_network.lane("r0:0:f0").successors == ("r0:1:f0",)
    assert road_network.lane("r0:1:b0").successors == ("r0:0:b0",)  # backward lanes run towards segment 0
    assert np.allclose(road_network.lane("r0:0:f0").centerline[-1], road_network.lane("r0:1:f0").centerline[0])
    assert road_network.left_neighbor["r0:0:f1"] == "r0:0:f0" and road_network.right_neighbor["r0:0:f0"] == "r0:0:f1"
    assert "r0:0:b0" not in road_network.left_neighbor
    assert road_network.lane("r0:2:f0").speed_limit_mps == pytest.approx(13.4)
    assert len(road_network.crosswalks) == 1 and len(road_network.pickup_dropoff) == 1
    union = road_network.drivable_union()
    assert union.contains(Point(55.0, -8.0))  # inside the bay, right of the outer forward lane
    assert not union.contains(Point(55.0, -12.0))
    assert road_network.roadblocks_of(("r0:0:f0", "r0:0:f1", "r0:1:f1")) == ("r0:0:f", "r0:1:f")


def test_curved_road_follows_curvature() -> None:
    spec = RoadSpec(length=200.0, curvature=((50.0, 0.0), (100.0, 1.0 / 100.0)))
    road_network = build_road(spec)
    assert road_network.kind == "curved"
    path = road_network.path([f"r0:{k}:f0" for k in range(3)])
    assert np.max(path.curvature) == pytest.approx(1.0 / (100.0 + 1.75), rel=0.05)


def test_random_specs_stay_in_range() -> None:
    rng = np.random.default_rng(4)
    for _ in range(20):
        spec = random_road_spec(rng)
        assert 3.0 <= spec.lane_width <= 3.75 and 8.0 <= spec.speed_limit <= 25.0
        assert 1 <= spec.lanes_forward <= 3 and 1 <= spec.lanes_backward <= 3


def test_bad_specs_raise() -> None:
    with pytest.raises(ValueError, match="lanes"):
        RoadSpec(lanes_forward=4)
    with pytest.raises(ValueError, match="3 or 4 arms"):
        IntersectionSpec(arm_angles=(0.0, 1.0), lanes_in=(1, 1), lanes_out=(1, 1), green_s=(5.0, 5.0))


def test_four_way_connectors_movements_and_signals() -> None:
    spec = IntersectionSpec(lanes_in=(2, 1, 2, 1), lanes_out=(2, 1, 2, 1), green_s=(10.0, 10.0, 10.0, 10.0))
    road_network = build_intersection(spec)
    movements = list(road_network.movements.values())
    # Per arm: straight lanes min(in, out of the opposite arm), one left, one right.
    assert (
        movements.count("straight") == 2 + 1 + 2 + 1 and movements.count("left") == 4 and movements.count("right") == 4
    )
    for lane in road_network.map.lanes:
        if lane.is_connector:
            (before,), (after,) = lane.predecessors, lane.successors
            assert np.allclose(lane.centerline[0], road_network.lane(before).centerline[-1])
            assert np.allclose(lane.centerline[-1], road_network.lane(after).centerline[0])
    # Curvature-continuous connectors: nearly straight at both ends of a turn.
    left = next(lane for lane in road_network.map.lanes if road_network.movements.get(lane.id) == "left")
    path = road_network.path([left.id])
    assert abs(path.curvature[0]) < 0.15 * np.max(np.abs(path.curvature))
    assert abs(path.curvature[-1]) < 0.15 * np.max(np.abs(path.curvature))
    # Split phasing: at any time at most one arm has green or yellow.
    status = road_network.signals.status_array(np.arange(0.0, road_network.signals.cycle_s, 0.1))
    arm = np.array([int(lane_id[1]) for lane_id in road_network.signals.lane_ids])
    for row in status:
        active = set(arm[row != TrafficLightStatus.RED])
        assert len(active) <= 1


def test_t_junction_has_three_arms() -> None:
    road_network = build_intersection(random_intersection_spec(np.random.default_rng(1), arms=3))
    assert road_network.kind == "t_junction"
    assert {lane_id[1] for lane_id in road_network.signals.lane_ids} == {"0", "1", "2"}


def test_signal_plan_timing() -> None:
    plan = SignalPlan(("a", "b"), ((0,), (1,)), (10.0, 5.0), yellow_s=3.0, all_red_s=2.0)
    assert plan.cycle_s == pytest.approx(25.0)
    status = plan.status_array(np.array([0.0, 9.9, 10.0, 12.9, 13.0, 15.0, 19.9, 20.0, 25.0]))
    green, yellow, red = TrafficLightStatus.GREEN, TrafficLightStatus.YELLOW, TrafficLightStatus.RED
    assert status[:, 0].tolist() == [green, green, yellow, yellow, red, red, red, red, green]
    assert status[:, 1].tolist() == [red, red, red, red, red, green, green, yellow, red]
    shifted = plan.with_green_at("b", 3.0)
    assert shifted.status_at(3.0)["b"] == green and shifted.status_at(2.9)["b"] == red
    with pytest.raises(ValueError, match="phase indices"):
        SignalPlan(("a",), ((2,),), (10.0,))
