"""Evaluation suites (``config/suite/*.yaml``) and the parallel suite runner with per-scenario and per-type
tables.

A suite lists scenario types and a seed offset; case ``k`` of type ``i`` is the scenario of seed
``seed_offset + 1000 * i + k`` generated with that type. Cases run in a process pool (``workers``); results come
back in case order, so tables do not depend on the number of workers.
"""

from __future__ import annotations

import importlib.util
import json
import logging
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Dict, Iterator, List, Mapping, Optional, Sequence, Tuple

from omegaconf import OmegaConf
from tqdm import tqdm

from flowdrive_planner.cpu_runtime import DEFAULT_THREADS, configure_process
from flowdrive_planner.world.simulation.baselines import make_planner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario
from flowdrive_planner.world.simulation.score import METRIC_NAMES, ScenarioScore, score_simulation, type_table
from flowdrive_planner.world.synthetic.scenarios import SCENARIO_TYPES, generate_scenario

__all__ = [
    "SuiteCase",
    "format_tables",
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


@dataclass(frozen=True)
class SuiteCase:
    """One scenario of a suite: its seed and type."""

    seed: int
    scenario_type: str


def _config_roots() -> List[Path]:
    """The config package's folders, then the repository's ``config/`` (a source checkout)."""
    spec = importlib.util.find_spec("flowdrive_planner.config")
    roots = [Path(p) for p in (spec.submodule_search_locations or [])] if spec is not None else []
    roots.append(Path(__file__).resolve().parents[2] / "config")
    return roots


def suite_path(name: str) -> Path:
    """The YAML of suite ``name`` ("synthetic-val" -> ``suite/synthetic_val.yaml`` in the config package)."""
    file_name = name.replace("-", "_") + ".yaml"
    roots = _config_roots()
    for root in roots:
        candidate = root / "suite" / file_name
        if candidate.is_file():
            return candidate
    raise ValueError(f"suite_path: no suite named {name!r} (looked for suite/{file_name} in {[str(r) for r in roots]})")


def suite_names() -> List[str]:
    """The names of every suite shipped in the config package (``suite/*.yaml``), sorted."""
    names = {path.stem.replace("_", "-") for root in _config_roots() for path in (root / "suite").glob("*.yaml")}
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
    """The cases of suite ``name`` and its reactive flag; optionally only the first ``per_type`` cases of each
    type and only the types in ``only_types`` (seeds unchanged)."""
    config = OmegaConf.load(suite_path(name))
    types = list(config.types)
    unknown = [t for t in types if t not in SCENARIO_TYPES]
    unknown += [t for t in (only_types or ()) if t not in types]
    if unknown:
        raise ValueError(f"load_suite({name!r}).types: unknown scenario types {unknown}")
    count = int(config.scenarios_per_type) if per_type is None else min(int(per_type), int(config.scenarios_per_type))
    offset = int(config.seed_offset)
    cases = [
        SuiteCase(offset + TYPE_SEED_STRIDE * i + k, t)
        for i, t in enumerate(types)
        for k in range(count)
        if only_types is None or t in only_types
    ]
    return cases, bool(OmegaConf.select(config, "simulation.reactive", default=False))


def run_case(task: Tuple[SuiteCase, str, bool, Mapping[str, str]]) -> ScenarioScore:
    """Generate, simulate and score one case (a picklable top-level function for the pool)."""
    case, planner_name, reactive, options = task
    scenario = generate_scenario(case.seed, case.scenario_type)
    planner = make_planner(planner_name, scenario, options)
    result = run_scenario(scenario, planner, SimulationConfig(reactive=reactive))
    return score_simulation(result, scenario)


def _init_worker(threads: Optional[int]) -> None:
    """Pool initializer: this worker's torch threads and allocator (:func:`configure_process`)."""
    configure_process(threads)


def run_suite(
    cases: Sequence[SuiteCase],
    planner: str,
    reactive: bool = False,
    workers: int = 1,
    progress: bool = True,
    options: Optional[Mapping[str, str]] = None,
    threads: Optional[int] = DEFAULT_THREADS,
) -> List[ScenarioScore]:
    """Scores of ``planner`` (with its ``options``) on ``cases`` (in case order), with ``workers`` processes of
    ``threads`` torch threads each (None: torch's default, every core in every process).

    With ``workers == 1`` the cases run in this process, which is configured the same way. The per-scenario
    results depend on the thread count (a matmul's summation order), not on ``workers``.
    """
    tasks = [(case, planner, reactive, dict(options or {})) for case in cases]
    pool = None
    if workers > 1:
        pool = get_context("spawn").Pool(workers, initializer=_init_worker, initargs=(threads,))
    else:
        configure_process(threads)
    try:
        results: Iterator[ScenarioScore] = pool.imap(run_case, tasks) if pool is not None else map(run_case, tasks)
        return list(tqdm(results, total=len(tasks), unit="scenario", disable=not progress, desc=planner))
    finally:
        if pool is not None:
            pool.close()
            pool.join()


def format_tables(scores: Sequence[ScenarioScore], per_scenario: bool = False) -> str:
    """Markdown tables: per scenario type (and "all"), optionally every scenario."""
    short = ["NC", "DAC", "DDC", "EMP", "EP", "TTC", "SL", "C"]
    lines = ["| type | n | score | " + " | ".join(short) + " |", "|---" * (len(short) + 3) + "|"]
    for name, row in type_table(scores).items():
        values = " | ".join(f"{row[m]:.3f}" for m in METRIC_NAMES)
        lines.append(f"| {name} | {int(row['count'])} | {row['score']:.4f} | {values} |")
    if per_scenario:
        lines += ["", "| token | type | score | " + " | ".join(short) + " |", "|---" * (len(short) + 3) + "|"]
        for item in scores:
            values = " | ".join(f"{item.metrics[m]:.2f}" for m in METRIC_NAMES)
            lines.append(f"| {item.token} | {item.scenario_type} | {item.score:.4f} | {values} |")
    return "\n".join(lines)


def results_payload(scores: Sequence[ScenarioScore], meta: Dict[str, object]) -> Dict[str, object]:
    """The results as written to JSON: the settings, the per-type table and every scenario's fields (metrics,
    events, failure, infractions)."""
    return {"meta": meta, "types": type_table(scores), "scenarios": [asdict(item) for item in scores]}


def write_results(path: Path, scores: Sequence[ScenarioScore], meta: Dict[str, object]) -> None:
    """JSON (:func:`results_payload`) with the settings, the per-type table and every scenario's fields."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(results_payload(scores, meta), indent=2, sort_keys=True) + "\n")
