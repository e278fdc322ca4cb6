"""The step-time budget guard: when a planning step runs over a share of its budget, the next steps sample less.

:class:`BudgetGuard` is a small state machine fed with the measured wall time of each finished step
(:meth:`BudgetGuard.update`); it answers the degradation level of the next step. Level 0 is the configured sampling.
Level ``i >= 1`` is ``BudgetConfig.levels[i - 1]``: a :class:`BudgetLevel` caps the candidates and the Euler steps
(:func:`degraded_sampling`), without touching the network. The rules, with ``B = step_budget_s``:

- a step that took more than ``trigger_share * B`` moves the next steps one level down (the last level stays);
- ``recover_after_steps`` steps in a row under ``recover_share * B`` move one level back up (0: never);
- the first degradation is logged once, as a warning with the measured time and the new level (later level changes
  at debug level); :meth:`BudgetGuard.reset` goes back to level 0 (a new scenario).

With ``step_budget_s: null`` (the default) the guard is off: the level stays 0 and nothing changes. The devkit's
submission server gives a step 1 s (``docs/submission.md``), so ``step_budget_s: 1.0`` is where it is meant to be
used; the conversion of the devkit input and the output trajectory run outside the measured step, which the share
below 1 leaves room for.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import Optional, Tuple

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.planning.candidates import SamplingConfig
from flowdrive_planner.validation import check_int, check_number

__all__ = ["BudgetConfig", "BudgetGuard", "BudgetLevel", "degraded_sampling"]

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class BudgetLevel:
    """One degradation level; each value caps the configured one (None: keep it).

    Attributes:
        noises_per_offset: at most this many longitudinal factors (the first ones), i.e. noises per lateral offset:
            ``K = min(n, F) * M`` (FlowDrive*; every lateral offset stays). FlowDrive (K = 1) ignores it.
        num_steps: at most this many Euler steps (velocity calls).
    """

    noises_per_offset: Optional[int] = None
    num_steps: Optional[int] = None

    def __post_init__(self) -> None:
        check_types(self)
        for name in ("noises_per_offset", "num_steps"):
            value = getattr(self, name)
            if value is not None:
                check_int(f"BudgetLevel.{name}", value, minimum=1)


def _cap(value: Optional[int]) -> float:
    """A level value as a cap (None: no cap)."""
    return float("inf") if value is None else float(value)


def _default_levels() -> Tuple[BudgetLevel, ...]:
    """K 30 -> 15 -> 5, then 8 -> 4 Euler steps."""
    return (BudgetLevel(noises_per_offset=3), BudgetLevel(noises_per_offset=1), BudgetLevel(1, 4))


@dataclass(frozen=True)
class BudgetConfig:
    """Settings of the step-time budget guard (one YAML node; the module docstring has the rules).

    Attributes:
        step_budget_s: [s] the time one planning step may take; None: guard off (the default).
        trigger_share: [-] in (0, 1]: a step over ``trigger_share * step_budget_s`` degrades the next steps.
        recover_share: [-] in (0, trigger_share): a step under ``recover_share * step_budget_s`` counts to recovery.
        recover_after_steps: [steps] that many such steps in a row step one level back up; 0: never.
        levels: the degradation levels in order, each at least as degraded as the one before and more in one value.
    """

    step_budget_s: Optional[float] = None
    trigger_share: float = 0.8
    recover_share: float = 0.5
    recover_after_steps: int = 20
    levels: Tuple[BudgetLevel, ...] = dataclasses.field(default_factory=_default_levels)

    def __post_init__(self) -> None:
        check_types(self)
        if self.step_budget_s is not None:
            check_number("BudgetConfig.step_budget_s", self.step_budget_s, above=0.0, what="null or a number")
        check_number("BudgetConfig.trigger_share", self.trigger_share, above=0.0, at_most=1.0)
        check_number(
            "BudgetConfig.recover_share",
            self.recover_share,
            above=0.0,
            below=self.trigger_share,
            what="a number below trigger_share,",
        )
        check_int("BudgetConfig.recover_after_steps", self.recover_after_steps, minimum=0)
        if len(self.levels) == 0:
            raise ValueError("BudgetConfig.levels: expected at least one degradation level, got none")
        previous = BudgetLevel()
        for index, level in enumerate(self.levels):
            caps = [(_cap(level.noises_per_offset), _cap(previous.noises_per_offset))]
            caps.append((_cap(level.num_steps), _cap(previous.num_steps)))
            if any(new > old for new, old in caps) or all(new == old for new, old in caps):
                before = "the configured sampling" if index == 0 else str(previous)
                raise ValueError(
                    f"BudgetConfig.levels[{index}]: expected a level more degraded than the one before ({before}): "
                    f"no value larger, at least one smaller; got {level}"
                )
            previous = level

    @property
    def enabled(self) -> bool:
        """Whether the guard acts (``step_budget_s`` is set)."""
        return self.step_budget_s is not None


def degraded_sampling(config: SamplingConfig, level: BudgetLevel) -> SamplingConfig:
    """``config`` with its candidates and Euler steps capped by ``level`` (the first longitudinal factors kept)."""
    guidance = config.guidance
    noises = len(guidance.longitudinal_factors)
    if level.noises_per_offset is not None and level.noises_per_offset < noises:
        factors = guidance.longitudinal_factors[: level.noises_per_offset]
        guidance = dataclasses.replace(guidance, longitudinal_factors=factors)
    num_steps = config.num_steps if level.num_steps is None else min(config.num_steps, level.num_steps)
    return dataclasses.replace(config, num_steps=num_steps, guidance=guidance)


class BudgetGuard:
    """The budget state machine (module docstring): ``level = guard.update(step_s)`` after every step.

    Args:
        config: the guard's settings (off unless ``step_budget_s`` is set).
    """

    def __init__(self, config: Optional[BudgetConfig] = None) -> None:
        self.config = config if config is not None else BudgetConfig()
        self._level = 0
        self._calm_steps = 0
        self._warned = False

    @property
    def level(self) -> int:
        """The level of the next step: 0 (configured sampling) .. ``len(config.levels)``."""
        return self._level

    def reset(self) -> None:
        """Back to level 0 with no recovery progress (a new scenario); the one warning stays spent."""
        self._level = 0
        self._calm_steps = 0

    def update(self, step_s: float) -> int:
        """Feed the wall time [s] of the step just finished; returns the level of the next step."""
        config = self.config
        if config.step_budget_s is None:
            return self._level
        check_number("BudgetGuard.update: step_s", step_s, at_least=0.0)
        budget = config.step_budget_s
        if step_s > config.trigger_share * budget:
            self._calm_steps = 0
            if self._level < len(config.levels):
                self._level += 1
                self._log_change(step_s, "over")
        elif step_s < config.recover_share * budget and self._level > 0 and config.recover_after_steps > 0:
            self._calm_steps += 1
            if self._calm_steps >= config.recover_after_steps:
                self._calm_steps = 0
                self._level -= 1
                self._log_change(step_s, "under")
        else:
            self._calm_steps = 0
        return self._level

    def _log_change(self, step_s: float, side: str) -> None:
        config = self.config
        share = config.trigger_share if side == "over" else config.recover_share
        level = "the configured sampling" if self._level == 0 else str(config.levels[self._level - 1])
        args = (step_s, side, share, config.step_budget_s, self._level, len(config.levels), level)
        message = "planning step took %.3f s, %s %g of the %g s budget: next steps at level %d of %d (%s)"
        if not self._warned and side == "over":
            self._warned = True
            LOG.warning(message + "; later level changes are logged at debug level", *args)
        else:
            LOG.debug(message, *args)
