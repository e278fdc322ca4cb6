"""PDM-style candidate scoring: typed inputs, pure metrics, aggregation, and the LQR + bicycle re-simulation.

Typical use: ``context, collided = build_scoring_context(scene, previously_collided=collided)``, then
``states = simulate(reference_poses, context.ego_state, context.vehicle, context.dt)`` and
``result = score_candidates(states, context, ScorerConfig())``.
"""

from __future__ import annotations

from flowdrive_planner.scoring.centerline import RouteCenterline, route_centerline
from flowdrive_planner.scoring.context import DrivableArea, ObstacleForecast, RedLights, ScoringContext
from flowdrive_planner.scoring.driven_comfort import DrivenHistory, driven_history
from flowdrive_planner.scoring.forecast import ForecastConfig, build_scoring_context
from flowdrive_planner.scoring.scorer import (
    MetricBreakdown,
    ScorerConfig,
    ScoreResult,
    needs_emergency_brake,
    score_candidates,
)
from flowdrive_planner.scoring.states import BoxPoint, ego_box_coords
from flowdrive_planner.scoring.tracker import TrackerConfig, candidate_reference_poses, simulate
from flowdrive_planner.state_index import StateIndex

__all__ = [
    "BoxPoint",
    "DrivableArea",
    "DrivenHistory",
    "ForecastConfig",
    "MetricBreakdown",
    "ObstacleForecast",
    "RedLights",
    "RouteCenterline",
    "ScoreResult",
    "ScorerConfig",
    "ScoringContext",
    "StateIndex",
    "TrackerConfig",
    "build_scoring_context",
    "candidate_reference_poses",
    "driven_history",
    "ego_box_coords",
    "needs_emergency_brake",
    "route_centerline",
    "score_candidates",
    "simulate",
]
