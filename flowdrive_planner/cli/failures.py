"""``flowdrive failures``: the first-failure table of an existing results file (``flowdrive simulate --output``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Register ``flowdrive failures``."""
    parser = subparsers.add_parser(
        "failures",
        help="per scenario type, the kind of the first infraction of every scenario that scored below 1",
        description="Print the failure table of a results JSON of flowdrive simulate --output: per scenario type the "
        "count of each first-infraction kind, then per kind the mean time and ego speed.",
    )
    parser.add_argument("results", type=Path, help="a results JSON of flowdrive simulate --output")
    parser.set_defaults(func=_print_failure_table)


def _print_failure_table(args: argparse.Namespace) -> int:
    from flowdrive_planner.world.simulation.failure_table import failure_table

    results = json.loads(Path(args.results).read_text())
    meta = results.get("meta", {}) if isinstance(results, dict) else {}
    mode = "reactive" if meta.get("reactive") else "non-reactive"
    table = failure_table(results)
    print(f"{args.results}: {meta.get('planner', '?')} on {meta.get('suite', '?')} ({mode})")
    print(table)
    return 0
