"""The planner-step settings: :class:`CoreConfig`, one YAML node (``config/core/default.yaml``) with the components'
nodes nested.

A setting moves into the defaults only after it wins a paired closed-loop ablation on synthetic-val that hurts no
scenario type (``docs/results.md``). The defaults are the **hybrid step**: the published FlowDrive* candidates plus
6 route copies and PDM-Closed's IDM proposals on the route centreline (offset 0 only), scored with braking forecasts,
a 120 m drivable area that includes the map's drivable areas, and the driven comfort check.
:meth:`CoreConfig.published` (and ``config/core/official.yaml``) is the published step: no rule-based candidates,
PDM's forecast (constant velocity, lane polygons within 50 m) and PDM's comfort check alone.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Dict, Mapping

from flowdrive_planner.config_mapping import check_types, from_mapping
from flowdrive_planner.planning.budget import BudgetConfig
from flowdrive_planner.planning.candidates import PlannerMode, SamplingConfig
from flowdrive_planner.planning.fallback import FallbackConfig
from flowdrive_planner.planning.idm_candidates import IDMCandidateConfig
from flowdrive_planner.planning.postprocess import PostprocessConfig
from flowdrive_planner.planning.route_copies import RouteCopyConfig
from flowdrive_planner.planning.route_priority import RoutePriorityConfig
from flowdrive_planner.scoring import ForecastConfig, ScorerConfig, TrackerConfig
from flowdrive_planner.validation import check_fields, check_int, check_positive

__all__ = ["CoreConfig"]


def _hybrid_route_copies() -> RouteCopyConfig:
    return RouteCopyConfig(num_copies=6)


def _hybrid_idm_candidates() -> IDMCandidateConfig:
    proposals = dataclasses.replace(IDMCandidateConfig().proposals, lateral_offsets_m=(0.0,))
    return IDMCandidateConfig(enabled=True, proposals=proposals)


def _hybrid_scorer() -> ScorerConfig:
    return ScorerConfig(driven_comfort=True)


def _hybrid_forecast() -> ForecastConfig:
    return ForecastConfig(drivable_radius_m=120.0, decelerating_agents=True, map_drivable_area=True)


@dataclass(frozen=True)
class CoreConfig:
    """Planner-step settings, one YAML node with the components' nodes nested (units in the comments)."""

    mode: PlannerMode = "flowdrive_star"  # "flowdrive" (1 sample, no guidance) | "flowdrive_star" (K guided candidates)
    horizon_steps: int = 40  # T poses after the current one (the network's horizon)
    dt_s: float = 0.1  # [s] between poses (postprocess.dt_s and forecast.dt must equal it; the YAML interpolates)
    default_speed_limit_mps: float = 15.0  # [m/s] post-processing limit where the lane under ego has none
    score_single_candidate: bool = False  # FlowDrive mode: also score its sample (enables the emergency brake)
    require_map: bool = True  # no lane within map_check_radius_m of ego: brake plan
    require_route: bool = True  # no route lane in the map view: brake plan
    map_check_radius_m: float = 50.0  # [m]
    keep_previous_plan: bool = False  # offer the last returned plan, re-timed, as candidate 0 (planning/previous_plan)
    network_interval_steps: int = 1  # [steps] run the network every this many steps; in between, its samples re-timed
    route_copies: RouteCopyConfig = field(default_factory=_hybrid_route_copies)  # 6 sampled speeds on the route
    idm_candidates: IDMCandidateConfig = field(default_factory=_hybrid_idm_candidates)  # PDM-Closed's, offset 0
    brake_candidate: bool = False  # also score the fallback brake plan (last candidate; scored modes)
    route_priority: RoutePriorityConfig = field(default_factory=RoutePriorityConfig)  # low speed: route first (off)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    postprocess: PostprocessConfig = field(default_factory=PostprocessConfig)
    scorer: ScorerConfig = field(default_factory=_hybrid_scorer)  # + driven comfort
    forecast: ForecastConfig = field(default_factory=_hybrid_forecast)  # braking agents, 120 m, the map's areas
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    fallback: FallbackConfig = field(default_factory=FallbackConfig)
    budget: BudgetConfig = field(default_factory=BudgetConfig)  # step-time guard (off unless step_budget_s is set)

    def __post_init__(self) -> None:
        check_types(self)
        check_int("CoreConfig.horizon_steps", self.horizon_steps, minimum=3)
        check_int("CoreConfig.network_interval_steps", self.network_interval_steps, minimum=1)
        check_fields(self, check_positive, ("dt_s", "default_speed_limit_mps", "map_check_radius_m"))
        if abs(self.postprocess.dt_s - self.dt_s) > 1e-12 or abs(self.forecast.dt - self.dt_s) > 1e-12:
            raise ValueError(
                f"CoreConfig.dt_s: expected postprocess.dt_s and forecast.dt equal to {self.dt_s}, got "
                f"{self.postprocess.dt_s} and {self.forecast.dt}"
            )
        if self.scorer.driven_comfort and self.horizon_steps < 15:
            raise ValueError(
                f"CoreConfig.scorer.driven_comfort: expected horizon_steps >= 15 (the closed-loop comfort filters "
                f"span 15 frames), got {self.horizon_steps}"
            )
        proposals = self.idm_candidates.proposals
        if proposals.proposal_steps != self.horizon_steps or abs(proposals.dt_s - self.dt_s) > 1e-12:
            raise ValueError(
                f"CoreConfig.idm_candidates.proposals: expected proposal_steps = horizon_steps = {self.horizon_steps} "
                f"and dt_s = {self.dt_s}, got {proposals.proposal_steps} and {proposals.dt_s}"
            )

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> CoreConfig:
        """Build from a plain mapping (a YAML node; nested mappings for the components); unknown keys fail."""
        return from_mapping(cls, values)

    @classmethod
    def published(cls, **changes: Any) -> CoreConfig:
        """The published FlowDrive* step (``config/core/official.yaml``): no route copies, no IDM candidates, PDM's
        forecast and comfort check; ``changes`` are further fields."""
        values: Dict[str, Any] = {
            "route_copies": RouteCopyConfig(),
            "idm_candidates": IDMCandidateConfig(),
            "forecast": ForecastConfig(),
            "scorer": ScorerConfig(),
        }
        values.update(changes)
        return cls(**values)
