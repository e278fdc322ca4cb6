"""PDM-Closed's IDM proposals as FlowDrive* candidates: equal to PDM-Closed's own proposals in the ego frame, none
without a route, the core choosing one when the only sample collides, the horizon check."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from flowdrive_planner.geometry import global_to_local_poses
from flowdrive_planner.planning import CoreConfig, FlowDriveCore, SamplingConfig
from flowdrive_planner.planning.idm_candidates import IDMCandidateConfig, idm_candidates
from flowdrive_planner.planning.idm_proposals import IDMProposalConfig
from flowdrive_planner.planning.lanes import current_lane
from flowdrive_planner.planning.pdm_closed import PdmClosedConfig, PdmClosedCore
from flowdrive_planner.planning.route_copies import RouteCopyConfig
from flowdrive_planner.scene import Scene
from flowdrive_planner.scoring import ForecastConfig, route_centerline

from .scenes import lead_vehicle_scene, small_net
from .test_core import fixed_sampler, profile

ON = IDMCandidateConfig(enabled=True)


def test_the_candidates_are_pdm_closeds_proposals_in_the_ego_frame() -> None:
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=25.0, lead_speed=2.0)
    route = route_centerline(scene)
    candidates = idm_candidates(scene, route, current_lane(scene, route), ON, ForecastConfig())
    pdm = PdmClosedCore(PdmClosedConfig(proposals=IDMProposalConfig(trajectory_steps=40))).plan(scene)
    assert pdm.proposals is not None and candidates.shape == (15, 40, 3)
    expected = global_to_local_poses(pdm.proposals[:, 1:], np.asarray(scene.ego.pose))
    np.testing.assert_allclose(candidates, expected, atol=1e-9)
    # lateral-major: offsets 0, -1, +1 m of the lane centre ego drives on; the full-speed proposal of the centre
    # path stays behind the lead (25 m ahead, 2 m/s for 4 s), faster targets get at least as far
    np.testing.assert_allclose(candidates[5:10, -1, 1] - candidates[0:5, -1, 1], -1.0, atol=1e-6)
    np.testing.assert_allclose(candidates[10:15, -1, 1] - candidates[0:5, -1, 1], 1.0, atol=1e-6)
    assert np.all(np.diff(candidates[0:5, -1, 0]) >= -1e-9) and candidates[4, -1, 0] < 25.0 + 2.0 * 4.0


def test_no_candidates_without_a_route() -> None:
    scene = lead_vehicle_scene()
    lost = Scene(scene.ego, scene.agents, scene.static_objects, scene.map, scene.traffic_lights, ("nowhere",))
    assert idm_candidates(lost, route_centerline(lost), None, ON, ForecastConfig()).shape == (0, 40, 3)


def test_the_core_drives_an_idm_candidate_when_the_only_sample_collides() -> None:
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=25.0, lead_speed=0.0)  # stopped lead, above the EB gate
    sampler = fixed_sampler(profile(np.full(40, 8.0))[None])  # keeps 8 m/s into it
    plan = FlowDriveCore(small_net(), CoreConfig.published(idm_candidates=ON), sampler=sampler).plan(scene)
    assert plan.candidates is not None and plan.candidates.shape == (16, 40, 3)
    assert plan.metrics is not None and plan.metrics.no_at_fault_collision[0] == 0.0
    assert plan.chosen_index is not None and plan.chosen_index >= 1 and not plan.emergency_brake
    assert plan.metrics.no_at_fault_collision[plan.chosen_index] == 1.0
    assert plan.candidate_sources == ("sampled",) + ("idm",) * 15 and plan.chosen_source == "idm"


def test_the_hybrid_step_scores_the_samples_then_six_copies_then_fifteen_proposals() -> None:
    scene = lead_vehicle_scene(ego_speed=8.0, lead_gap_m=25.0, lead_speed=2.0)
    hybrid = CoreConfig(
        route_copies=RouteCopyConfig(num_copies=6),
        idm_candidates=ON,
        forecast=ForecastConfig(decelerating_agents=True, drivable_radius_m=120.0),
        sampling=SamplingConfig(num_steps=2),
    )
    plan = FlowDriveCore(small_net(), hybrid).plan(scene, torch.Generator().manual_seed(0))
    assert plan.candidates is not None and plan.candidates.shape == (30 + 6 + 15, 40, 3)
    route = route_centerline(scene)
    expected = idm_candidates(scene, route, current_lane(scene, route), ON, hybrid.forecast)
    np.testing.assert_allclose(plan.candidates[36:], expected, atol=1e-12)
    assert plan.candidate_sources == ("sampled",) * 30 + ("copy",) * 6 + ("idm",) * 15


def test_the_proposal_horizon_must_be_the_cores() -> None:
    short = IDMCandidateConfig(enabled=True, proposals=IDMProposalConfig(proposal_steps=30, trajectory_steps=40))
    with pytest.raises(ValueError, match=r"idm_candidates\.proposals: expected proposal_steps = horizon_steps = 40"):
        CoreConfig(idm_candidates=short)
