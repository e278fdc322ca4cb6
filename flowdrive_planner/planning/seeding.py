"""The per-step seed rule of every FlowDrive planner: the sampling noise of step ``i`` of a run with seed ``s`` comes
from a CPU generator seeded with ``s * 1_000_003 + i`` (the same noise on every device, no two (seed, step) pairs of
nearby seeds sharing a stream within a 15 s scenario)."""

from __future__ import annotations

import torch

__all__ = ["STEP_SEED_STRIDE", "step_generator", "step_seed"]

STEP_SEED_STRIDE = 1_000_003  # a prime larger than any run's step count


def step_seed(seed: int, step: int) -> int:
    """The noise seed of planning step ``step`` (0 at the first step) in a run with seed ``seed``."""
    return int(seed) * STEP_SEED_STRIDE + int(step)


def step_generator(seed: int, step: int) -> torch.Generator:
    """A CPU ``torch.Generator`` seeded with :func:`step_seed`."""
    return torch.Generator().manual_seed(step_seed(seed, step))
