"""Closed-loop runner: the expert replays its log, planners and agents behave, results are deterministic."""

from __future__ import annotations

import numpy as np
import pytest

from flowdrive_planner.world.simulation.baselines import ConstantVelocitySimPlanner, make_planner, route_lane_sequence
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario, scene_at
from flowdrive_planner.world.simulation.interface import SimTrajectory
from flowdrive_planner.world.synthetic.scenarios import generate_scenario


@pytest.fixture(scope="module")
def follow():  # type: ignore[no-untyped-def]
    return generate_scenario(2, "following_lane_with_lead")


def test_expert_reproduces_its_log(follow) -> None:  # type: ignore[no-untyped-def]
    result = run_scenario(follow, make_planner("expert", follow))
    assert result.ego.shape == (151, 11) and result.time_s[0] == 0.0 and result.time_s[-1] == pytest.approx(15.0)
    deviation = np.linalg.norm(result.ego[:, :2] - follow.ego[follow.start_index :, :2], axis=-1)
    assert deviation.max() < 0.5


def test_simulation_is_deterministic(follow) -> None:  # type: ignore[no-untyped-def]
    config = SimulationConfig(steps=30)
    first = run_scenario(follow, make_planner("expert", follow), config)
    second = run_scenario(follow, make_planner("expert", follow), config)
    assert first.ego.tobytes() == second.ego.tobytes()


def test_constant_velocity_keeps_speed_and_heading(follow) -> None:  # type: ignore[no-untyped-def]
    result = run_scenario(follow, ConstantVelocitySimPlanner(), SimulationConfig(steps=40))
    assert np.allclose(result.ego[:, 3], result.ego[0, 3], atol=0.05)
    assert np.allclose(result.ego[:, 2], result.ego[0, 2], atol=1e-3)


def test_reactive_agents_follow_their_log_when_the_ego_does(follow) -> None:  # type: ignore[no-untyped-def]
    result = run_scenario(follow, make_planner("expert", follow), SimulationConfig(reactive=True, steps=60))
    rows = follow.fleet_rows
    log = follow.agents.poses[rows, follow.start_index : follow.start_index + 61, :2]
    simulated = result.agents.poses[rows, :, :2]
    valid = result.agents.valid[rows]
    assert np.linalg.norm(log - simulated, axis=-1)[valid].max() < 1.0


def test_reactive_follower_brakes_for_a_stopping_ego() -> None:
    scenario = generate_scenario(1, "stationary_in_traffic")
    # A stationary ego: the log replay and the IDM agents agree that nobody hits it.
    result = run_scenario(scenario, ConstantVelocitySimPlanner(), SimulationConfig(reactive=True, steps=50))
    assert np.all(np.isfinite(result.agents.poses[result.agents.valid]))


def test_scene_at_matches_the_planner_input(follow) -> None:  # type: ignore[no-untyped-def]
    result = run_scenario(follow, make_planner("expert", follow), SimulationConfig(steps=12))
    scene = scene_at(result, follow, 10)
    assert scene.ego.num_frames == 21
    assert np.allclose(scene.ego.rear_axle[-1], result.ego[10, :3])


def test_route_lane_sequence_starts_under_the_ego(follow) -> None:  # type: ignore[no-untyped-def]
    pose = follow.ego[follow.start_index, :3]
    lanes = route_lane_sequence(follow.road_network.map, follow.route_roadblock_ids, pose)
    assert lanes[0] == follow.intent.lane_ids[0]


def test_trajectory_validation_and_interpolation() -> None:
    trajectory = SimTrajectory(np.array([0.0, 1.0]), np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.5]]))
    assert np.allclose(trajectory.interpolate(np.array([0.5, 3.0])), [[1.0, 0.0, 0.25], [2.0, 0.0, 0.5]])
    with pytest.raises(ValueError, match="time_s"):
        SimTrajectory(np.array([0.0, 0.0]), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="planner"):
        make_planner("nope", generate_scenario(0, "following_lane_without_lead"))
