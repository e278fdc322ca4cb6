"""``flowdrive report``: the per-type table and planner step times of a devkit ``run_simulation`` folder."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Register ``flowdrive report``."""
    parser = subparsers.add_parser(
        "report",
        help="the per-type table of a devkit run_simulation output folder (metrics, aggregator, runner report)",
        description="Read a devkit run_simulation output folder (RUN_DIR/metrics/*.parquet, "
        "RUN_DIR/aggregator_metric/*.parquet, RUN_DIR/runner_report.parquet) and print the per-type table of "
        "flowdrive simulate (scenario scores recomputed from the metric files like the devkit's weighted-average "
        "aggregator), the aggregator's own final score and the planner's step times; optionally write a results "
        "JSON that flowdrive compare / merge / plot read. Needs pandas and pyarrow (the nuplan extra), not the "
        "devkit.",
    )
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="the devkit simulation output folder")
    parser.add_argument(
        "--planner",
        default=None,
        help="the planner to report on (default: the only one of the run; required if several)",
    )
    parser.add_argument("--per-scenario", action="store_true", help="also print every scenario")
    parser.add_argument("--output", type=Path, default=None, metavar="RESULTS.json", help="write a results JSON")
    parser.set_defaults(func=_report)


def _report(args: argparse.Namespace) -> int:
    from flowdrive_planner.atomic_files import atomic_write_bytes
    from flowdrive_planner.world.simulation.devkit_report import (
        devkit_results_payload,
        devkit_timing_table,
        read_devkit_run,
    )
    from flowdrive_planner.world.simulation.score import METRIC_NAMES
    from flowdrive_planner.world.simulation.suite import format_type_rows

    if not args.run_dir.is_dir():
        raise ValueError(f"RUN_DIR: no folder {args.run_dir}")
    try:
        run = read_devkit_run(args.run_dir, planner=args.planner)
    except ImportError as error:
        raise ValueError(str(error)) from error
    failed = f", {len(run.failed)} failed" if run.failed else ""
    print(f"{run.planner} in {run.run_dir} ({len(run.scenarios)} scenarios, {run.simulations} simulations{failed})")
    print(format_type_rows(run.types))
    if args.per_scenario:
        print("\n| token | type | score | NC | DAC | DDC | EMP | EP | TTC | SL | C |")  # METRIC_NAMES order
        print("|---" * (len(METRIC_NAMES) + 3) + "|")
        for item in run.scenarios:
            values = " | ".join(f"{item.metrics[m]:.2f}" for m in METRIC_NAMES)
            print(f"| {item.token} | {item.scenario_type} | {item.score:.4f} | {values} |")
    if run.aggregator_final_score is None:
        print(f"\nfinal score {run.final_score:.4f} (no aggregator file in {run.run_dir / 'aggregator_metric'})")
    else:
        print(
            f"\nfinal score {run.final_score:.4f} (recomputed from metrics/); aggregator final score "
            f"{run.aggregator_final_score:.4f} ({run.aggregator_file.name if run.aggregator_file else ''})"
        )
    for name, message in run.failed:
        print(f"failed simulation {name}: {message}")
    print("\nPlanner step time per type (wall ms: median over simulations of their median and mean; the devkit keeps")
    print("no per-step times, so there is no 95th percentile):")
    print(devkit_timing_table(run))
    if args.output is not None:
        payload = devkit_results_payload(run)
        atomic_write_bytes(args.output, (json.dumps(payload, indent=2, sort_keys=True) + "\n").encode())
        print(f"\nwrote {args.output}")
    return 0
