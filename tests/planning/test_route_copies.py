"""Route-following copies: closed forms on straight and circular centrelines, the choice of copied candidates,
when no copies are made, and the core picking a copy when the only sample leaves the road."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flowdrive_planner.planning import CoreConfig, FlowDriveCore
from flowdrive_planner.planning.route_copies import RouteCopyConfig, copied_indices, route_copies

from .scenes import PUBLISHED, lead_vehicle_scene, small_net
from .test_core import TIMES, fixed_sampler, profile

ON = RouteCopyConfig(num_copies=1)


def test_a_copy_keeps_the_distance_profile_and_blends_the_offset_out_on_a_straight_route() -> None:
    centerline = np.stack([np.linspace(-20.0, 100.0, 121), np.zeros(121)], axis=-1)
    ego = np.array([0.0, 0.5, 0.0])  # 0.5 m left of the centreline, aligned with it
    drifting = profile(np.full(40, 5.0), lateral=np.linspace(0.1, 4.0, 40))  # 5 m/s, veering left
    copy = route_copies(drifting[None], centerline, ego, speed_mps=5.0, config=ON)
    assert copy.shape == (1, 40, 3)
    travelled = np.cumsum(np.linalg.norm(np.diff(np.vstack([[0.0, 0.0], drifting[:, :2]]), axis=0), axis=-1))
    np.testing.assert_allclose(copy[0, :, 0], travelled, atol=1e-9)  # straight route: x = distance
    u = np.clip(travelled / 10.0, 0.0, 1.0)  # L = max(5 m, 5 m/s * 2 s) = 10 m
    np.testing.assert_allclose(copy[0, :, 1], 0.5 * (2 * u**3 - 3 * u**2 + 1) - 0.5, atol=1e-9)  # ego frame
    slope = 0.5 * (6 * u**2 - 6 * u) / 10.0
    np.testing.assert_allclose(copy[0, :, 2], np.arctan(slope), atol=1e-9)
    assert np.all(copy[0, travelled >= 10.0, 1] == pytest.approx(-0.5))  # on the centreline after the blend


def test_a_copy_follows_a_circular_route_at_its_arc_length() -> None:
    radius = 30.0
    angles = np.linspace(-0.5, 2.0, 400)
    centerline = radius * np.stack([np.sin(angles), 1.0 - np.cos(angles)], axis=-1)  # left turn, starts at origin
    ego = np.zeros(3)  # on the circle at angle 0, heading along its tangent
    straight = profile(np.full(40, 6.0))  # 6 m/s straight ahead: would leave the curve
    copy = route_copies(straight[None], centerline, ego, speed_mps=6.0, config=ON)[0]
    centre = np.array([0.0, radius])
    np.testing.assert_allclose(np.linalg.norm(copy[:, :2] - centre, axis=-1), radius, atol=0.01)  # on the circle
    angle = np.arctan2(copy[:, 0], radius - copy[:, 1])
    np.testing.assert_allclose(angle * radius, 6.0 * TIMES, rtol=1e-3)  # arc length = distance driven
    np.testing.assert_allclose(copy[:, 2], angle, atol=0.01)  # tangent heading


def test_the_copied_candidates_spread_over_the_distance_rank() -> None:
    finals = [5.0, 1.0, 3.0, 4.0, 2.0]
    candidates = np.stack([profile(np.full(40, final / 4.0)) for final in finals])  # final distance = value
    assert copied_indices(candidates, 3).tolist() == [1, 2, 0]  # slowest, middle, fastest
    assert sorted(copied_indices(candidates, 9).tolist()) == [0, 1, 2, 3, 4]  # at most K
    assert copied_indices(candidates, 0).size == 0


def test_no_copies_when_off_without_a_route_or_far_from_it() -> None:
    centerline = np.stack([np.linspace(-20.0, 100.0, 121), np.zeros(121)], axis=-1)
    candidate = profile(np.full(40, 5.0))[None]
    assert route_copies(candidate, centerline, np.zeros(3), 5.0, RouteCopyConfig()).shape == (0, 40, 3)
    assert route_copies(candidate, None, np.zeros(3), 5.0, ON).shape == (0, 40, 3)
    assert route_copies(candidate, centerline, np.array([0.0, 3.5, 0.0]), 5.0, ON).shape == (0, 40, 3)
    assert route_copies(candidate, np.zeros((3, 2)), np.zeros(3), 5.0, ON).shape == (0, 40, 3)


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="num_copies"):
        RouteCopyConfig(num_copies=-1)
    with pytest.raises(ValueError, match="blend_time_s"):
        RouteCopyConfig(blend_time_s=0.0)


def test_the_core_drives_a_copy_when_the_only_sample_leaves_the_road() -> None:
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=80.0, lead_speed=8.0)  # road y in [-3.5, 3.5]
    off_road = profile(np.full(40, 8.0), lateral=np.linspace(0.3, 12.0, 40))  # ends 12 m to the left
    sampler = fixed_sampler(off_road[None])
    plain = FlowDriveCore(small_net(), PUBLISHED, sampler=sampler).plan(scene)
    assert plain.metrics is not None and plain.metrics.drivable_area_compliance[0] == 0.0
    core = FlowDriveCore(small_net(), CoreConfig.published(route_copies=RouteCopyConfig(num_copies=1)), sampler=sampler)
    plan = core.plan(scene)
    assert plan.candidates is not None and plan.candidates.shape == (2, 40, 3)  # the sample, then its copy
    assert plan.metrics is not None and plan.metrics.drivable_area_compliance[1] == 1.0
    assert plan.chosen_index == 1 and not plan.fallback
    assert plan.candidate_sources == ("sampled", "copy") and plan.chosen_source == "copy"
    assert math.isclose(float(plan.poses[-1, 1]), -1.75, abs_tol=1e-6)  # ends in the middle of ego's lane
