"""DAgger relabelling: a recorded sample is the expert's plan from the state the learner reached, in that state's
ego frame, with the features of the scene the learner saw."""

from __future__ import annotations

import numpy as np
import pytest

from flowdrive_planner.features.build import build_features
from flowdrive_planner.geometry import global_to_local_poses
from flowdrive_planner.state_index import StateIndex
from flowdrive_planner.training.dagger.relabel import ShadowExpertPlanner, expert_label
from flowdrive_planner.world.simulation.baselines import PLAN_STEPS, ExpertSimPlanner, scene_obstacles
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario, scene_at
from flowdrive_planner.world.simulation.interface import SimInput, SimPlanner, SimSetup, SimTrajectory
from flowdrive_planner.world.synthetic.expert import ExpertDriver
from flowdrive_planner.world.synthetic.export import FUTURE_STEPS, expert_future
from flowdrive_planner.world.synthetic.scenarios import generate_scenario

RECORDED = (10, 20)  # 1 s and 2 s; the scenario's lane change may start from 1.14 s


class DriftingPlanner(SimPlanner):
    """An off-route learner: straight on at the current speed, 0.1 rad to the right of the current heading."""

    def name(self) -> str:
        return "drifting"

    def initialize(self, initialization: SimSetup) -> None:
        del initialization

    def compute_trajectory(self, planner_input: SimInput) -> SimTrajectory:
        state = planner_input.ego_state
        speed, heading = float(state[StateIndex.VELOCITY_X]), float(state[StateIndex.HEADING]) - 0.1
        t = np.arange(81) * 0.1
        poses = np.stack([state[0] + speed * t * np.cos(heading), state[1] + speed * t * np.sin(heading)], -1)
        return SimTrajectory(planner_input.time_s + t, np.concatenate([poses, np.full((81, 1), heading)], -1))


def test_a_relabelled_sample_is_the_experts_plan_from_the_visited_state() -> None:
    scenario = generate_scenario(5, "changing_lane")
    assert scenario.intent.lane_change is not None and scenario.intent.lane_change[0] < 2.0
    planner = ShadowExpertPlanner(DriftingPlanner(), ExpertSimPlanner(scenario.intent), RECORDED)
    result = run_scenario(scenario, planner, SimulationConfig(steps=RECORDED[-1] + 1))
    assert [s.iteration for s in planner.samples] == list(RECORDED)

    # An expert built here and stepped along the visited states (its lane-change memory follows the drive).
    driver = ExpertDriver(scenario.road_network, scenario.intent)
    for step in range(RECORDED[-1] + 1):
        scene, state = scene_at(result, scenario, step), result.ego[step]
        plan = driver.plan(
            state[: StateIndex.HEADING + 1],
            float(state[StateIndex.VELOCITY_X]),
            float(state[StateIndex.ACCELERATION_X]),
            float(result.time_s[step]),
            scene_obstacles(scene),
            {lane: int(status) for lane, status in scene.traffic_lights.status.items()},
            PLAN_STEPS,
            float(np.tan(state[StateIndex.STEERING_ANGLE]) / scenario.vehicle.wheel_base),
        )
        if step not in RECORDED:
            continue
        sample = planner.samples[RECORDED.index(step)]
        assert np.allclose(np.diff(plan.time_s), 0.1)  # the expert plans at the export's 0.1 s step
        expected = global_to_local_poses(plan.poses[1 : FUTURE_STEPS + 1], state[:3])
        assert sample.future.shape == (FUTURE_STEPS, 3)
        np.testing.assert_allclose(sample.future, expected, atol=1e-9)
        reference = build_features(scene).to_official_dict()
        recorded = sample.features.to_official_dict()
        assert recorded.keys() == reference.keys()
        for key, value in reference.items():
            assert np.array_equal(recorded[key], value), key
        # The state is the learner's, not the log's, and the label is not the logged future.
        frame = scenario.start_index + step
        assert np.linalg.norm(result.ego[step, :2] - scenario.ego[frame, :2]) > 0.5
        assert np.abs(sample.future - expert_future(scenario, frame)).max() > 0.5
        # The expert steers back left, towards its lanes, from where the learner drifted right.
        assert sample.future[-1, 1] > 1.0


def test_the_label_is_resampled_at_the_export_step_in_the_ego_frame() -> None:
    # A straight drive at 10 m/s along heading pi/2 from (5, 7), planned every 0.05 s for 5 s.
    times = 3.0 + np.arange(101) * 0.05
    poses = np.stack([np.full(101, 5.0), 7.0 + 10.0 * (times - 3.0), np.full(101, np.pi / 2)], -1)
    label = expert_label(SimTrajectory(times, poses), 3.0, np.array([5.0, 7.0, np.pi / 2]))
    t = np.arange(1, FUTURE_STEPS + 1) * 0.1
    np.testing.assert_allclose(label, np.stack([10.0 * t, np.zeros_like(t), np.zeros_like(t)], -1), atol=1e-9)
    with pytest.raises(ValueError, match=r"ends at 6\.00 s"):
        expert_label(SimTrajectory(times[:61], poses[:61]), 3.0, np.array([5.0, 7.0, np.pi / 2]))
