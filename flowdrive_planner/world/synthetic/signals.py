"""Fixed-time traffic-signal plans: phases of green, then yellow and all-red, repeated with an offset."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Dict, Tuple

import numpy as np

from flowdrive_planner.scene import TrafficLightStatus

__all__ = ["SignalPlan"]


@dataclass(frozen=True)
class SignalPlan:
    """A cycle of phases controlling lane connectors.

    Phase ``p`` lasts ``green_s[p] + yellow_s + all_red_s`` [s]; a connector listed in phase ``p`` is GREEN during
    its green time, YELLOW during its yellow time unless it is also green in the next phase (then it stays GREEN
    through the change), and RED otherwise. Time ``t`` [s] of the scenario maps to cycle time ``t + offset_s``.

    Attributes:
        lane_ids: controlled lane-connector ids.
        phases: for each controlled connector, the phase indices in which it is green.
        green_s: green duration of each phase [s].
        yellow_s: yellow duration [s].
        all_red_s: all-red clearance after each yellow [s].
        offset_s: cycle time at scenario time 0 [s].
    """

    lane_ids: Tuple[str, ...] = ()
    phases: Tuple[Tuple[int, ...], ...] = ()
    green_s: Tuple[float, ...] = ()
    yellow_s: float = 3.0
    all_red_s: float = 1.0
    offset_s: float = 0.0

    def __post_init__(self) -> None:
        if len(self.lane_ids) != len(self.phases):
            raise ValueError(
                f"SignalPlan.phases: expected one entry per lane id ({len(self.lane_ids)}), got {len(self.phases)}"
            )
        count = len(self.green_s)
        for lane_id, lane_phases in zip(self.lane_ids, self.phases):
            if any(p < 0 or p >= count for p in lane_phases):
                raise ValueError(
                    f"SignalPlan.phases[{lane_id!r}]: expected phase indices in [0, {count}), got {lane_phases}"
                )
        if any(g <= 0 for g in self.green_s) or self.yellow_s < 0 or self.all_red_s < 0:
            raise ValueError(
                f"SignalPlan: expected positive green and non-negative yellow/all-red times, got green={self.green_s}, "
                f"yellow={self.yellow_s}, all_red={self.all_red_s}"
            )

    @property
    def cycle_s(self) -> float:
        """Cycle length [s] (0 without phases)."""
        return float(sum(self.green_s) + len(self.green_s) * (self.yellow_s + self.all_red_s))

    def status_array(self, times_s: np.ndarray) -> np.ndarray:
        """Light states ``[T, n]`` (int :class:`TrafficLightStatus` values) of the controlled connectors."""
        times = np.asarray(times_s, dtype=np.float64).reshape(-1)
        out = np.full((times.shape[0], len(self.lane_ids)), int(TrafficLightStatus.RED), dtype=np.int64)
        if not self.green_s:
            out[:] = int(TrafficLightStatus.UNKNOWN)
            return out
        cycle = self.cycle_s
        local = np.mod(times + self.offset_s, cycle)
        starts = np.concatenate([[0.0], np.cumsum([g + self.yellow_s + self.all_red_s for g in self.green_s])])
        phase = np.clip(np.searchsorted(starts, local, side="right") - 1, 0, len(self.green_s) - 1)
        into = local - starts[phase]
        green_time = np.asarray(self.green_s)[phase]
        count = len(self.green_s)
        for column, lane_phases in enumerate(self.phases):
            member = np.isin(phase, lane_phases)
            member_next = np.isin((phase + 1) % count, lane_phases)
            green = member & ((into < green_time) | member_next)
            yellow = member & ~member_next & (into >= green_time) & (into < green_time + self.yellow_s)
            out[green, column] = int(TrafficLightStatus.GREEN)
            out[yellow, column] = int(TrafficLightStatus.YELLOW)
        return out

    def green_start(self, lane_id: str) -> float:
        """Cycle time [s] at which the green of ``lane_id`` begins (after a phase without it)."""
        column = self.lane_ids.index(lane_id)
        lane_phases = self.phases[column]
        starts = np.concatenate([[0.0], np.cumsum([g + self.yellow_s + self.all_red_s for g in self.green_s])])
        count = len(self.green_s)
        for phase in range(count):
            if phase in lane_phases and (phase - 1) % count not in lane_phases:
                return float(starts[phase])
        return 0.0

    def with_green_at(self, lane_id: str, time_s: float) -> SignalPlan:
        """This plan shifted so that the green of ``lane_id`` begins at scenario time ``time_s`` [s]."""
        offset = float(np.mod(self.green_start(lane_id) - time_s, self.cycle_s))
        return replace(self, offset_s=offset)

    def status_at(self, time_s: float) -> Dict[str, TrafficLightStatus]:
        """Light state of every controlled connector at scenario time ``time_s`` [s]."""
        row = self.status_array(np.array([time_s]))[0]
        return {lane_id: TrafficLightStatus(int(value)) for lane_id, value in zip(self.lane_ids, row)}
