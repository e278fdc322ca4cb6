"""The planning step: candidates, post-processing, scoring, selection and the safe fallback (Scene -> Plan).

Typical use: ``core = FlowDriveCore(net)`` (or ``FlowDriveCore.from_checkpoint(path)``), then
``plan = core.plan(scene, generator)`` every step; ``core.reset()`` before a new scenario. See ``docs/planning.md``.
"""

from __future__ import annotations

from flowdrive_planner.planning.budget import BudgetConfig, BudgetGuard, BudgetLevel, degraded_sampling
from flowdrive_planner.planning.candidates import (
    PLANNER_MODES,
    FlowSampler,
    PlannerMode,
    SamplingConfig,
    decode_candidates,
)
from flowdrive_planner.planning.core import CoreConfig, FlowDriveCore, FlowNetwork
from flowdrive_planner.planning.fallback import FallbackConfig, brake_along_path, braking_distance
from flowdrive_planner.planning.lanes import brake_path, current_lane, speed_limit_at_ego
from flowdrive_planner.planning.plan import Plan
from flowdrive_planner.planning.postprocess import (
    PostprocessConfig,
    Postprocessor,
    bound_speed_profile,
    enforce_speed_bounds,
    headings_from_motion,
    postprocess_candidates,
    segment_speeds,
    smooth_poses,
)
from flowdrive_planner.planning.score import CandidateScorer, PdmCandidateScorer, ScoringOutcome
from flowdrive_planner.planning.stages import CORE_STAGES, stage_series

__all__ = [
    "CORE_STAGES",
    "PLANNER_MODES",
    "BudgetConfig",
    "BudgetGuard",
    "BudgetLevel",
    "CandidateScorer",
    "CoreConfig",
    "FallbackConfig",
    "FlowDriveCore",
    "FlowNetwork",
    "FlowSampler",
    "PdmCandidateScorer",
    "Plan",
    "PlannerMode",
    "PostprocessConfig",
    "Postprocessor",
    "SamplingConfig",
    "ScoringOutcome",
    "bound_speed_profile",
    "brake_along_path",
    "brake_path",
    "braking_distance",
    "current_lane",
    "decode_candidates",
    "degraded_sampling",
    "enforce_speed_bounds",
    "headings_from_motion",
    "postprocess_candidates",
    "segment_speeds",
    "smooth_poses",
    "speed_limit_at_ego",
    "stage_series",
]
