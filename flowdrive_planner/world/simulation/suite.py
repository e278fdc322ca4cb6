"""Evaluation suites (``config/suite/*.yaml``) and the parallel suite runner with per-scenario and per-type
tables.

A suite lists scenario types, a seed offset and optionally a map style (``map_style:``, default ``standard``;
:mod:`~flowdrive_planner.world.synthetic.map_styles`); case ``k`` of type ``i`` is the scenario of seed
``seed_offset + 1000 * i + k`` generated with that type in that style. Cases run on ``workers`` processes of a
local process pool or of Ray (``backend``, :mod:`flowdrive_planner.world.parallel`); results come back in case
order, so tables depend on neither the backend nor the number of workers.
"""

from __future__ import annotations

import json
import logging
from contextlib import closing
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from omegaconf import OmegaConf
from tqdm import tqdm

from flowdrive_planner.atomic_files import atomic_write_bytes
from flowdrive_planner.config_files import config_file, config_roots
from flowdrive_planner.cpu_runtime import DEFAULT_THREADS
from flowdrive_planner.validation import check_int
from flowdrive_planner.world.parallel import map_tasks
from flowdrive_planner.world.simulation.baselines import make_planner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario
from flowdrive_planner.world.simulation.record import record_from_result, record_path, write_record
from flowdrive_planner.world.simulation.score import METRIC_NAMES, ScenarioScore, score_simulation, type_table
from flowdrive_planner.world.synthetic.map_styles import DEFAULT_MAP_STYLE, resolve_map_style
from flowdrive_planner.world.synthetic.scenarios import SCENARIO_TYPES, generate_scenario

__all__ = [
    "QUICK_TYPES",
    "CaseTask",
    "SuiteCase",
    "cases_map_style",
    "format_tables",
    "format_type_rows",
    "load_suite",
    "lowest_suite_seed",
    "results_payload",
    "run_case",
    "run_suite",
    "suite_names",
    "suite_path",
    "write_results",
]

LOGGER = logging.getLogger(__name__)
TYPE_SEED_STRIDE = 1000
# ``flowdrive simulate --quick``: the first scenario of each of these types (a first look in a few minutes; the
# rarer manoeuvres of the long tail and one ordinary car-following case).
QUICK_TYPES: Tuple[str, ...] = (
    "following_lane_with_lead",
    "changing_lane",
    "starting_left_turn",
    "waiting_for_pedestrian_to_cross",
    "nudging_around_parked_vehicle",
)


@dataclass(frozen=True)
class SuiteCase:
    """One scenario of a suite: its seed, type and map style (a registered style name)."""

    seed: int
    scenario_type: str
    map_style: str = DEFAULT_MAP_STYLE


def suite_path(name: str) -> Path:
    """The YAML of suite ``name`` ("synthetic-val" -> ``suite/synthetic_val.yaml`` in the config package)."""
    return config_file("suite", name)


def suite_names() -> List[str]:
    """The names of every suite shipped in the config package (``suite/*.yaml``), sorted."""
    names = {path.stem.replace("_", "-") for root in config_roots() for path in (root / "suite").glob("*.yaml")}
    return sorted(names)


def lowest_suite_seed() -> int:
    """The first seed of any suite (the smallest ``seed_offset``): training scenarios use seeds below it."""
    names = suite_names()
    if not names:
        raise ValueError("lowest_suite_seed: no suite YAML found in the config package")
    return min(int(OmegaConf.load(suite_path(name)).seed_offset) for name in names)


def load_suite(
    name: str,
    per_type: Optional[int] = None,
    only_types: Optional[Sequence[str]] = None,
) -> Tuple[List[SuiteCase], bool]:
    """The cases of suite ``name`` (in its map style) and its reactive flag; optionally only the first
    ``per_type`` cases of each type (``per_type >= 1``) and only the types in ``only_types`` (seeds unchanged).

    Raises:
        ValueError: an unknown scenario type or map style, or ``per_type`` below 1.
    """
    if per_type is not None:
        check_int("load_suite.per_type", per_type, minimum=1)
    config = OmegaConf.load(suite_path(name))
    types = list(config.types)
    unknown = [t for t in types if t not in SCENARIO_TYPES]
    unknown += [t for t in (only_types or ()) if t not in types]
    if unknown:
        raise ValueError(f"load_suite({name!r}).types: unknown scenario types {unknown}")
    count = int(config.scenarios_per_type) if per_type is None else min(int(per_type), int(config.scenarios_per_type))
    offset = int(config.seed_offset)
    style = str(OmegaConf.select(config, "map_style", default=DEFAULT_MAP_STYLE))
    try:
        resolve_map_style(style)
    except ValueError as error:
        raise ValueError(f"load_suite({name!r}).{error}") from None
    cases = [
        SuiteCase(offset + TYPE_SEED_STRIDE * i + k, t, style)
        for i, t in enumerate(types)
        for k in range(count)
        if only_types is None or t in only_types
    ]
    return cases, bool(OmegaConf.select(config, "simulation.reactive", default=False))


def cases_map_style(cases: Sequence[SuiteCase]) -> str:
    """The map style of ``cases`` for a results' meta: the one name they share (a suite has one style), or the
    sorted names joined by ``","`` when they mix styles; ``standard`` for no case."""
    names = sorted({case.map_style for case in cases})
    return ",".join(names) if names else DEFAULT_MAP_STYLE


CaseTask = Union[Tuple[SuiteCase, str, bool, Mapping[str, str]], Tuple[SuiteCase, str, bool, Mapping[str, str], str]]
"""``(case, planner, reactive, options[, record directory])``: one task of :func:`run_case`."""


def run_case(task: CaseTask) -> ScenarioScore:
    """Generate, simulate and score one case (a picklable top-level function for the workers); with a record
    directory (the task's fifth item) the worker also writes the run's record there
    (:func:`~flowdrive_planner.world.simulation.record.write_record`, ``DIR/<token>.npz``)."""
    case, planner_name, reactive, options = task[:4]
    record_dir = task[4] if len(task) > 4 else None
    scenario = generate_scenario(case.seed, case.scenario_type, case.map_style)
    planner = make_planner(planner_name, scenario, options)
    result = run_scenario(scenario, planner, SimulationConfig(reactive=reactive, record_plans=record_dir is not None))
    score = score_simulation(result, scenario)
    if record_dir is not None:
        record = record_from_result(result, scenario, score.infractions, score.score)
        write_record(record_path(record_dir, scenario.token), record)
    return score


def run_suite(
    cases: Sequence[SuiteCase],
    planner: str,
    reactive: bool = False,
    workers: int = 1,
    progress: bool = True,
    options: Optional[Mapping[str, str]] = None,
    threads: Optional[int] = DEFAULT_THREADS,
    backend: str = "pool",
    ray_address: Optional[str] = None,
    record_dir: Optional[Union[str, Path]] = None,
    done: Optional[Mapping[SuiteCase, ScenarioScore]] = None,
    on_result: Optional[Callable[[SuiteCase, ScenarioScore], None]] = None,
) -> List[ScenarioScore]:
    """Scores of ``planner`` (with its ``options``) on ``cases`` (in case order), with ``workers`` processes of
    ``threads`` torch threads each (None: torch's default, every core in every process).

    ``backend`` is ``"pool"`` (a local process pool; with ``workers == 1`` the cases run in this process, which is
    configured the same way) or ``"ray"`` (Ray tasks, on the cluster at ``ray_address`` or a local Ray;
    :func:`~flowdrive_planner.world.parallel.map_tasks`). With ``record_dir`` every worker writes the record of
    its scenarios there (``record_dir/<token>.npz``, :mod:`~flowdrive_planner.world.simulation.record`). The
    per-scenario results depend on the thread count (a
    matmul's summation order), not on ``workers`` or ``backend``. Cases in ``done`` are not run again: their
    scores are taken from it (a resumed run, :mod:`~flowdrive_planner.world.simulation.journal`);
    ``on_result(case, score)`` is called for every case run here, as soon as its score arrives.

    Raises:
        ValueError: ``workers`` below 1 or an unknown ``backend``.
        ImportError: ``backend="ray"`` without Ray installed.
    """
    finished = dict(done or {})
    todo = [case for case in cases if case not in finished]
    tasks: List[CaseTask] = [(case, planner, reactive, dict(options or {})) for case in todo]
    if record_dir is not None:
        tasks = [(case, planner, reactive, dict(options or {}), str(record_dir)) for case in todo]
    if not todo:  # a resumed run whose scenarios all finished: no workers to start
        return [finished[case] for case in cases]
    skipped = len(cases) - len(todo)
    with closing(map_tasks(run_case, tasks, workers, backend, threads, ray_address)) as results:
        bar = tqdm(results, total=len(cases), initial=skipped, unit="scenario", disable=not progress, desc=planner)
        for case, score in zip(todo, bar):
            finished[case] = score
            if on_result is not None:
                on_result(case, score)
    return [finished[case] for case in cases]


_SHORT = dict(zip(METRIC_NAMES, ("NC", "DAC", "DDC", "EMP", "EP", "TTC", "SL", "C")))


def format_type_rows(table: Mapping[str, Mapping[str, float]]) -> str:
    """The Markdown per-type table of :func:`~flowdrive_planner.world.simulation.score.type_table` rows."""
    short = [_SHORT[m] for m in METRIC_NAMES]
    lines = ["| type | n | score | " + " | ".join(short) + " |", "|---" * (len(short) + 3) + "|"]
    for name, row in table.items():
        values = " | ".join(f"{row[m]:.3f}" for m in METRIC_NAMES)
        lines.append(f"| {name} | {int(row['count'])} | {row['score']:.4f} | {values} |")
    return "\n".join(lines)


def format_tables(scores: Sequence[ScenarioScore], per_scenario: bool = False) -> str:
    """Markdown tables: per scenario type (and "all"), optionally every scenario."""
    lines = [format_type_rows(type_table(scores))]
    if per_scenario:
        short = [_SHORT[m] for m in METRIC_NAMES]
        lines += ["", "| token | type | score | " + " | ".join(short) + " |", "|---" * (len(short) + 3) + "|"]
        for item in scores:
            values = " | ".join(f"{item.metrics[m]:.2f}" for m in METRIC_NAMES)
            lines.append(f"| {item.token} | {item.scenario_type} | {item.score:.4f} | {values} |")
    return "\n".join(lines)


def results_payload(scores: Sequence[ScenarioScore], meta: Dict[str, object]) -> Dict[str, object]:
    """The results as written to JSON: the settings, the per-type table and every scenario's fields (metrics,
    events, failure, infractions, planner_timing)."""
    return {"meta": meta, "types": type_table(scores), "scenarios": [asdict(item) for item in scores]}


def write_results(path: Path, scores: Sequence[ScenarioScore], meta: Dict[str, object]) -> None:
    """JSON (:func:`results_payload`) with the settings, the per-type table and every scenario's fields; written
    atomically (no torn file after a full disk or a kill)."""
    atomic_write_bytes(path, (json.dumps(results_payload(scores, meta), indent=2, sort_keys=True) + "\n").encode())
