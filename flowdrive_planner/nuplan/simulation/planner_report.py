"""The devkit planner's runtime report: the devkit's own fields plus the scene conversion, the planning and the
core's stages per step."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List

from nuplan.planning.simulation.planner.planner_report import PlannerReport

from flowdrive_planner.planning.stages import CORE_STAGES

__all__ = ["STAGE_REPORT_FIELDS", "FlowDrivePlannerReport"]

STAGE_REPORT_FIELDS: Dict[str, str] = {stage: stage.replace(".", "_") + "_runtimes" for stage in CORE_STAGES}
"""Core stage (``Plan.timings_ms`` key) -> its :class:`FlowDrivePlannerReport` field."""


@dataclass(frozen=True)
class FlowDrivePlannerReport(PlannerReport):
    """The devkit's runtime report plus per-step breakdowns (each becomes ``<field>_mean/_median/_std`` columns).

    Attributes:
        scene_conversion_runtimes: devkit input -> Scene per step [s]; a failed conversion counts up to its failure
            (0.0 for a step that failed before converting, e.g. before the planner's ``initialize``).
        planning_runtimes: the rest of the step per step [s]: FlowDriveCore.plan (features, network, scoring) and
            the output trajectory, or the fallback plan of a failed step.
        fallback_flags: 1.0 where the step returned a brake plan (failure or degraded input), else 0.0.
        route_runtimes ... select_runtimes: the core's stages per step [s] (``Plan.timings_ms``, one field per
            :data:`~flowdrive_planner.planning.stages.CORE_STAGES` entry, dots as underscores:
            :data:`STAGE_REPORT_FIELDS`); 0.0 where the step did not run the stage (FlowDrive mode scores
            nothing, a fallback stops at the failing stage, a step that failed before the core ran has 0.0 in all).
    """

    scene_conversion_runtimes: List[float]
    planning_runtimes: List[float]
    fallback_flags: List[float]
    route_runtimes: List[float] = field(default_factory=list)
    features_runtimes: List[float] = field(default_factory=list)
    encode_runtimes: List[float] = field(default_factory=list)
    sample_runtimes: List[float] = field(default_factory=list)
    postprocess_runtimes: List[float] = field(default_factory=list)
    score_runtimes: List[float] = field(default_factory=list)
    score_context_runtimes: List[float] = field(default_factory=list)
    score_track_runtimes: List[float] = field(default_factory=list)
    score_metrics_runtimes: List[float] = field(default_factory=list)
    select_runtimes: List[float] = field(default_factory=list)
