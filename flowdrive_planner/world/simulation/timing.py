"""The planner's step time in closed loop: per scenario the median, 95th percentile, mean and maximum wall time of
its calls and their process CPU time (:class:`PlannerTiming`, ``planner_timing`` in the results JSON), and the
per-type table of a results file.

The table is a pure function of the parsed JSON, like the failure table, so an existing file prints the same table
as the run that wrote it; files written before the timings were recorded print a line saying so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Sequence

import numpy as np

from flowdrive_planner.validation import check_array
from flowdrive_planner.world.synthetic.scenario import STEP_S

__all__ = ["PlannerTiming", "planner_timing", "timing_table"]


@dataclass(frozen=True)
class PlannerTiming:
    """The planner calls of one simulated scenario.

    Attributes:
        steps: the number of calls (one per simulated step of ``STEP_S``).
        median_ms / p95_ms / mean_ms / max_ms: of the calls' wall times [ms] (p95: numpy's linear percentile).
        cpu_s: process CPU time of all calls together [s] (every thread of the process); None when not measured.
    """

    steps: int
    median_ms: float
    p95_ms: float
    mean_ms: float
    max_ms: float
    cpu_s: Optional[float] = None


def planner_timing(planner_time_s: np.ndarray, planner_cpu_time_s: Optional[np.ndarray] = None) -> PlannerTiming:
    """The statistics of ``planner_time_s`` ``[S]`` (wall seconds per call, ``S >= 1``) and the sum of
    ``planner_cpu_time_s`` ``[S]`` (CPU seconds per call, optional)."""
    wall_ms = check_array("planner_timing.planner_time_s", planner_time_s, (None,)) * 1e3
    if wall_ms.size == 0:
        raise ValueError("planner_timing.planner_time_s: expected at least one planner call, got none")
    cpu_s = None
    if planner_cpu_time_s is not None:
        cpu_s = float(np.sum(check_array("planner_timing.planner_cpu_time_s", planner_cpu_time_s, wall_ms.shape)))
    return PlannerTiming(
        steps=int(wall_ms.size),
        median_ms=float(np.median(wall_ms)),
        p95_ms=float(np.percentile(wall_ms, 95.0)),
        mean_ms=float(np.mean(wall_ms)),
        max_ms=float(np.max(wall_ms)),
        cpu_s=cpu_s,
    )


def _cpu_per_simulated_s(timings: Sequence[Mapping[str, Any]]) -> str:
    """Planner CPU seconds per simulated second over ``timings`` ("–" unless every one has ``cpu_s``)."""
    if any(item.get("cpu_s") is None for item in timings):
        return "–"
    simulated = sum(int(item["steps"]) for item in timings) * STEP_S
    return f"{sum(float(item['cpu_s']) for item in timings) / simulated:.3f}"


def timing_table(results: Mapping[str, Any]) -> str:
    """Markdown: per scenario type (and "all") of a parsed results JSON, the scenarios with timings, the median over
    them of each scenario's median and of its 95th-percentile step time [ms], and the planner's CPU seconds per
    simulated second. Scenarios without ``planner_timing`` (older files) are left out and counted."""
    scenarios = results.get("scenarios") if isinstance(results, Mapping) else None
    if not isinstance(scenarios, list):
        raise ValueError("not a results file of flowdrive simulate --output: no 'scenarios' list")
    timed = [item for item in scenarios if item.get("planner_timing") is not None]
    if not timed:
        return f"none of the {len(scenarios)} scenarios has planner timings (the file was written before they were)"
    groups: Dict[str, List[Mapping[str, Any]]] = {}
    for item in timed:
        groups.setdefault(str(item["scenario_type"]), []).append(item["planner_timing"])
    lines = ["| type | n | step ms median | step ms p95 | planner CPU s / simulated s |", "|---" * 5 + "|"]
    for name, items in [*sorted(groups.items()), ("all", [item["planner_timing"] for item in timed])]:
        median = float(np.median([float(t["median_ms"]) for t in items]))
        p95 = float(np.median([float(t["p95_ms"]) for t in items]))
        lines.append(f"| {name} | {len(items)} | {median:.1f} | {p95:.1f} | {_cpu_per_simulated_s(items)} |")
    if len(timed) < len(scenarios):
        lines += ["", f"({len(scenarios) - len(timed)} scenarios without planner timings left out)"]
    return "\n".join(lines)
