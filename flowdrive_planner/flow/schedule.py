"""Euler time schedules: where the sampler evaluates the velocity and how far each step moves.

A schedule of ``n`` steps is two sequences in flow time (``t = 0`` noise, ``t = 1`` data):

- ``state_times`` ``[n + 1]``: ``0 = t_0 < t_1 < ... < t_n = 1``; step ``i`` moves the sample from ``t_i`` to
  ``t_{i+1}``, i.e. by ``h_i = t_{i+1} - t_i``: ``x <- x + h_i * v(x, s_i)``;
- ``network_times`` ``[n]``: the time ``s_i`` fed to the velocity network at step ``i``.

``"uniform"`` (our default): ``t_i = i / n`` and ``s_i = t_i``.

``"official"``: the official sampler (diffusers' flow-match Euler scheduler with ``time_scale = 2000`` training steps,
shift 1, ``n`` inference steps). In its ``sigma = 1 - t`` convention the states are
``sigma_i = (S - i (S - 1) / (n - 1)) / S`` for ``i < n`` and ``sigma_n = 0``, so the first ``n - 1`` steps have the
same size and the last one only ``1 / S``; the network receives the integers ``k_i = floor(i (S - 1) / (n - 1))``,
i.e. ``s_i = k_i / S``. For ``n = 8``, ``S = 2000``: ``k = 0, 285, 571, 856, 1142, 1427, 1713, 1999`` and step sizes
``0.142786`` (x7) then ``0.0005``. The 8th network call therefore barely moves the sample, and ``s_i`` is slightly
behind ``t_i`` (e.g. ``s_1 = 0.1425`` vs ``t_1 = 0.142786``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Sequence, Tuple, Union

from flowdrive_planner.validation import check_int

__all__ = ["EulerSchedule", "ScheduleName", "injection_steps", "make_schedule"]

ScheduleName = Literal["uniform", "official"]

_TIME_TOLERANCE = 1e-9


@dataclass(frozen=True)
class EulerSchedule:
    """An ``n``-step Euler schedule in flow time (see the module docstring).

    Attributes:
        state_times: ``n + 1`` increasing times from exactly 0 to exactly 1.
        network_times: ``n`` times in [0, 1) passed to the velocity function (they may differ from
            ``state_times[:-1]``; the official ones lag slightly behind).
    """

    state_times: Tuple[float, ...]
    network_times: Tuple[float, ...]

    def __post_init__(self) -> None:
        states = tuple(float(value) for value in self.state_times)
        network = tuple(float(value) for value in self.network_times)
        object.__setattr__(self, "state_times", states)
        object.__setattr__(self, "network_times", network)
        if len(network) < 1:
            raise ValueError("EulerSchedule.network_times: expected at least one step, got none")
        if len(states) != len(network) + 1:
            raise ValueError(
                f"EulerSchedule.state_times: expected {len(network) + 1} values (steps + 1), got {len(states)}"
            )
        if states[0] != 0.0 or states[-1] != 1.0:
            raise ValueError(f"EulerSchedule.state_times: expected to start at 0 and end at 1, got {list(states)}")
        if any(not b > a for a, b in zip(states, states[1:])):
            raise ValueError(f"EulerSchedule.state_times: expected strictly increasing values, got {list(states)}")
        if any(not (math.isfinite(s) and 0.0 <= s < 1.0) for s in network):
            raise ValueError(f"EulerSchedule.network_times: expected values in [0, 1), got {list(network)}")

    @property
    def num_steps(self) -> int:
        """Number of Euler steps ``n`` (= network calls)."""
        return len(self.network_times)

    @property
    def step_sizes(self) -> Tuple[float, ...]:
        """``h_i = t_{i+1} - t_i`` (they sum to 1 up to rounding)."""
        return tuple(b - a for a, b in zip(self.state_times, self.state_times[1:]))

    @classmethod
    def uniform(cls, num_steps: int) -> EulerSchedule:
        """``t_i = i / n``, network times ``t_0 ... t_{n-1}``."""
        _check_steps(num_steps)
        states = tuple(i / num_steps for i in range(num_steps + 1))
        return cls(states, states[:-1])

    @classmethod
    def official(cls, num_steps: int, time_scale: float = 2000) -> EulerSchedule:
        """The official sampler's states and (integer-step) network times for ``time_scale`` training steps.

        ``time_scale`` must be a whole number (``ModelConfig.time_scale`` is a float, e.g. ``2000.0``).
        """
        _check_steps(num_steps)
        if isinstance(time_scale, bool) or not float(time_scale).is_integer() or time_scale < 2:
            raise ValueError(f"time_scale: expected a whole number of training steps >= 2, got {time_scale!r}")
        time_scale = int(time_scale)
        if num_steps == 1:
            return cls((0.0, 1.0), (0.0,))
        last = num_steps - 1
        sigmas = [(time_scale - i * (time_scale - 1) / last) / time_scale for i in range(num_steps)] + [0.0]
        states = tuple(1.0 - sigma for sigma in sigmas)
        network = tuple(((i * (time_scale - 1)) // last) / time_scale for i in range(num_steps))
        return cls(states, network)


def _check_steps(num_steps: int) -> None:
    check_int("num_steps", num_steps, minimum=1)


def make_schedule(
    schedule: Union[ScheduleName, EulerSchedule], num_steps: int = 8, time_scale: float = 2000
) -> EulerSchedule:
    """Resolve a schedule name (``"uniform"`` / ``"official"``) or pass an :class:`EulerSchedule` through.

    An explicit schedule must have ``num_steps`` steps.
    """
    if isinstance(schedule, EulerSchedule):
        if schedule.num_steps != num_steps:
            raise ValueError(f"schedule: expected {num_steps} steps (num_steps), got {schedule.num_steps}")
        return schedule
    if schedule == "uniform":
        return EulerSchedule.uniform(num_steps)
    if schedule == "official":
        return EulerSchedule.official(num_steps, time_scale)
    raise ValueError(f"schedule: expected 'uniform', 'official' or an EulerSchedule, got {schedule!r}")


def injection_steps(schedule: EulerSchedule, times: Sequence[float]) -> Tuple[int, ...]:
    """For each injection flow time ``tau`` in (0, 1], the index of the first Euler step whose update reaches it.

    Step ``i`` qualifies when ``t_{i+1} >= tau`` (up to 1e-9). With 8 uniform steps ``tau = 0.5`` gives step 3
    (``t_4 = 0.5``); with the official schedule it also gives step 3 (``t_4 = 0.571``), the official injection step.

    Raises:
        ValueError: a time outside (0, 1], or two times that map to the same step.
    """
    steps = []
    for tau in times:
        if not (math.isfinite(tau) and 0.0 < tau <= 1.0):
            raise ValueError(f"injection_times: expected values in (0, 1], got {tau}")
        step = next(i for i, t in enumerate(schedule.state_times[1:]) if t >= tau - _TIME_TOLERANCE)
        steps.append(step)
    if len(set(steps)) != len(steps):
        raise ValueError(
            f"injection_times: {list(times)} map to Euler steps {steps} of a {schedule.num_steps}-step schedule; "
            "expected one injection per step"
        )
    return tuple(steps)
