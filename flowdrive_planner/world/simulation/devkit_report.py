"""The results of a devkit ``run_simulation`` folder in our results format (``flowdrive report``).

A devkit simulation folder ``RUN_DIR`` holds (``docs/nuplan.md``):

- ``metrics/<metric>.parquet``: one file per metric, one row per (scenario, planner) with ``scenario_name``,
  ``scenario_type``, ``log_name``, ``planner_name`` and ``metric_score`` (None for statistics-only metrics);
- ``aggregator_metric/*.parquet``: the weighted-average aggregator's table, rows per scenario, per type and
  ``final_score`` (column ``scenario``), the CLS in the last column ``score``;
- ``runner_report.parquet``: one row per simulation (``succeeded``, ``error_message``) with the planner report's
  per-simulation ``<field>_mean / _median / _std`` [s] (``compute_trajectory_runtimes`` of every devkit planner,
  and the :class:`~flowdrive_planner.nuplan.simulation.planner.FlowDrivePlannerReport` fields of ours).

:func:`read_devkit_run` recomputes each scenario's score from the metric files the way the devkit's
``WeightedAverageMetricAggregator`` does (the weighted average of every metric with a score, the CLS weights of
:data:`DEVKIT_WEIGHTS`, default weight 1, times the product of :data:`DEVKIT_MULTIPLIERS`), so the per-type table
and the final score (the mean over scenarios) are ours, and reads the aggregator's final score beside it. Only
pandas and pyarrow are needed (the ``nuplan`` extra), not the devkit; both are imported when a run is read.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from flowdrive_planner.world.simulation.score import METRIC_NAMES, MULTIPLIERS, WEIGHTS, type_rows

__all__ = [
    "DEVKIT_METRIC_NAMES",
    "DEVKIT_MULTIPLIERS",
    "DEVKIT_WEIGHTS",
    "DevkitRun",
    "DevkitScenario",
    "aggregator_score",
    "devkit_results_payload",
    "devkit_timing_table",
    "read_devkit_run",
]

logger = logging.getLogger(__name__)

DEVKIT_METRIC_NAMES: Dict[str, str] = {
    "no_ego_at_fault_collisions": "no_at_fault_collisions",
    "drivable_area_compliance": "drivable_area_compliance",
    "driving_direction_compliance": "driving_direction_compliance",
    "ego_is_making_progress": "making_progress",
    "ego_progress_along_expert_route": "progress",
    "time_to_collision_within_bound": "time_to_collision",
    "speed_limit_compliance": "speed_limit_compliance",
    "ego_is_comfortable": "comfort",
}
"""The devkit's closed-loop metric (file) names -> our :data:`~flowdrive_planner.world.simulation.score.METRIC_NAMES`
(the CLS ones)."""
_OURS_TO_DEVKIT = {ours: devkit for devkit, ours in DEVKIT_METRIC_NAMES.items()}
DEVKIT_MULTIPLIERS: Tuple[str, ...] = tuple(_OURS_TO_DEVKIT[name] for name in MULTIPLIERS)
"""The aggregator's ``multiple_metrics`` of the closed-loop challenges."""
DEVKIT_WEIGHTS: Dict[str, float] = {_OURS_TO_DEVKIT[name]: weight for name, weight in WEIGHTS.items()}
"""The aggregator's ``metric_weights`` of the closed-loop challenges (any other metric with a score weighs 1)."""

_AGGREGATE_ROWS = ("final_score",)
_TIMING_PREFIX = "compute_trajectory_runtimes"


@dataclass(frozen=True)
class DevkitScenario:
    """One simulated scenario of a devkit run.

    Attributes:
        token: the devkit's ``scenario_name`` (the scenario token).
        scenario_type, log_name, planner: as the metric files name them.
        devkit_metrics: every metric file's ``metric_score`` of this scenario (None: a statistics-only metric).
        metrics: the eight closed-loop metrics under our names (:data:`DEVKIT_METRIC_NAMES`).
        score: the aggregator's scenario score recomputed from ``devkit_metrics``.
        timing: the runner report's per-simulation planner statistics of this scenario, ``<field>_<stat>`` [ms]
            (``compute_trajectory_runtimes_median`` ...; ``fallback_flags_mean`` is a fraction, not ms); None when
            the run has no runner report row for it.
    """

    token: str
    scenario_type: str
    log_name: str
    planner: str
    devkit_metrics: Dict[str, Optional[float]]
    metrics: Dict[str, float]
    score: float
    timing: Optional[Dict[str, float]] = None


@dataclass(frozen=True)
class DevkitRun:
    """A devkit simulation folder read by :func:`read_devkit_run`.

    Attributes:
        run_dir: the folder.
        planner: the planner reported on.
        scenarios: its scenarios in metric-file order.
        aggregator_file: the aggregator parquet read (newest name in ``aggregator_metric/``), or None.
        aggregator_final_score: its ``final_score`` row's score for ``planner``, or None without an aggregator file.
        failed: ``(scenario name, first line of the error)`` of every runner report row that did not succeed.
        simulations: the runner report's rows for ``planner`` (0 without a runner report).
    """

    run_dir: Path
    planner: str
    scenarios: Tuple[DevkitScenario, ...]
    aggregator_file: Optional[Path]
    aggregator_final_score: Optional[float]
    failed: Tuple[Tuple[str, str], ...]
    simulations: int

    @property
    def final_score(self) -> float:
        """The mean scenario score (the aggregator's ``final_score``: per-type means weighted by their counts)."""
        return float(np.mean([item.score for item in self.scenarios]))

    @property
    def types(self) -> Dict[str, Dict[str, float]]:
        """The per-type table (plus "all") of :func:`~flowdrive_planner.world.simulation.score.type_rows`."""
        return type_rows([(item.scenario_type, item.score, item.metrics) for item in self.scenarios])


def _pandas() -> Any:
    """pandas with pyarrow, or an ImportError that names the ``nuplan`` extra."""
    try:
        import pandas
        import pyarrow  # noqa: F401  (pandas' parquet engine)
    except ImportError as error:
        raise ImportError(
            f"reading devkit results needs pandas and pyarrow ({error}); install them with "
            "pip install 'flowdrive-planner[nuplan]' or pip install pandas pyarrow"
        ) from error
    return pandas


def _optional_float(value: Any) -> Optional[float]:
    """A metric score as float, None for None / NaN."""
    if value is None:
        return None
    number = float(value)
    return None if np.isnan(number) else number


def aggregator_score(devkit_metrics: Mapping[str, Optional[float]]) -> float:
    """The devkit weighted-average aggregator's scenario score of ``devkit_metrics`` (metric name -> score), in its
    order of operations (metric names sorted): ``prod(multipliers) * sum(w m) / sum(w)`` over the metrics with a
    score; 0 when no weighted metric has one."""
    total, weights, factor = 0.0, 0.0, 1.0
    for name in sorted(devkit_metrics):
        value = devkit_metrics[name]
        if value is None:
            continue
        if name in DEVKIT_MULTIPLIERS:
            factor *= value
        else:
            weight = DEVKIT_WEIGHTS.get(name, 1.0)
            weights += weight
            total += weight * value
    return factor * (total / weights if weights else 0.0)


def _read_metrics(pandas: Any, folder: Path) -> Tuple[Dict[Tuple[str, str], Dict[str, Any]], List[str]]:
    """(planner, scenario) -> {"type", "log", "metrics": {metric: score}} from ``folder/*.parquet``, and the
    planners in order of appearance."""
    files = sorted(folder.glob("*.parquet"))
    if not files:
        raise ValueError(f"{folder}: no metric parquet files (is this a devkit run_simulation output folder?)")
    rows: Dict[Tuple[str, str], Dict[str, Any]] = {}
    planners: List[str] = []
    for path in files:
        frame = pandas.read_parquet(path, columns=None)
        needed = ("scenario_name", "scenario_type", "planner_name", "log_name", "metric_score")
        missing = [c for c in needed if c not in frame]
        if missing:
            raise ValueError(f"{path}: not a devkit metric file (no column {', '.join(missing)})")
        named = len(frame) and "metric_statistics_name" in frame  # the devkit's rule: the first row, else the file
        metric = str(frame["metric_statistics_name"].iloc[0]) if named else path.stem
        for record in frame[list(needed)].itertuples(index=False):
            key = (str(record.planner_name), str(record.scenario_name))
            if key[0] not in planners:
                planners.append(key[0])
            entry = rows.setdefault(
                key, {"type": str(record.scenario_type), "log": str(record.log_name), "metrics": {}}
            )
            entry["metrics"][metric] = _optional_float(record.metric_score)
    return rows, planners


def _read_aggregator(pandas: Any, folder: Path, planner: str) -> Tuple[Optional[Path], Optional[float]]:
    """The newest aggregator parquet in ``folder`` and its ``final_score`` for ``planner`` (None, None without)."""
    files = sorted(folder.glob("*.parquet")) if folder.is_dir() else []
    if not files:
        return None, None
    path = files[-1]
    frame = pandas.read_parquet(path)
    if "scenario" not in frame or "score" not in frame:
        raise ValueError(f"{path}: not a devkit aggregator file (no 'scenario' and 'score' columns)")
    rows = frame[(frame["scenario"].isin(_AGGREGATE_ROWS)) & (frame["planner_name"] == planner)]
    if len(rows) != 1:
        raise ValueError(f"{path}: expected one final_score row of planner {planner}, found {len(rows)}")
    return path, _optional_float(rows["score"].iloc[0])


def _read_runner_report(
    pandas: Any, path: Path, planner: str
) -> Tuple[Dict[str, Dict[str, float]], Tuple[Tuple[str, str], ...], int]:
    """scenario -> timing statistics [ms] (fractions for ``fallback_flags``), the failed simulations and the row
    count of ``planner`` in the runner report ``path`` (empty without the file)."""
    if not path.is_file():
        return {}, (), 0
    frame = pandas.read_parquet(path)
    if "planner_name" in frame:
        frame = frame[frame["planner_name"] == planner]
    stats = [c for c in frame.columns if c.endswith(("_mean", "_median", "_std")) and c != "duration"]
    timings: Dict[str, Dict[str, float]] = {}
    failed: List[Tuple[str, str]] = []
    for _, row in frame.iterrows():
        name = str(row["scenario_name"])
        if "succeeded" in frame and not bool(row["succeeded"]):
            message = str(row.get("error_message") or "").strip().splitlines()
            failed.append((name, message[-1] if message else "failed"))
        values: Dict[str, float] = {}
        for column in stats:
            value = _optional_float(row[column])
            if value is not None:
                values[column] = value if column.startswith("fallback_flags") else value * 1e3
        if values:
            timings[name] = values
    return timings, tuple(failed), len(frame)


def read_devkit_run(run_dir: Path, planner: Optional[str] = None) -> DevkitRun:
    """Read the devkit simulation folder ``run_dir`` (its ``metrics/``, ``aggregator_metric/`` and
    ``runner_report.parquet``) for ``planner`` (default: the only planner of the run).

    Raises:
        ImportError: pandas or pyarrow missing (the message names the ``nuplan`` extra).
        ValueError: no ``metrics/`` folder or metric files, files without the devkit's columns, several planners and
            none chosen (or an unknown one), a scenario without one of the eight closed-loop metrics.
    """
    pandas = _pandas()
    run_dir = Path(run_dir)
    if not (run_dir / "metrics").is_dir():
        raise ValueError(
            f"{run_dir}: no metrics/ folder (not a devkit run_simulation output folder, or run_metric=false)"
        )
    rows, planners = _read_metrics(pandas, run_dir / "metrics")
    if planner is None:
        if len(planners) != 1:
            raise ValueError(f"{run_dir} holds planners {', '.join(planners)}: choose one (--planner)")
        planner = planners[0]
    elif planner not in planners:
        raise ValueError(f"{run_dir}: no planner {planner!r} (the run has {', '.join(planners)})")
    timings, failed, simulations = _read_runner_report(pandas, run_dir / "runner_report.parquet", planner)
    scenarios: List[DevkitScenario] = []
    for (name, token), entry in rows.items():
        if name != planner:
            continue
        devkit_metrics: Dict[str, Optional[float]] = entry["metrics"]
        absent = [m for m in DEVKIT_METRIC_NAMES if devkit_metrics.get(m) is None]
        if absent:
            raise ValueError(
                f"{run_dir}: scenario {token} has no score for {', '.join(absent)} (not a closed-loop run?)"
            )
        metrics = {ours: float(devkit_metrics[devkit]) for devkit, ours in DEVKIT_METRIC_NAMES.items()}  # type: ignore[arg-type]
        scenarios.append(
            DevkitScenario(
                token=token,
                scenario_type=entry["type"],
                log_name=entry["log"],
                planner=planner,
                devkit_metrics=dict(devkit_metrics),
                metrics={name: metrics[name] for name in METRIC_NAMES},
                score=aggregator_score(devkit_metrics),
                timing=timings.get(token),
            )
        )
    aggregator_file, aggregator_final = _read_aggregator(pandas, run_dir / "aggregator_metric", planner)
    run = DevkitRun(run_dir, planner, tuple(scenarios), aggregator_file, aggregator_final, failed, simulations)
    if aggregator_final is not None and abs(run.final_score - aggregator_final) > 1e-9:
        logger.warning(
            "%s: the final score recomputed from metrics/ (%.6f) differs from the aggregator's (%.6f): the aggregator "
            "used other weights or files",
            run_dir,
            run.final_score,
            aggregator_final,
        )
    return run


def devkit_results_payload(run: DevkitRun) -> Dict[str, object]:
    """``run`` as a results JSON of ``flowdrive simulate --output`` (meta, types, scenarios with token,
    scenario_type, planner, score, metrics, ``devkit_timing``), which ``flowdrive compare / merge / plot`` read."""
    challenge = run.run_dir.parent.name
    meta: Dict[str, object] = {
        "source": "devkit",
        "run_dir": str(run.run_dir),
        "planner": run.planner,
        "challenge": challenge,
        "scenarios": len(run.scenarios),
        "final_score": run.final_score,
        "aggregator_final_score": run.aggregator_final_score,
        "aggregator_file": None if run.aggregator_file is None else run.aggregator_file.name,
        "failed_simulations": [list(item) for item in run.failed],
    }
    if challenge.startswith("closed_loop_"):
        meta["reactive"] = challenge == "closed_loop_reactive_agents"
    scenarios = [
        {
            "token": item.token,
            "scenario_type": item.scenario_type,
            "log_name": item.log_name,
            "planner": item.planner,
            "score": item.score,
            "metrics": item.metrics,
            "devkit_metrics": item.devkit_metrics,
            "devkit_timing": item.timing,
        }
        for item in run.scenarios
    ]
    return {"meta": meta, "types": run.types, "scenarios": scenarios}


def _median_of(timings: Sequence[Mapping[str, float]], column: str) -> str:
    """The median over ``timings`` of ``column`` ("–" unless every one has it)."""
    if not timings or any(column not in item for item in timings):
        return "–"
    return f"{float(np.median([item[column] for item in timings])):.1f}"


def devkit_timing_table(run: DevkitRun) -> str:
    """Markdown: per scenario type (and "all"), the scenarios with a runner report row and the median over them of
    each simulation's median and mean planner step [ms] (``compute_trajectory_runtimes``), of FlowDrive's scene
    conversion and planning medians where the run has them, and the fallback fraction. The devkit stores only the
    mean / median / std of each simulation, so no per-step 95th percentile exists."""
    timed = [item.timing for item in run.scenarios if item.timing is not None]
    if not timed:
        return f"none of the {len(run.scenarios)} scenarios has a runner report row with planner times"
    groups: Dict[str, List[Mapping[str, float]]] = {}
    for item in run.scenarios:
        if item.timing is not None:
            groups.setdefault(item.scenario_type, []).append(item.timing)
    columns = (
        f"{_TIMING_PREFIX}_median",
        f"{_TIMING_PREFIX}_mean",
        "scene_conversion_runtimes_median",
        "planning_runtimes_median",
    )
    lines = [
        "| type | n | step ms median | step ms mean | conversion ms median | planning ms median | fallback fraction |",
        "|---" * 7 + "|",
    ]
    rows: List[Tuple[str, Sequence[Mapping[str, float]]]] = [*sorted(groups.items()), ("all", timed)]
    for name, items in rows:
        values = " | ".join(_median_of(items, column) for column in columns)
        fallback = "–"
        if all("fallback_flags_mean" in item for item in items):
            fallback = f"{float(np.mean([item['fallback_flags_mean'] for item in items])):.3f}"
        lines.append(f"| {name} | {len(items)} | {values} | {fallback} |")
    return "\n".join(lines)
