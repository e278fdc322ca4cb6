""":class:`Plan`: the result of one planning step (the trajectory plus everything behind the choice)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Optional, Tuple

import numpy as np

from flowdrive_planner.geometry import global_to_local_poses
from flowdrive_planner.scoring import MetricBreakdown
from flowdrive_planner.validation import check_array, check_int

__all__ = ["CANDIDATE_SOURCES", "Plan"]

CANDIDATE_SOURCES = ("previous", "sampled", "copy", "idm", "brake")  # where a scored candidate came from


@dataclass(frozen=True, eq=False)
class Plan:
    """One planning step's output.

    Attributes:
        poses: ``[T+1, 3]`` global rear-axle poses (x [m], y [m], heading [rad]); row 0 is the current pose.
        times_s: ``[T+1]`` times [s] from now (``times_s[0] = 0``), increasing.
        mode: ``"flowdrive"`` or ``"flowdrive_star"``.
        chosen_index: the candidate returned as ``poses``; None when ``poses`` is a brake plan (fallback or
            emergency brake).
        best_index: the scorer's best candidate (first maximum of ``scores``); None when nothing was scored.
        scores: ``[K]`` candidate scores in [0, 1], or None when nothing was scored.
        metrics: the per-candidate metric breakdown behind ``scores`` (None when nothing was scored).
        candidates: ``[K, T, 3]`` post-processed candidates in the ego frame (for rendering); None if sampling
            did not produce finite candidates.
        timings_ms: wall time [ms] per recipe step (``features``, ``encode``, ``sample``, ``postprocess``,
            ``score`` with ``score.context`` / ``score.track`` / ``score.metrics``, ``select``) and ``total``.
        fallback: True when a failure or a non-finite value replaced the plan by a brake plan.
        fallback_reason: what went wrong (None unless ``fallback``).
        emergency_brake: True when the scorer's emergency brake replaced the chosen candidate.
        budget_level: the budget guard's sampling level of this step (0: the configured sampling; ``i``: the
            core's ``budget.levels[i - 1]``, fewer candidates or Euler steps).
        candidate_sources: one label per candidate, where it came from (:data:`CANDIDATE_SOURCES`: ``previous``
            plan, ``sampled``, route ``copy``, ``idm`` proposal, ``brake`` plan); empty when not known.
    """

    poses: np.ndarray
    times_s: np.ndarray
    mode: str
    chosen_index: Optional[int] = None
    best_index: Optional[int] = None
    scores: Optional[np.ndarray] = None
    metrics: Optional[MetricBreakdown] = None
    candidates: Optional[np.ndarray] = None
    timings_ms: Dict[str, float] = field(default_factory=dict)
    fallback: bool = False
    fallback_reason: Optional[str] = None
    emergency_brake: bool = False
    budget_level: int = 0
    candidate_sources: Tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_int("Plan.budget_level", self.budget_level, minimum=0)
        poses = check_array("Plan.poses", self.poses, (None, 3))
        if poses.shape[0] < 2:
            raise ValueError(f"Plan.poses: expected shape [T+1 >= 2, 3], got {list(poses.shape)}")
        times = check_array("Plan.times_s", self.times_s, (poses.shape[0],))
        if times[0] != 0.0 or not np.all(np.diff(times) > 0):
            raise ValueError(f"Plan.times_s: expected increasing times starting at 0, got {times[:3].tolist()}...")
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "times_s", times)
        if self.scores is not None:
            scores = check_array("Plan.scores", self.scores, (None,))
            object.__setattr__(self, "scores", scores)
        if self.candidates is not None:
            candidates = check_array("Plan.candidates", self.candidates, (None, poses.shape[0] - 1, 3))
            object.__setattr__(self, "candidates", candidates)
            if self.scores is not None and len(self.scores) != len(candidates):
                raise ValueError(
                    f"Plan.scores: expected one score per candidate ({len(candidates)}), got {len(self.scores)}"
                )
        count = None if self.candidates is None else len(self.candidates)
        for name in ("chosen_index", "best_index"):
            index = getattr(self, name)
            if index is not None and (count is None or not 0 <= index < count):
                raise ValueError(f"Plan.{name}: expected an index into {count} candidates, got {index}")
        sources = tuple(self.candidate_sources)
        object.__setattr__(self, "candidate_sources", sources)
        if sources and (len(sources) != count or not set(sources) <= set(CANDIDATE_SOURCES)):
            raise ValueError(
                f"Plan.candidate_sources: expected one of {list(CANDIDATE_SOURCES)} per candidate ({count}), got "
                f"{len(sources)} labels {sorted(set(sources))}"
            )
        if self.fallback and not self.fallback_reason:
            raise ValueError("Plan.fallback_reason: expected a reason for a fallback plan, got none")

    @property
    def num_candidates(self) -> int:
        """``K`` (0 when no finite candidates were produced)."""
        return 0 if self.candidates is None else len(self.candidates)

    @property
    def chosen_source(self) -> str:
        """What was driven: ``fallback``, ``emergency_brake``, or the source label of the chosen candidate
        (``unknown`` without labels or without a chosen candidate)."""
        if self.fallback:
            return "fallback"
        if self.emergency_brake:
            return "emergency_brake"
        if self.chosen_index is None or not self.candidate_sources:
            return "unknown"
        return self.candidate_sources[self.chosen_index]

    @property
    def horizon_s(self) -> float:
        """Plan length [s]."""
        return float(self.times_s[-1])

    def local_poses(self) -> np.ndarray:
        """``[T+1, 3]`` the plan in the current ego frame (row 0 = ``(0, 0, 0)``)."""
        return global_to_local_poses(self.poses, self.poses[0])
