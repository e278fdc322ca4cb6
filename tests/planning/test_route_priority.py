"""Route priority at low speed: the choice rule on hand-made scores, and the core driving an IDM proposal instead
of a better-scoring sample only below the configured speed."""

from __future__ import annotations

import numpy as np
import pytest

from flowdrive_planner.geometry import local_to_global_poses
from flowdrive_planner.planning import CoreConfig, FlowDriveCore
from flowdrive_planner.planning.idm_candidates import IDMCandidateConfig
from flowdrive_planner.planning.plan import Plan
from flowdrive_planner.planning.route_priority import RoutePriorityConfig, prioritized_index

from .scenes import lead_vehicle_scene, small_net
from .test_core import T, fixed_sampler, profile

SOURCES = ("sampled", "sampled", "copy", "idm", "idm")
SCORES = np.array([0.7, 0.95, 0.80, 0.88, 0.88])
RULE = RoutePriorityConfig(below_speed_mps=2.0, margin=0.1)


def test_off_or_fast_keeps_the_scorers_best() -> None:
    assert prioritized_index(RoutePriorityConfig(), SCORES, SOURCES, 1, 0.0) == 1
    assert prioritized_index(RULE, SCORES, SOURCES, 1, 2.0) == 1  # not slower than 2 m/s


def test_slow_drives_the_first_best_route_candidate_within_the_margin() -> None:
    assert prioritized_index(RULE, SCORES, SOURCES, 1, 0.5) == 3  # 0.88 >= 0.95 - 0.1; first of the tie
    assert prioritized_index(RoutePriorityConfig(below_speed_mps=2.0, margin=0.05), SCORES, SOURCES, 1, 0.5) == 1
    copies_only = RoutePriorityConfig(below_speed_mps=2.0, margin=0.2, sources=("copy",))
    assert prioritized_index(copies_only, SCORES, SOURCES, 1, 0.5) == 2  # 0.80 >= 0.75


def test_a_failed_route_candidate_or_none_at_all_keeps_the_best() -> None:
    zeros = np.array([0.05, 0.0, 0.0])
    assert prioritized_index(RULE, zeros, ("sampled", "copy", "idm"), 0, 0.5) == 0  # within 0.1, but scored 0
    assert prioritized_index(RULE, SCORES[:2], SOURCES[:2], 1, 0.5) == 1


def test_bad_inputs_are_refused_with_the_reason() -> None:
    with pytest.raises(ValueError, match="one source per score"):
        prioritized_index(RULE, SCORES, SOURCES[:3], 1, 0.5)
    with pytest.raises(ValueError, match=r"best_index 5 outside \[0, 5\)"):
        prioritized_index(RULE, SCORES, SOURCES, 5, 0.5)
    with pytest.raises(ValueError, match=r"RoutePriorityConfig\.sources: expected a non-empty subset"):
        RoutePriorityConfig(sources=("sampled",))
    with pytest.raises(ValueError, match=r"RoutePriorityConfig\.margin"):
        RoutePriorityConfig(margin=-0.1)
    with pytest.raises(ValueError, match=r"RoutePriorityConfig\.below_speed_mps"):
        RoutePriorityConfig(below_speed_mps=0.0)


def _plan(ego_speed: float, rule: RoutePriorityConfig) -> Plan:
    scene = lead_vehicle_scene(ego_speed=ego_speed, lead_gap_m=80.0, lead_speed=8.0)  # a free lane ahead
    speeds = ego_speed + 2.0 * 0.1 * np.arange(1, T + 1)  # 2 m/s^2: further than the IDM's 1.5 m/s^2
    config = CoreConfig.published(idm_candidates=IDMCandidateConfig(enabled=True), route_priority=rule)
    return FlowDriveCore(small_net(), config, sampler=fixed_sampler(profile(speeds)[None])).plan(scene)


def test_the_core_drives_an_idm_proposal_instead_of_the_better_sample_only_when_slow() -> None:
    plain = _plan(1.0, RoutePriorityConfig())
    assert plain.scores is not None and plain.chosen_source == "sampled" and plain.chosen_index == 0
    assert plain.scores[0] > plain.scores[1:].max() > 0.0  # the sample progresses furthest
    every = RoutePriorityConfig(below_speed_mps=2.0, margin=1.0)
    slow = _plan(1.0, every)
    assert slow.chosen_source == "idm" and slow.best_index == 0 and not slow.emergency_brake
    assert slow.scores is not None and slow.chosen_index == 1 + int(np.argmax(slow.scores[1:]))
    assert slow.candidates is not None and slow.chosen_index is not None  # the proposal is what is driven
    np.testing.assert_allclose(slow.poses[1:], local_to_global_poses(slow.candidates[slow.chosen_index], slow.poses[0]))
    assert _plan(3.0, every).chosen_source == "sampled"  # above the speed: the scorer's choice
    assert _plan(1.0, RoutePriorityConfig(below_speed_mps=2.0, margin=0.0)).chosen_source == "sampled"
