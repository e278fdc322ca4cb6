"""``flowdrive simulate``: a planner in closed loop on a suite of the embedded world, with the nuPlan closed-loop
score."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, Dict

from flowdrive_planner.cli.backend_arguments import add_backend_arguments, check_backend_arguments
from flowdrive_planner.cli.numeric_options import check_positive_options
from flowdrive_planner.cli.planner_arguments import add_planner_arguments, planner_options
from flowdrive_planner.cpu_runtime import DEFAULT_THREADS

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Register ``flowdrive simulate``."""
    parser = subparsers.add_parser(
        "simulate",
        help="closed-loop simulation of a planner on a synthetic suite, with the nuPlan closed-loop score",
        description="Run every scenario of the suite in closed loop (15 s at 0.1 s, LQR + bicycle tracking) and "
        "print the nuPlan closed-loop score per scenario type.",
    )
    parser.add_argument(
        "--planner",
        default="expert",
        help="expert | idm | constant_velocity | flowdrive | flowdrive_star | pdm_closed | module:factory",
    )
    parser.add_argument("--suite", default="synthetic-val", help="suite name (config/suite/*.yaml)")
    parser.add_argument("--per-type", type=int, default=None, help="only the first N >= 1 scenarios of each type")
    parser.add_argument("--types", default=None, help="only these comma-separated scenario types")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--reactive", dest="reactive", action="store_true", default=None, help="IDM agents (CLS-R)")
    mode.add_argument("--non-reactive", dest="reactive", action="store_false", help="log replay (CLS-NR)")
    add_backend_arguments(parser)
    parser.add_argument(
        "--threads",
        type=int,
        default=DEFAULT_THREADS,
        help=f"torch threads per worker process (default {DEFAULT_THREADS}; results depend on it at the 1e-8 level)",
    )
    add_planner_arguments(parser)
    parser.add_argument("--output", type=Path, default=None, help="write the results as JSON here")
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
    from flowdrive_planner.world.simulation.failure_table import failure_table
    from flowdrive_planner.world.simulation.suite import (
        format_tables,
        load_suite,
        results_payload,
        run_suite,
        write_results,
    )
    from flowdrive_planner.world.simulation.timing import timing_table

    check_backend_arguments(args)  # --workers >= 1, Ray present for --backend ray
    check_positive_options(args, "--per-type", "--threads")
    only = None if args.types is None else [name.strip() for name in args.types.split(",") if name.strip()]
    cases, reactive = load_suite(args.suite, args.per_type, only)
    if args.reactive is not None:
        reactive = bool(args.reactive)
    tic = time.perf_counter()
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
    )
    elapsed = time.perf_counter() - tic
    mode = "reactive" if reactive else "non-reactive"
    print(f"{args.planner} on {args.suite} ({len(cases)} scenarios, {mode}, {elapsed:.1f} s)")
    print(format_tables(scores, per_scenario=args.per_scenario))
    meta: Dict[str, object] = {
        "planner": args.planner,
        "suite": args.suite,
        "reactive": reactive,
        "scenarios": len(cases),
        "seconds": round(elapsed, 1),
        "threads": args.threads,
        "core": args.core,
        "core_set": list(args.core_set),
    }
    payload = results_payload(scores, meta)
    print("\nPlanner step time per type (wall ms per call: median over scenarios of their median and p95):")
    print(timing_table(payload))
    if args.failures:
        print("\nFirst failure of each scenario below 1, per type:")
        print(failure_table(payload))
    if args.output is not None:
        write_results(args.output, scores, meta)
    if args.record is not None:
        print(f"\nrecorded {len(scores)} runs in {args.record} (flowdrive render / video --record {args.record})")
    return 0
