"""The nuPlan closed-loop score: it rewards the expert and punishes what it should."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from flowdrive_planner.scene import AgentTracks
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.world.simulation.baselines import ExpertSimPlanner, make_planner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, SimulationResult, run_scenario
from flowdrive_planner.world.simulation.interface import (
    SimInput,
    SimPlanner,
    SimSetup,
    SimTrajectory,
)
from flowdrive_planner.world.simulation.score import score_simulation, type_table
from flowdrive_planner.world.simulation.suite import load_suite, run_suite
from flowdrive_planner.world.synthetic.agents import Obstacles
from flowdrive_planner.world.synthetic.scenarios import generate_scenario

CASES = [("following_lane_with_lead", 2), ("stopping_with_lead", 1), ("changing_lane", 3), ("starting_left_turn", 0)]


@pytest.fixture(scope="module")
def scenarios():  # type: ignore[no-untyped-def]
    return {name: generate_scenario(seed, name) for name, seed in CASES}


def test_expert_scores_high_in_non_reactive_mode(scenarios) -> None:  # type: ignore[no-untyped-def]
    scores = [score_simulation(run_scenario(s, make_planner("expert", s)), s) for s in scenarios.values()]
    assert np.mean([s.score for s in scores]) >= 0.95
    table = type_table(scores)
    assert table["all"]["count"] == 4 and table["all"]["no_at_fault_collisions"] == 1.0


def test_constant_velocity_fails_turning_and_stopping(scenarios) -> None:  # type: ignore[no-untyped-def]
    for name in ("stopping_with_lead", "starting_left_turn"):
        scenario = scenarios[name]
        score = score_simulation(run_scenario(scenario, make_planner("constant_velocity", scenario)), scenario)
        assert score.score <= 0.5, name
    right = generate_scenario(1, "starting_right_turn")
    assert score_simulation(run_scenario(right, make_planner("constant_velocity", right)), right).score <= 0.5


class _Blind(ExpertSimPlanner):
    """The expert's lane following with every obstacle ignored: it drives into its lead."""

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        assert self.driver is not None
        state = planner_input.ego_state
        plan = self.driver.plan(
            state[:3],
            float(state[StateIndex.VELOCITY_X]),
            float(state[StateIndex.ACCELERATION_X]),
            planner_input.time_s,
            Obstacles.concatenate([]),
            {},
            80,
        )
        return SimTrajectory(plan.time_s, plan.poses)


def test_driving_into_a_stopped_lead_scores_zero(scenarios) -> None:  # type: ignore[no-untyped-def]
    scenario = scenarios["stopping_with_lead"]
    score = score_simulation(run_scenario(scenario, _Blind(scenario.intent)), scenario)
    assert score.metrics["no_at_fault_collisions"] == 0.0 and score.score == 0.0
    assert score.events[0][0] == "veh_lead"
    assert score.events[0][1] in ("ACTIVE_FRONT_COLLISION", "STOPPED_TRACK_COLLISION")


class _Swerve(SimPlanner):
    """Veers to the right at the current speed (off the road within a few seconds)."""

    def name(self) -> str:
        return "swerve"

    def initialize(self, initialization: SimSetup) -> None:
        del initialization

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        state = planner_input.ego_state
        t = np.arange(41) * 0.1
        speed = max(float(state[StateIndex.VELOCITY_X]), 5.0)
        heading = state[StateIndex.HEADING] - 0.15 * t
        steps = speed * 0.1 * np.stack([np.cos(heading), np.sin(heading)], -1)
        xy = state[:2] + np.concatenate([[[0.0, 0.0]], np.cumsum(steps[:-1], axis=0)])
        return SimTrajectory(planner_input.time_s + t, np.concatenate([xy, heading[:, None]], -1))


def test_swerving_off_road_loses_drivable_area(scenarios) -> None:  # type: ignore[no-untyped-def]
    scenario = scenarios["following_lane_with_lead"]
    score = score_simulation(run_scenario(scenario, _Swerve(), SimulationConfig(steps=80)), scenario)
    assert score.metrics["drivable_area_compliance"] == 0.0 and score.score == 0.0


def _log_result(scenario, ego: np.ndarray) -> SimulationResult:  # type: ignore[no-untyped-def]
    start = scenario.start_index
    agents = scenario.agents
    window = slice(start, start + ego.shape[0])
    tracks = AgentTracks(
        agents.track_ids,
        agents.types,
        agents.poses[:, window],
        agents.velocities[:, window],
        agents.sizes[:, window],
        agents.valid[:, window],
    )
    return SimulationResult(
        scenario.token,
        scenario.scenario_type,
        "log",
        False,
        scenario.time_s[window],
        ego,
        tracks,
        (),
        np.zeros(ego.shape[0] - 1),
    )


def test_the_log_itself_scores_one_and_overspeed_closed_form(scenarios) -> None:  # type: ignore[no-untyped-def]
    scenario = scenarios["following_lane_with_lead"]
    ego = scenario.ego[scenario.start_index :].copy()
    score = score_simulation(_log_result(scenario, ego), scenario)
    assert score.score == pytest.approx(1.0) and score.metrics["progress"] == pytest.approx(1.0)
    limit = scenario.road_network.lane(scenario.intent.lane_ids[0]).speed_limit_mps
    # Driving the logged path 1.115 m/s above the limit all the time: half the allowed overspeed integral.
    ego[:, StateIndex.VELOCITY_X] = limit + 0.5 * 2.23
    score = score_simulation(_log_result(scenario, ego), scenario)
    assert score.metrics["speed_limit_compliance"] == pytest.approx(0.5, abs=1e-6)
    # Standing still: no progress against a moving expert -> the making-progress multiplier is 0.
    still = np.repeat(scenario.ego[scenario.start_index][None], ego.shape[0], axis=0)
    still[:, StateIndex.VELOCITY_X] = 0.0
    score = score_simulation(_log_result(scenario, still), scenario)
    assert score.metrics["making_progress"] == 0.0 and score.score == 0.0


def test_reversing_violates_driving_direction(scenarios) -> None:  # type: ignore[no-untyped-def]
    scenario = scenarios["following_lane_with_lead"]
    forward = scenario.ego[scenario.start_index :]
    backward = forward[::-1].copy()  # the logged path driven backwards (heading kept)
    score = score_simulation(_log_result(scenario, backward), scenario)
    assert score.metrics["driving_direction_compliance"] == 0.0


def test_scores_are_deterministic_and_suite_is_ordered() -> None:
    cases, reactive = load_suite("synthetic-val")
    assert len(cases) == 150 and not reactive
    assert len({case.seed for case in cases}) == 150 and min(case.seed for case in cases) >= 1_000_000_000
    subset, _ = load_suite("synthetic-val", per_type=1, only_types=["stopping_with_lead", "changing_lane"])
    assert [case.scenario_type for case in subset] == ["stopping_with_lead", "changing_lane"]
    first = run_suite(subset, "constant_velocity", progress=False)
    second = run_suite(subset, "constant_velocity", progress=False)
    assert [s.scenario_type for s in first] == ["stopping_with_lead", "changing_lane"]
    assert [replace(s) for s in first] == [replace(s) for s in second]
    with pytest.raises(ValueError, match="suite"):
        load_suite("nope")


@pytest.mark.parametrize("per_type", [0, -1])
def test_load_suite_refuses_fewer_than_one_scenario_per_type(per_type: int) -> None:
    with pytest.raises(ValueError, match=f"load_suite.per_type: expected a positive int, got {per_type}"):
        load_suite("synthetic-val", per_type=per_type)
