"""The failure taxonomy: collision kinds on hand-built boxes, the first infraction's tiers, red lights, and the
first failure of simulated scenarios."""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest

from flowdrive_planner.boxes import box_corners, boxes_overlap
from flowdrive_planner.scene import TrafficLightStatus
from flowdrive_planner.world.simulation.baselines import make_planner
from flowdrive_planner.world.simulation.closed_loop import run_scenario
from flowdrive_planner.world.simulation.failure_table import failure_table
from flowdrive_planner.world.simulation.failures import (
    FAILURE_KINDS,
    Infraction,
    classify_collision,
    first_infraction,
    red_light_crossings,
)
from flowdrive_planner.world.simulation.score import score_simulation
from flowdrive_planner.world.simulation.suite import write_results
from flowdrive_planner.world.synthetic.scenarios import generate_scenario

CAR = np.array([1.9, 4.6])  # (width, length) [m]


def _kind(ego: tuple, other: tuple) -> str:
    """The collision kind of two hand-built car boxes (x, y, heading in degrees), which must overlap."""
    poses = [np.array([x, y, np.deg2rad(h)]) for x, y, h in (ego, other)]
    corners = [box_corners(p[:2], p[2], CAR) for p in poses]
    assert boxes_overlap(corners[0], corners[1]), (ego, other)
    return classify_collision(poses[0], poses[1])


@pytest.mark.parametrize(
    ("other", "kind"),
    [
        ((4.4, 0.0, 0.0), "rear"),  # straight into the car ahead
        ((4.3, 1.2, 10.0), "rear"),  # ahead, slightly offset and angled
        ((4.4, 1.7, 0.0), "rear"),  # a front corner into its rear corner (22 deg off the heading)
        ((0.5, 1.8, 0.0), "side"),  # alongside: a side swipe
        ((-4.4, 0.0, 0.0), "side"),  # hit from behind: not "rear" (the ego is the one ahead)
        ((3.2, 0.0, 90.0), "side"),  # crossing traffic, T-bone
        ((3.2, 0.0, -90.0), "side"),
        ((4.4, 0.0, 180.0), "head_on"),
        ((3.8, 1.0, 160.0), "head_on"),  # opposed, offset
        ((1.0, 1.9, 170.0), "head_on"),  # opposed side swipe
    ],
)
def test_collision_kinds_of_hand_built_boxes(other: tuple, kind: str) -> None:
    assert _kind((0.0, 0.0, 0.0), other) == kind
    # the same in any frame: rotate and translate both boxes together
    angle = np.deg2rad(130.0)
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    x, y = rotation @ np.array(other[:2]) + np.array([12.0, -7.0])
    assert _kind((12.0, -7.0, 130.0), (x, y, other[2] + 130.0)) == kind


def test_the_first_infraction_is_the_earliest_of_the_gravest_tier() -> None:
    comfort = Infraction("comfort", 2.0, 9.0)
    ttc = Infraction("ttc", 4.1, 8.0, "veh_lead", "vehicle")
    rear = Infraction("rear", 5.0, 6.0, "veh_lead", "vehicle")
    slow = Infraction("slow_progress", 15.0, 0.0)
    assert first_infraction([comfort, ttc, rear, slow]) == rear  # braking and TTC precede the collision
    assert first_infraction([slow, ttc, comfort]) == comfort
    assert first_infraction([slow]) == slow and first_infraction([]) is None
    red = Infraction("red_light", 3.0, 7.0, "c01:00", "traffic_light")
    side = Infraction("side", 4.0, 7.0, "veh_x", "vehicle")
    assert first_infraction([side, red, comfort]) == red  # the red light that caused the collision
    exit_ = Infraction("drivable_area_exit", 4.0, 7.0)
    assert first_infraction([exit_, side]) == side  # equal times: FAILURE_KINDS order
    assert FAILURE_KINDS.index("side") < FAILURE_KINDS.index("drivable_area_exit")


def test_red_lights_are_found_on_the_connector_the_ego_takes() -> None:
    scenario = generate_scenario(1, "starting_left_turn")  # a four-way junction, the expert crosses at 3.2 s
    result = run_scenario(scenario, make_planner("expert", scenario))
    assert red_light_crossings(result, scenario) == []  # the expert waits for green
    route_connector = next(i for i in scenario.intent.lane_ids if scenario.road_network.lane(i).is_connector)
    column = scenario.road_network.signals.lane_ids.index(route_connector)
    only_route_red = np.full_like(scenario.light_status, int(TrafficLightStatus.GREEN))
    only_route_red[:, column] = int(TrafficLightStatus.RED)
    crossings = red_light_crossings(result, replace(scenario, light_status=only_route_red))
    assert crossings == [(32, route_connector)]
    # the straight and right connectors from the same stop line are red, the ego's left turn is green: no red light
    others_red = np.where(
        only_route_red == int(TrafficLightStatus.RED), TrafficLightStatus.GREEN, TrafficLightStatus.RED
    )
    assert red_light_crossings(result, replace(scenario, light_status=others_red.astype(np.int64))) == []
    score = score_simulation(result, replace(scenario, light_status=only_route_red))
    red = [item for item in score.infractions if item.kind == "red_light"]
    assert red == [Infraction("red_light", 3.2, pytest.approx(red[0].ego_speed_mps), route_connector, "traffic_light")]


@pytest.mark.parametrize(
    ("planner", "seed", "scenario_type", "kind", "other"),
    [
        ("constant_velocity", 0, "stopping_with_lead", "rear", "veh_lead"),
        ("constant_velocity", 0, "starting_left_turn", "no_progress", None),
        ("constant_velocity", 1, "following_lane_with_lead", "drivable_area_exit", None),
        ("expert", 1000009006, "starting_right_turn", "ttc", "veh_j3_1"),  # synthetic-val: TTC in the turn
        ("idm", 1000012002, "waiting_for_pedestrian_to_cross", "comfort", None),  # hard braking
    ],
)
def test_first_failures(planner: str, seed: int, scenario_type: str, kind: str, other: object) -> None:
    scenario = generate_scenario(seed, scenario_type)
    score = score_simulation(run_scenario(scenario, make_planner(planner, scenario)), scenario)
    assert score.score < 1.0 and score.failure is not None
    assert (score.failure.kind, score.failure.other_id) == (kind, other)
    assert score.failure in score.infractions
    assert 0.0 <= score.failure.time_s <= 15.0 and score.failure.ego_speed_mps >= 0.0


def test_the_results_json_holds_the_failure(tmp_path: Path) -> None:
    scenario = generate_scenario(0, "stopping_with_lead")
    scores = [
        score_simulation(run_scenario(scenario, make_planner(name, scenario)), scenario)
        for name in ("constant_velocity", "idm")
    ]
    assert scores[1].score == 1.0 and scores[1].failure is None
    write_results(tmp_path / "r.json", scores, {"planner": "x"})
    results = json.loads((tmp_path / "r.json").read_text())
    record = results["scenarios"][0]
    assert {"token", "scenario_type", "planner", "reactive", "metrics", "score", "events"} < set(record)
    assert record["failure"] == asdict(scores[0].failure) and record["failure"]["kind"] == "rear"
    assert record["infractions"][0]["kind"] == "rear" and results["scenarios"][1]["failure"] is None
    table = failure_table(results)
    assert "| stopping_with_lead | 2 | 1 | 1 |" in table and "| rear | 1 |" in table
