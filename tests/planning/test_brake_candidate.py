"""The brake candidate: the fallback brake plan scored beside the samples, chosen when the only sample collides."""

from __future__ import annotations

import numpy as np

from flowdrive_planner.planning import CoreConfig, FlowDriveCore

from .scenes import PUBLISHED, lead_vehicle_scene, small_net
from .test_core import fixed_sampler, profile


def test_the_core_brakes_with_the_brake_candidate_when_the_only_sample_collides() -> None:
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=25.0, lead_speed=0.0)  # stopped lead, above the EB gate
    sampler = fixed_sampler(profile(np.full(40, 8.0))[None])  # keeps 8 m/s into it
    plain = FlowDriveCore(small_net(), PUBLISHED, sampler=sampler).plan(scene)
    assert plain.chosen_index == 0 and not plain.emergency_brake
    assert plain.metrics is not None and plain.metrics.no_at_fault_collision[0] == 0.0
    plan = FlowDriveCore(small_net(), CoreConfig.published(brake_candidate=True), sampler=sampler).plan(scene)
    assert plan.candidates is not None and plan.candidates.shape == (2, 40, 3) and plan.chosen_index == 1
    assert plan.candidate_sources == ("sampled", "brake") and plain.chosen_source == "sampled"
    assert plan.chosen_source == "brake"
    assert plan.metrics is not None and plan.metrics.no_at_fault_collision[1] == 1.0
    stop = 8.0**2 / (2 * 3.0)  # [m] at the fallback's 3 m/s^2
    np.testing.assert_allclose(plan.candidates[1, -1, :2], [stop, 0.0], atol=1e-6)
