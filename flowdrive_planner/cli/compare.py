"""``flowdrive compare``: two results files of one suite, paired by scenario, with a bootstrap interval."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Register ``flowdrive compare``."""
    parser = subparsers.add_parser(
        "compare",
        help="compare two results files scenario by scenario (mean difference B - A with a bootstrap interval)",
        description="Pair the scenarios of two results JSONs of flowdrive simulate --output by token and print the "
        "mean of each, the mean difference B - A with a paired bootstrap interval, a table per scenario type and "
        "the counts of scenarios where B is better / worse / equal. Files of different suites, agent modes or "
        "scenario sets are refused.",
    )
    parser.add_argument("first", type=Path, metavar="A.json", help="results JSON A")
    parser.add_argument("second", type=Path, metavar="B.json", help="results JSON B")
    parser.add_argument("--only-common", action="store_true", help="compare the scenarios both files hold")
    parser.add_argument("--resamples", type=int, default=10_000, help="bootstrap resamples (default 10000)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    parser.set_defaults(func=_print_comparison)


def _label(path: Path, results: Any) -> str:
    meta = results.get("meta", {}) if isinstance(results, dict) else {}
    return f"{path} ({meta['planner']})" if "planner" in meta else str(path)


def _print_comparison(args: argparse.Namespace) -> int:
    from flowdrive_planner.world.simulation.compare import compare_results, format_comparison

    first = json.loads(Path(args.first).read_text())
    second = json.loads(Path(args.second).read_text())
    comparison = compare_results(
        first,
        second,
        (_label(args.first, first), _label(args.second, second)),
        only_common=args.only_common,
        resamples=args.resamples,
        seed=args.seed,
    )
    print(format_comparison(comparison))
    return 0
