"""Learning-rate schedule: linear warm-up, then half-cosine decay, counted in *optimizer* steps.

Optimizer step ``s = 0, 1, ...`` (the ``s``-th call of ``optimizer.step()``) uses ``lr = base_lr * factor(s)``::

    factor(s) = (s + 1) / W                                     for s < W     (W = warmup_steps)
    factor(s) = m + (1 - m) * (1 + cos(pi * p)) / 2,  p = (s - W) / (S - W)   for W <= s < S (S = total_steps)
    factor(s) = m                                               for s >= S    (m = min_ratio)

The warm-up is a number of optimizer steps and does not depend on gradient accumulation or the number of
processes (the official code divided it by the accumulation steps, so its warm-up shrank on fewer GPUs).
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping

import torch

__all__ = ["WarmupCosineSchedule", "warmup_cosine_factor"]


def warmup_cosine_factor(step: int, warmup_steps: int, total_steps: int, min_ratio: float = 0.0) -> float:
    """``factor(step)`` of the module docstring."""
    if step < 0:
        raise ValueError(f"step: expected >= 0, got {step}")
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    if step >= total_steps:
        return min_ratio
    progress = (step - warmup_steps) / max(1, total_steps - warmup_steps)
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


class WarmupCosineSchedule:
    """Sets every parameter group's ``lr`` to ``base_lr * factor(step)``; call :meth:`step` after each optimizer step.

    Args:
        optimizer: its groups' current ``lr`` are the base rates.
        warmup_steps: ``W >= 0`` optimizer steps of linear warm-up.
        total_steps: ``S >= W``, the step at which the cosine reaches ``min_ratio``.
        min_ratio: final ``lr`` as a fraction of the base, in [0, 1].
    """

    def __init__(
        self, optimizer: torch.optim.Optimizer, warmup_steps: int, total_steps: int, min_ratio: float = 0.0
    ) -> None:
        if warmup_steps < 0 or total_steps < warmup_steps or total_steps < 1:
            raise ValueError(
                f"WarmupCosineSchedule: expected 0 <= warmup_steps <= total_steps and total_steps >= 1, "
                f"got {warmup_steps} and {total_steps}"
            )
        if not 0.0 <= min_ratio <= 1.0:
            raise ValueError(f"WarmupCosineSchedule.min_ratio: expected a value in [0, 1], got {min_ratio}")
        self.optimizer = optimizer
        self.warmup_steps, self.total_steps, self.min_ratio = int(warmup_steps), int(total_steps), float(min_ratio)
        self.base_lrs: List[float] = [float(group["lr"]) for group in optimizer.param_groups]
        self.last_step = 0  # optimizer steps taken
        self._apply()

    def factor(self) -> float:
        """The factor of the next optimizer step."""
        return warmup_cosine_factor(self.last_step, self.warmup_steps, self.total_steps, self.min_ratio)

    def _apply(self) -> None:
        factor = self.factor()
        for group, base in zip(self.optimizer.param_groups, self.base_lrs):
            group["lr"] = base * factor

    def step(self) -> None:
        """Advance by one optimizer step and set the next rate."""
        self.last_step += 1
        self._apply()

    def get_last_lr(self) -> List[float]:
        """The rates the next optimizer step will use."""
        return [float(group["lr"]) for group in self.optimizer.param_groups]

    def state_dict(self) -> Dict[str, Any]:
        """Plain state (weights_only-safe)."""
        return {
            "warmup_steps": self.warmup_steps,
            "total_steps": self.total_steps,
            "min_ratio": self.min_ratio,
            "base_lrs": list(self.base_lrs),
            "last_step": self.last_step,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Inverse of :meth:`state_dict` (also sets the optimizer's rates)."""
        expected = {"warmup_steps", "total_steps", "min_ratio", "base_lrs", "last_step"}
        if set(state) != expected:
            raise ValueError(
                f"WarmupCosineSchedule.load_state_dict: expected keys {sorted(expected)}, got {sorted(state)}"
            )
        if len(state["base_lrs"]) != len(self.optimizer.param_groups):
            raise ValueError(
                f"WarmupCosineSchedule.load_state_dict: expected {len(self.optimizer.param_groups)} "
                f"base rates, got {len(state['base_lrs'])}"
            )
        self.warmup_steps, self.total_steps = int(state["warmup_steps"]), int(state["total_steps"])
        self.min_ratio, self.last_step = float(state["min_ratio"]), int(state["last_step"])
        self.base_lrs = [float(v) for v in state["base_lrs"]]
        self._apply()
