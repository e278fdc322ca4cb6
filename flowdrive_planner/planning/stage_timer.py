"""``StageTimer``: wall time of the named stages of one planning step, in milliseconds."""

from __future__ import annotations

import time
from typing import Dict

__all__ = ["StageTimer"]


class StageTimer:
    """``with timer("name"): ...`` adds the block's wall time [ms] to ``timings[name]``."""

    def __init__(self, timings: Dict[str, float]) -> None:
        self.timings = timings
        self.name = ""
        self.start = 0.0

    def __call__(self, name: str) -> StageTimer:
        self.name = name
        return self

    def __enter__(self) -> None:
        self.start = time.perf_counter()

    def __exit__(self, *exc: object) -> None:
        self.timings[self.name] = self.timings.get(self.name, 0.0) + (time.perf_counter() - self.start) * 1e3
