"""``network_interval_steps``: the network runs every N-th step, its samples re-timed in between."""

from __future__ import annotations

import dataclasses
from typing import Any, List, Optional

import numpy as np
import pytest
import torch

from flowdrive_planner.planning import CoreConfig, FlowDriveCore
from flowdrive_planner.planning.previous_plan import DrivenPlan
from flowdrive_planner.planning.sample_reuse import reanchored_samples
from flowdrive_planner.scene import Scene

from .scenes import lead_vehicle_scene, small_net
from .test_core import TIMES, encode_local, profile


def one_step_later(scene: Scene, distance_m: float, lateral_m: float = 0.0) -> Scene:
    """The scene 0.1 s later with ego moved ``distance_m`` along +x and ``lateral_m`` along +y (agents unchanged)."""
    ego = scene.ego
    rear_axle = ego.rear_axle.copy()
    rear_axle[:, 0] += distance_m
    rear_axle[:, 1] += lateral_m
    return dataclasses.replace(scene, ego=dataclasses.replace(ego, time_s=ego.time_s + 0.1, rear_axle=rear_axle))


class CountingSampler:
    """Returns candidates at ``speeds[i]`` m/s at its i-th call (the last one afterwards) and counts the calls."""

    def __init__(self, speeds: List[float]) -> None:
        self.speeds, self.calls = speeds, 0

    def __call__(self, net: Any, context: Any, generator: Optional[torch.Generator]) -> torch.Tensor:
        speed = self.speeds[min(self.calls, len(self.speeds) - 1)]
        self.calls += 1
        return encode_local(np.stack([profile(np.full(40, speed)), profile(np.full(40, speed - 2.0))]))


def interval_core(interval: int, sampler: CountingSampler) -> FlowDriveCore:
    return FlowDriveCore(small_net(), CoreConfig.published(network_interval_steps=interval), sampler=sampler)


def test_the_network_runs_every_nth_step_and_the_steps_between_drive_its_samples_retimed() -> None:
    sampler = CountingSampler([8.0, 6.0])
    core = interval_core(3, sampler)
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=60.0, lead_speed=8.0)
    first = core.plan(scene)
    assert sampler.calls == 1 and first.candidates is not None and {"encode", "sample"} <= set(first.timings_ms)
    kept = core.reuse.samples
    assert kept is not None and kept.poses.shape == (2, 41, 3)  # the decoded samples, ego's pose first
    for lateral_m in (0.0, 0.5):  # 0.1 s and 0.2 s later: no network call, the first samples re-timed
        scene = one_step_later(scene, distance_m=0.8, lateral_m=lateral_m)
        plan = core.plan(scene)
        assert sampler.calls == 1 and "encode" not in plan.timings_ms and plan.timings_ms["sample"] >= 0.0
        assert plan.candidates is not None and plan.candidate_sources == ("sampled", "sampled")
        # re-anchored at ego: the 8 m/s sample starts 0.8 m ahead of ego, even after ego moved 0.5 m sideways
        np.testing.assert_allclose(plan.candidates[0, :, 0], 8.0 * TIMES, atol=1e-6)
        np.testing.assert_allclose(plan.candidates[0, :, 1:], 0.0, atol=1e-9)
        assert np.all(np.diff(plan.candidates[1, :, 0]) < 0.8 + 1e-9)  # the 6 m/s one, braked to from ego's 8 m/s
    scene = one_step_later(scene, distance_m=0.8)
    third = core.plan(scene)  # 0.3 s after the network step: the network again, now at 6 m/s
    assert sampler.calls == 2 and "encode" in third.timings_ms
    assert third.candidates is not None
    assert third.candidates[0, -1, 0] < 26.0  # the new 6 m/s sample (braked to from 8 m/s), not the old one (32 m)


def test_interval_one_keeps_nothing_and_reset_forgets_the_samples() -> None:
    sampler = CountingSampler([8.0])
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=60.0, lead_speed=8.0)
    every = interval_core(1, sampler)
    every.plan(scene)
    every.plan(one_step_later(scene, 0.8))
    assert sampler.calls == 2 and every.reuse.samples is None
    core = interval_core(4, CountingSampler([8.0]))
    core.plan(scene)
    assert core.reuse.samples is not None
    core.reset()
    assert core.reuse.samples is None
    core.plan(one_step_later(scene, 0.8))  # a new run: the network runs
    assert core.sampler.calls == 2  # type: ignore[attr-defined]


def test_samples_from_the_future_or_too_old_are_not_reused() -> None:
    sampler = CountingSampler([8.0])
    core = interval_core(5, sampler)
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=60.0, lead_speed=8.0)
    later = one_step_later(scene, 0.8)
    core.plan(later)
    core.plan(scene)  # 0.1 s before the kept samples (a new run without reset): sample again
    assert sampler.calls == 2
    five_later = scene
    for _ in range(5):
        five_later = one_step_later(five_later, 0.8)
    core.plan(five_later)  # 0.5 s = 5 steps after: due again
    assert sampler.calls == 3


def test_reuse_gives_the_same_plans_as_the_network_when_it_would_return_the_same_samples() -> None:
    """A network whose samples do not change: re-timed samples are the new samples (constant speed, on the plan)."""
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=60.0, lead_speed=8.0)
    plans = {}
    for interval in (1, 3):
        core = interval_core(interval, CountingSampler([8.0]))
        current, steps = scene, []
        for _ in range(3):
            steps.append(core.plan(current))
            current = one_step_later(current, distance_m=float(steps[-1].poses[1, 0] - steps[-1].poses[0, 0]))
        plans[interval] = steps
    for every, reused in zip(plans[1], plans[3]):
        assert every.chosen_index == reused.chosen_index
        np.testing.assert_allclose(reused.poses[:-1], every.poses[:-1], atol=1e-3)


def test_reanchoring_gives_each_plan_its_motion_from_now_on_closed_forms() -> None:
    times = np.arange(41) * 0.1
    straight = np.stack([10.0 * times * np.cos(0.3) + 5.0, 10.0 * times * np.sin(0.3) - 2.0, np.full(41, 0.3)], -1)
    speed, yaw_rate = 6.0, 0.4  # a circle through the origin, heading 0 at t = 0
    circle = np.stack(
        [
            speed / yaw_rate * np.sin(yaw_rate * times),
            speed / yaw_rate * (1 - np.cos(yaw_rate * times)),
            yaw_rate * times,
        ],
        -1,
    )
    offsets = np.arange(1, 40) * 0.1  # now + offsets stays on the grid: exact
    relative = reanchored_samples(DrivenPlan(times + 100.0, np.stack([straight, circle])), 100.1, offsets)
    assert relative.shape == (2, 39, 3)
    np.testing.assert_allclose(relative[0], np.stack([10.0 * offsets, 0 * offsets, 0 * offsets], -1), atol=1e-9)
    arc = np.stack(
        [
            speed / yaw_rate * np.sin(yaw_rate * offsets),
            speed / yaw_rate * (1 - np.cos(yaw_rate * offsets)),
            yaw_rate * offsets,
        ],
        -1,
    )
    np.testing.assert_allclose(relative[1], arc, atol=1e-9)  # the same turn ahead, wherever it is driven from


def test_a_bad_interval_is_refused() -> None:
    with pytest.raises(ValueError, match="network_interval_steps"):
        CoreConfig(network_interval_steps=0)
    with pytest.raises(ValueError, match="network_interval_steps"):
        CoreConfig.from_dict({"network_interval_steps": 1.5})
