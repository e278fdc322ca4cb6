""":class:`PdmClosedCore`: the rule-based PDM-Closed planner (tuplan_garage), Scene -> :class:`PdmClosedPlan`.

It sees only what a devkit planner sees: the scene (ego, agents, static objects, lights), its map view and the
route roadblock ids. One step (``docs/planning.md``):

1. centreline: at the first step after :meth:`PdmClosedCore.reset` (as PDM-Closed does), the route centreline
   (:func:`~flowdrive_planner.scoring.centerline.route_centerline`: starting lane, Dijkstra over the route lanes);
   kept for the scenario, it is path 0 of the proposals and the line progress is scored along;
2. forecast: :func:`~flowdrive_planner.scoring.forecast.build_scoring_context` over the trajectory horizon
   (constant velocity, held every 2 steps; obstacles ego touches are ignored from then on);
3. proposals: :class:`~flowdrive_planner.planning.idm_proposals.IDMProposals` (5 speed fractions x 3 lateral
   offsets, 40 steps of 0.1 s) following the forecast obstacles and the red on-route lane connectors, at the
   speed limit of the lane ego drives in; a red connector ego is already inside is ignored from then on;
4. score: LQR + bicycle re-simulation (:func:`~flowdrive_planner.scoring.tracker.simulate`) and the scorer in
   ``pdm_compat`` mode;
5. select: the best proposal extended to 80 steps with the same policy and path (the un-simulated IDM poses, row
   0 on the path); the emergency brake (the best one collides at fault within 2 s while ego is at most 5 m/s)
   gives :func:`~flowdrive_planner.planning.fallback.brake_plan` along the centreline instead.

Any failure gives a brake plan and one warning; :meth:`PdmClosedCore.plan` never raises for a valid scene.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Dict, FrozenSet, Optional, Set

import numpy as np
from shapely.geometry import Polygon

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.planning.fallback import FallbackConfig, brake_plan
from flowdrive_planner.planning.idm_proposals import IDMProposalConfig, IDMProposals, leader_obstacles
from flowdrive_planner.planning.proposal_path import ProposalPath
from flowdrive_planner.planning.stage_timer import StageTimer
from flowdrive_planner.scene import Scene
from flowdrive_planner.scoring import (
    ForecastConfig,
    MetricBreakdown,
    ScorerConfig,
    TrackerConfig,
    build_scoring_context,
    ego_box_coords,
    route_centerline,
    score_candidates,
    simulate,
)
from flowdrive_planner.scoring.centerline import starting_lane
from flowdrive_planner.state_index import StateIndex

__all__ = ["PdmClosedConfig", "PdmClosedCore", "PdmClosedPlan"]

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class PdmClosedConfig:
    """PDM-Closed settings: proposals, forecast (over the trajectory horizon), scorer (``pdm_compat``), tracker
    and brake plans."""

    proposals: IDMProposalConfig = field(default_factory=IDMProposalConfig)
    # 81 steps: the leaders of the 80-step trajectory; drivable area within 120 m: the 4 s proposals at up to 29 m/s
    # (50 m, PDM's radius, cuts fast proposals off the map where roadblocks are short: off-road, then DAC = 0)
    forecast: ForecastConfig = field(default_factory=lambda: ForecastConfig(num_steps=81, drivable_radius_m=120.0))
    scorer: ScorerConfig = field(default_factory=lambda: ScorerConfig(mode="pdm_compat"))
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    fallback: FallbackConfig = field(default_factory=FallbackConfig)

    def __post_init__(self) -> None:
        check_types(self)
        if abs(self.forecast.dt - self.proposals.dt_s) > 1e-12:
            raise ValueError(
                f"PdmClosedConfig.forecast.dt: expected proposals.dt_s = {self.proposals.dt_s}, got {self.forecast.dt}"
            )
        if self.forecast.num_steps < self.proposals.trajectory_steps + 1:
            raise ValueError(
                f"PdmClosedConfig.forecast.num_steps: expected >= {self.proposals.trajectory_steps + 1} "
                f"(the trajectory horizon), got {self.forecast.num_steps}"
            )


@dataclass(frozen=True, eq=False)
class PdmClosedPlan:
    """One PDM-Closed step's output.

    Attributes:
        poses: ``[T+1, 3]`` global rear-axle poses at ``times_s`` (row 0: the best proposal's start on its path,
            or ego's pose for a brake plan).
        times_s: ``[T+1]`` times [s] from now.
        proposals: ``[K, P+1, 3]`` global poses of the scored proposals (None when none were built).
        scores: ``[K]`` proposal scores (None when nothing was scored).
        metrics: the metric breakdown behind ``scores``.
        best_index: the best proposal (first maximum), None when nothing was scored.
        emergency_brake: True when the emergency brake replaced the best proposal.
        fallback_reason: why a failure replaced the plan by a brake plan (None otherwise).
        timings_ms: wall time [ms] of ``centerline``, ``context``, ``proposals``, ``track``, ``score``, ``select``
            and ``total``.
    """

    poses: np.ndarray
    times_s: np.ndarray
    proposals: Optional[np.ndarray] = None
    scores: Optional[np.ndarray] = None
    metrics: Optional[MetricBreakdown] = None
    best_index: Optional[int] = None
    emergency_brake: bool = False
    fallback_reason: Optional[str] = None
    timings_ms: Dict[str, float] = field(default_factory=dict)

    @property
    def fallback(self) -> bool:
        """True when a failure replaced the plan by a brake plan."""
        return self.fallback_reason is not None


class PdmClosedCore:
    """The PDM-Closed step (module docstring); keeps the centreline, the touched obstacles and the red lights ego
    has entered across calls: call :meth:`reset` before a new scenario."""

    def __init__(self, config: Optional[PdmClosedConfig] = None) -> None:
        self.config = config if config is not None else PdmClosedConfig()
        self.path: Optional[ProposalPath] = None
        self.collided: FrozenSet[str] = frozenset()
        self.entered_red: Set[str] = set()

    def reset(self) -> None:
        """Forget the centreline and everything remembered about the last scenario."""
        self.path = None
        self.collided = frozenset()
        self.entered_red = set()

    @property
    def times_s(self) -> np.ndarray:
        """``[T+1]`` times [s] of the returned trajectory."""
        proposals = self.config.proposals
        return np.arange(proposals.trajectory_steps + 1) * proposals.dt_s

    def plan(self, scene: Scene) -> PdmClosedPlan:
        """One step; never raises for a valid ``scene`` (failures give a brake plan and one warning)."""
        if not isinstance(scene, Scene):
            raise ValueError(f"PdmClosedCore.plan: scene: expected a Scene, got {type(scene).__name__}")
        start = time.perf_counter()
        timings: Dict[str, float] = {}
        try:
            plan = self._plan(scene, timings)
        except Exception as error:  # never let a planning failure escape: brake instead
            reason = f"{type(error).__name__}: {error}"
            LOG.warning("PDM-Closed planning fell back to a brake plan: %s", reason)
            path = None if self.path is None else self.path.points
            try:
                poses = brake_plan(self.config.fallback, self.times_s, scene.ego.pose, scene.ego.speed, path)
            except Exception:  # an unusable path: brake straight ahead
                poses = brake_plan(self.config.fallback, self.times_s, scene.ego.pose, scene.ego.speed)
            plan = PdmClosedPlan(poses, self.times_s, fallback_reason=reason, timings_ms=timings)
        timings["total"] = (time.perf_counter() - start) * 1e3
        return plan

    def _plan(self, scene: Scene, timings: Dict[str, float]) -> PdmClosedPlan:
        config = self.config
        timer = StageTimer(timings)
        with timer("centerline"):
            if self.path is None:
                route = route_centerline(scene)
                if route is None:
                    raise ValueError(f"no route lane: none of {len(scene.route_roadblock_ids)} roadblocks in the map")
                self.path = ProposalPath.from_points(route.points)
        path = self.path
        with timer("context"):
            context, self.collided = build_scoring_context(scene, config.forecast, path.points, self.collided)
            footprint = Polygon(ego_box_coords(context.ego_state, context.vehicle)[:4])
            red = context.red_lights
            self.entered_red |= {
                lane_id for lane_id, area in zip(red.lane_ids, red.polygons) if area.contains(footprint)
            }
            lane_id = starting_lane(scene)
            limit = None if lane_id is None else scene.map.lane(lane_id).speed_limit_mps
        with timer("proposals"):
            ego_state = context.ego_state
            generator = IDMProposals(
                path,
                leader_obstacles(scene, context, self.entered_red),
                ego_state[[StateIndex.X, StateIndex.Y, StateIndex.HEADING]],
                float(ego_state[StateIndex.VELOCITY_X]),
                limit,
                context.vehicle,
                config.proposals,
            )
            proposals = generator.proposals()
        with timer("track"):
            states = simulate(proposals, ego_state, context.vehicle, context.dt, config.tracker)
        with timer("score"):
            result = score_candidates(states, context, config.scorer)
        with timer("select"):
            best = int(result.best_index)
            if result.emergency_brake:
                LOG.debug("PDM-Closed emergency brake: the best proposal collides at fault within the brake horizon")
                poses = brake_plan(
                    config.fallback, self.times_s, scene.ego.pose, scene.ego.speed, path.points, emergency=True
                )
            else:
                poses = generator.trajectory(best)
            if not np.all(np.isfinite(poses)):
                raise ValueError("non-finite poses of the selected plan")
        return PdmClosedPlan(
            poses=poses,
            times_s=self.times_s,
            proposals=proposals,
            scores=result.scores,
            metrics=result.metrics,
            best_index=best,
            emergency_brake=bool(result.emergency_brake),
            timings_ms=timings,
        )
