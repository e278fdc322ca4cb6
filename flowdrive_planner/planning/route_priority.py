"""Route priority at low speed: below a speed, drive a route-following candidate when it scores nearly as well as
the best one.

At walking pace the sampled candidates are short, noisy paths: a sample that moves 2.6 m while turning 1 rad scores
as well as the route's own proposals (every metric is met over so little motion, and it creeps a little further),
and the tracker follows it. Step after step the ego's heading drifts off the lane, until its front corner reaches
the next lane (the held-out stopping_with_lead failures, ``docs/results.md``). The route copies and the IDM
proposals follow the route centreline, so their headings cannot drift.

:func:`prioritized_index` chooses, when ego is slower than ``below_speed_mps``, the best candidate whose source is in
``sources`` if its score is at least the best score minus ``margin`` and above 0; otherwise the scorer's best.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from flowdrive_planner.config_mapping import check_types, from_mapping, to_mapping
from flowdrive_planner.validation import check_non_negative, check_positive

__all__ = ["RoutePriorityConfig", "prioritized_index"]

ROUTE_SOURCES = ("copy", "idm")  # candidate sources that follow the route centreline (planning.plan)


@dataclass(frozen=True)
class RoutePriorityConfig:
    """Route priority settings (one YAML node; units in the comments). Off unless ``below_speed_mps`` is set."""

    below_speed_mps: Optional[float] = None  # [m/s] ego slower than this: route candidates first (None: off)
    margin: float = 0.1  # [-] a route candidate within this of the best score is driven instead
    sources: Tuple[str, ...] = ROUTE_SOURCES  # candidate sources that count as route candidates

    def __post_init__(self) -> None:
        check_types(self)
        if self.below_speed_mps is not None:
            check_positive("RoutePriorityConfig.below_speed_mps", self.below_speed_mps)
        check_non_negative("RoutePriorityConfig.margin", self.margin)
        unknown = [source for source in self.sources if source not in ROUTE_SOURCES]
        if unknown or not self.sources:
            raise ValueError(
                f"RoutePriorityConfig.sources: expected a non-empty subset of {list(ROUTE_SOURCES)}, got "
                f"{list(self.sources)}"
            )

    @property
    def enabled(self) -> bool:
        """Whether the rule can change a choice."""
        return self.below_speed_mps is not None

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> RoutePriorityConfig:
        """Build from a plain mapping (a YAML node); unknown keys are an error."""
        return from_mapping(cls, values)

    def to_dict(self) -> Dict[str, Any]:
        """Plain mapping that :meth:`from_dict` turns back into this config."""
        return to_mapping(self)


def prioritized_index(
    config: RoutePriorityConfig, scores: np.ndarray, sources: Sequence[str], best_index: int, ego_speed_mps: float
) -> int:
    """The candidate to drive: ``best_index`` (the scorer's first maximum of ``scores [K]``), or, when ego is slower
    than ``config.below_speed_mps`` [m/s], the first best route candidate (source in ``config.sources``) if its
    score is > 0 and at least ``scores[best_index] - config.margin``.

    Raises:
        ValueError: ``sources`` is not one label per score, or ``best_index`` is out of range.
    """
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 1 or len(sources) != len(scores):
        raise ValueError(f"prioritized_index: expected one source per score, got {len(sources)} for {scores.shape}")
    if not 0 <= best_index < len(scores):
        raise ValueError(f"prioritized_index: best_index {best_index} outside [0, {len(scores)})")
    if config.below_speed_mps is None or not ego_speed_mps < config.below_speed_mps:
        return best_index
    route = np.array([source in config.sources for source in sources], dtype=bool)
    if not route.any():
        return best_index
    candidate = int(np.argmax(np.where(route, scores, -np.inf)))
    if scores[candidate] > 0.0 and scores[candidate] >= scores[best_index] - config.margin:
        return candidate
    return best_index
