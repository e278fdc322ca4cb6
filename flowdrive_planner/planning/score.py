"""Recipe step 5: score ego-frame candidates in a scene (scoring context, LQR + bicycle re-simulation, metrics)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Dict, FrozenSet, Optional, Protocol

import numpy as np

from flowdrive_planner.scene import Scene
from flowdrive_planner.scoring import (
    ForecastConfig,
    ScorerConfig,
    ScoreResult,
    TrackerConfig,
    build_scoring_context,
    candidate_reference_poses,
    driven_history,
    score_candidates,
    simulate,
)

__all__ = ["CandidateScorer", "PdmCandidateScorer", "ScoringOutcome"]


@dataclass(frozen=True, eq=False)
class ScoringOutcome:
    """What the scoring step returns.

    Attributes:
        result: scores ``[K]``, metric breakdown, best index, emergency-brake flag.
        states: ``[K, T+1, 11]`` re-simulated candidates (global, row 0 = the current state).
        collided: obstacle tokens ego has overlapped so far (carry them to the next step).
        timings_ms: ``context``, ``track`` and ``metrics`` wall times [ms].
    """

    result: ScoreResult
    states: np.ndarray
    collided: FrozenSet[str]
    timings_ms: Dict[str, float] = field(default_factory=dict)


class CandidateScorer(Protocol):
    """``scorer(scene, local_poses [K, T, 3], centerline [P, 2] or None, previously_collided, run_start_s)
    -> ScoringOutcome``."""

    def __call__(
        self,
        scene: Scene,
        local_poses: np.ndarray,
        centerline: Optional[np.ndarray],
        previously_collided: FrozenSet[str],
        run_start_s: Optional[float] = None,
    ) -> ScoringOutcome:
        """Score the candidates (ego frame, ``dt`` apart, the current pose excluded); ``run_start_s`` [s] is the
        time of the run's first planning step (None: unknown)."""
        ...


def _elapsed_ms(start: float) -> float:
    return (time.perf_counter() - start) * 1e3


@dataclass(frozen=True)
class PdmCandidateScorer:
    """The PDM-style scorer of :mod:`flowdrive_planner.scoring` as the scoring step."""

    scorer: ScorerConfig = field(default_factory=ScorerConfig)
    forecast: ForecastConfig = field(default_factory=ForecastConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)

    def __call__(
        self,
        scene: Scene,
        local_poses: np.ndarray,
        centerline: Optional[np.ndarray],
        previously_collided: FrozenSet[str],
        run_start_s: Optional[float] = None,
    ) -> ScoringOutcome:
        """See :class:`CandidateScorer`; ``centerline=None`` lets the context compute it from the route. With
        ``scorer.driven_comfort`` and a ``run_start_s``, comfort also covers the drive since then."""
        start = time.perf_counter()
        context, collided = build_scoring_context(scene, self.forecast, centerline, previously_collided)
        timings = {"context": _elapsed_ms(start)}
        start = time.perf_counter()
        reference = candidate_reference_poses(local_poses, context.ego_state)
        states = simulate(reference, context.ego_state, context.vehicle, context.dt, self.tracker)
        timings["track"] = _elapsed_ms(start)
        start = time.perf_counter()
        driven = None
        if self.scorer.driven_comfort and run_start_s is not None:
            driven = driven_history(scene.ego, run_start_s, context.dt)
        result = score_candidates(states, context, self.scorer, driven)
        timings["metrics"] = _elapsed_ms(start)
        return ScoringOutcome(result, states, collided, timings)
