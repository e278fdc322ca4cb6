"""``flowdrive simulate``: a planner in closed loop on a suite of the embedded world, with the nuPlan closed-loop
score."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path
from typing import Any, Dict

from flowdrive_planner.cli.backend_arguments import add_backend_arguments, check_backend_arguments
from flowdrive_planner.cli.help_format import DefaultsHelpFormatter
from flowdrive_planner.cli.numeric_options import check_positive_options
from flowdrive_planner.cli.planner_arguments import add_planner_arguments, planner_options
from flowdrive_planner.cpu_runtime import DEFAULT_THREADS

__all__ = ["QUICK_SELECTION_NOTE", "register"]

LOG = logging.getLogger(__name__)


QUICK_SELECTION_NOTE = "(quick selection: {count} scenarios; --suite {suite} for the whole suite)"


def register(subparsers: Any) -> None:
    """Register ``flowdrive simulate``."""
    # The names --help lists (the registry, the suites and the scenario types; no torch among these imports).
    from flowdrive_planner.world.simulation.baselines import PLANNER_ALIASES, PLANNERS
    from flowdrive_planner.world.simulation.suite import QUICK_TYPES, suite_names
    from flowdrive_planner.world.synthetic.scenarios import SCENARIO_TYPES

    aliases = ", ".join(f"{alias} = {name}" for alias, name in sorted(PLANNER_ALIASES.items()))
    parser = subparsers.add_parser(
        "simulate",
        help="closed-loop simulation of a planner on a synthetic suite, with the nuPlan closed-loop score",
        description="Run every scenario of the suite in closed loop (15 s at 0.1 s, LQR + bicycle tracking) and "
        "print the nuPlan closed-loop score per scenario type. Scenario types: " + ", ".join(SCENARIO_TYPES) + ".",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument(
        "--planner",
        default="expert",
        help=" | ".join([*PLANNERS, "module:factory"]) + f" (the devkit's Hydra names too: {aliases})",
    )
    parser.add_argument("--suite", default="synthetic-val", help="suite name: " + " | ".join(suite_names()))
    parser.add_argument("--per-type", type=int, default=None, help="only the first N >= 1 scenarios of each type")
    parser.add_argument("--types", default=None, help="only these comma-separated scenario types (see above)")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"a first look: only the first scenario of {len(QUICK_TYPES)} types ({', '.join(QUICK_TYPES)}); "
        "not with --per-type or --types",
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--reactive",
        dest="reactive",
        action="store_true",
        default=None,
        help="IDM agents (CLS-R); default: the suite's",
    )
    mode.add_argument("--non-reactive", dest="reactive", action="store_false", help="log replay (CLS-NR)")
    add_backend_arguments(parser)
    parser.add_argument(
        "--threads",
        type=int,
        default=DEFAULT_THREADS,
        help="torch threads per worker process (results depend on it at the 1e-8 level)",
    )
    add_planner_arguments(parser)
    parser.add_argument(
        "--output",
        type=Path,
        default=None,
        help="write the results as JSON here; until then every finished scenario is kept in OUTPUT.partial.jsonl",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="go on with an interrupted run of the same command: the scenarios in OUTPUT.partial.jsonl are not run "
        "again",
    )
    parser.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="DIR",
        help="also record every scenario's run as DIR/<token>.npz (ego, agents, lights, plans, scored candidates) "
        "for `flowdrive render --record` and `flowdrive video`",
    )
    parser.add_argument("--per-scenario", action="store_true", help="also print every scenario")
    parser.add_argument(
        "--failures", action="store_true", help="also print the first-failure kinds per type (flowdrive failures)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=_simulate)


def _simulate(args: argparse.Namespace) -> int:
    from flowdrive_planner.world.simulation.baselines import canonical_planner_name
    from flowdrive_planner.world.simulation.failure_table import failure_table
    from flowdrive_planner.world.simulation.journal import RunJournal, journal_path
    from flowdrive_planner.world.simulation.suite import (
        QUICK_TYPES,
        cases_map_style,
        format_tables,
        load_suite,
        results_payload,
        run_suite,
        write_results,
    )
    from flowdrive_planner.world.simulation.timing import timing_table

    check_backend_arguments(args)  # --workers >= 1, Ray present for --backend ray
    check_positive_options(args, "--per-type", "--threads")
    if args.quick and (args.per_type is not None or args.types is not None):
        raise SystemExit("flowdrive simulate: --quick is its own selection; leave out --per-type and --types")
    args.planner = canonical_planner_name(args.planner)
    only = None if args.types is None else [name.strip() for name in args.types.split(",") if name.strip()]
    if args.quick:
        cases, reactive = load_suite(args.suite, 1, list(QUICK_TYPES))
    else:
        cases, reactive = load_suite(args.suite, args.per_type, only)
    if args.reactive is not None:
        reactive = bool(args.reactive)
    if args.resume and args.output is None:
        raise SystemExit("flowdrive simulate: --resume needs --output (the journal of the run lies beside it)")
    map_style = cases_map_style(cases)
    settings: Dict[str, object] = {  # the results' meta; with the case list, what a resumed run must repeat
        "planner": args.planner,
        "suite": args.suite,
        "map_style": map_style,
        "reactive": reactive,
        "threads": args.threads,
        "core": args.core,
        "core_set": list(args.core_set),
        "checkpoint": args.checkpoint,
        "planner_seed": args.planner_seed,
    }
    identity = {
        **settings,
        "checkpoint_format": args.checkpoint_format,
        "cases": [f"{case.seed}:{case.scenario_type}:{case.map_style}" for case in cases],
    }
    tic = time.perf_counter()
    journal, earlier = None, None
    if args.output is not None:
        try:
            journal, earlier = RunJournal.open(journal_path(args.output), identity, args.resume, tic)
        except (FileExistsError, ValueError) as error:
            raise SystemExit(f"flowdrive simulate: {error}") from None
        if earlier is not None:
            print(f"resuming: {len(earlier.done)} of {len(cases)} scenarios are done ({journal.path})")
    try:
        scores = run_suite(
            cases,
            args.planner,
            reactive,
            args.workers,
            not args.no_progress,
            planner_options(args),
            args.threads,
            backend=args.backend,
            ray_address=args.ray_address,
            record_dir=args.record,
            done=None if earlier is None else earlier.done,
            on_result=None if journal is None else lambda case, score: journal.append(case, score, time.perf_counter()),
        )
    except BaseException:
        if journal is not None:
            journal.close()
            LOG.warning("the finished scenarios are kept in %s: add --resume to go on with the run", journal.path)
        raise
    elapsed = time.perf_counter() - tic + (0.0 if earlier is None else earlier.seconds)
    mode = "reactive" if reactive else "non-reactive"
    style_text = "" if map_style == "standard" else f", {map_style} map style"
    print(f"{args.planner} on {args.suite} ({len(cases)} scenarios, {mode}{style_text}, {elapsed:.1f} s)")
    if args.quick:
        print(QUICK_SELECTION_NOTE.format(count=len(cases), suite=args.suite))
    print(format_tables(scores, per_scenario=args.per_scenario))
    meta: Dict[str, object] = {**settings, "scenarios": len(cases), "seconds": round(elapsed, 1)}
    if earlier is not None:
        meta["resumed"] = len(earlier.done)
    payload = results_payload(scores, meta)
    print("\nPlanner step time per type (wall ms per call: median over scenarios of their median and p95):")
    print(timing_table(payload))
    if args.failures:
        print("\nFirst failure of each scenario below 1, per type:")
        print(failure_table(payload))
    if args.output is not None:
        write_results(args.output, scores, meta)
        if journal is not None:
            journal.remove()
    if args.record is not None:
        print(f"\nrecorded {len(scores)} runs in {args.record} (flowdrive render / video --record {args.record})")
    return 0
