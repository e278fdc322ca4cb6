"""Plan persistence: re-timing a driven plan (closed forms) and the core offering it as candidate 0."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from flowdrive_planner.geometry import local_to_global_poses
from flowdrive_planner.planning import CoreConfig, FlowDriveCore
from flowdrive_planner.planning.previous_plan import DrivenPlan, retimed_candidate
from flowdrive_planner.scene import Scene

from .scenes import PUBLISHED, lead_vehicle_scene, small_net
from .test_core import TIMES, fixed_sampler, profile


def straight_plan(speed: float, heading: float, start_s: float = 0.0) -> DrivenPlan:
    """41 poses 0.1 s apart from the origin at ``speed`` [m/s] along ``heading``."""
    times = start_s + np.arange(41) * 0.1
    distance = speed * (times - start_s)
    poses = np.stack([distance * math.cos(heading), distance * math.sin(heading), np.full(41, heading)], -1)
    return DrivenPlan(times, poses)


def test_retiming_a_constant_speed_plan_shifts_it_and_extends_it_at_its_speed() -> None:
    plan = straight_plan(speed=10.0, heading=0.3)
    ego = plan.poses[1]  # the tracker brought ego exactly onto the plan at t = 0.1
    local = retimed_candidate(plan, now_s=0.1, offsets_s=TIMES, ego_pose=ego)
    assert local.shape == (40, 3)
    np.testing.assert_allclose(local[:, 0], 10.0 * TIMES, atol=1e-9)  # 1 m per step ahead, the last one extended
    np.testing.assert_allclose(local[:, 1:], 0.0, atol=1e-9)


def test_retiming_interpolates_between_poses_and_unwraps_the_heading() -> None:
    times = np.array([0.0, 1.0, 2.0])
    poses = np.array([[0.0, 0.0, math.pi - 0.1], [-1.0, 0.0, -math.pi + 0.1], [-2.0, 0.0, -math.pi + 0.1]])
    local = retimed_candidate(DrivenPlan(times, poses), 0.0, np.array([0.5, 3.0]), np.zeros(3))
    np.testing.assert_allclose(local[0], [-0.5, 0.0, math.pi], atol=1e-9)  # heading through +-pi, not through 0
    np.testing.assert_allclose(local[1, :2], [-3.0, 0.0], atol=1e-9)  # 1 m/s beyond the end


def test_driven_plan_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        DrivenPlan(np.array([0.0, 0.0]), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        DrivenPlan(np.array([0.0, 0.1]), np.full((2, 3), np.nan))


def one_step_later(scene: Scene, distance_m: float) -> Scene:
    """The scene 0.1 s later with ego moved ``distance_m`` along +x (agents unchanged)."""
    ego = scene.ego
    rear_axle = ego.rear_axle.copy()
    rear_axle[:, 0] += distance_m
    return dataclasses.replace(scene, ego=dataclasses.replace(ego, time_s=ego.time_s + 0.1, rear_axle=rear_axle))


class SwitchingSampler:
    """Returns ``first`` at the first call and ``later`` afterwards (normalized like ``fixed_sampler``)."""

    def __init__(self, first: np.ndarray, later: np.ndarray) -> None:
        self.calls, self.first, self.later = 0, fixed_sampler(first), fixed_sampler(later)

    def __call__(self, net: object, context: object, generator: object) -> torch.Tensor:
        self.calls += 1
        return (self.first if self.calls == 1 else self.later)(net, context, generator)  # type: ignore[arg-type]


def test_the_core_offers_the_previous_plan_first_and_it_rescues_a_bad_sample_set() -> None:
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=25.0, lead_speed=5.0)
    follow = profile(np.maximum(8.0 - 1.0 * TIMES, 5.0))  # settles behind the lead vehicle
    fast = profile(np.minimum(8.0 + 2.2 * TIMES, 13.0))  # catches it
    sampler = SwitchingSampler(np.stack([fast, follow]), np.stack([fast]))
    core = FlowDriveCore(small_net(), CoreConfig.published(keep_previous_plan=True), sampler=sampler)
    first = core.plan(scene)
    assert first.candidates is not None and first.candidates.shape[0] == 2 and first.chosen_index == 1
    later = one_step_later(scene, distance_m=float(first.poses[1, 0] - first.poses[0, 0]))
    second = core.plan(later)
    assert second.candidates is not None and second.candidates.shape[0] == 2  # the kept plan + the one sample
    expected = retimed_candidate(DrivenPlan(first.times_s, first.poses), 0.1, TIMES, later.ego.pose)
    np.testing.assert_allclose(second.candidates[0], expected, atol=1e-12)
    assert second.metrics is not None and second.metrics.no_at_fault_collision[1] == 0.0  # the sample collides
    assert second.chosen_index == 0 and not second.emergency_brake  # the kept plan is driven on
    assert second.candidate_sources == ("previous", "sampled") and second.chosen_source == "previous"
    np.testing.assert_allclose(second.poses[1:], local_to_global_poses(second.candidates[0], later.ego.pose))
    core.reset()
    assert core.previous is None


def test_without_the_setting_nothing_is_kept() -> None:
    scene = lead_vehicle_scene()
    core = FlowDriveCore(small_net(), PUBLISHED, sampler=fixed_sampler(np.stack([profile(np.full(40, 8.0))])))
    core.plan(scene)
    assert core.previous is None
    assert core.plan(one_step_later(scene, 0.8)).candidates.shape[0] == 1  # type: ignore[union-attr]
