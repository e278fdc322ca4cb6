"""The stages :meth:`FlowDriveCore.plan` times (``Plan.timings_ms``) and their per-step series.

A step records only the stages it ran: FlowDrive mode (K = 1, unscored) has no ``score*`` entries, and a fallback
stops at the failing stage. :func:`stage_series` turns a list of steps into one array per stage with 0 where a step
did not run that stage, so that every series has one value per step.
"""

from __future__ import annotations

from typing import Dict, Mapping, Sequence, Tuple

import numpy as np

__all__ = ["CORE_STAGES", "stage_series"]

CORE_STAGES: Tuple[str, ...] = (
    "route",
    "features",
    "encode",
    "sample",
    "postprocess",
    "score",
    "score.context",
    "score.track",
    "score.metrics",
    "select",
)
"""The recipe's timed stages in order (``Plan.timings_ms`` also holds ``total``, the whole call)."""


def stage_series(
    timings_ms: Sequence[Mapping[str, float]], stages: Sequence[str] = CORE_STAGES
) -> Dict[str, np.ndarray]:
    """Per stage in ``stages``: ``[N]`` its wall time [ms] in each of the ``N`` steps' ``timings_ms`` (0 where a
    step did not run it)."""
    return {name: np.array([float(step.get(name, 0.0)) for step in timings_ms], dtype=np.float64) for name in stages}
