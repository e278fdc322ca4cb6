"""``flowdrive merge``: results files of one evaluation run in parts, joined into one."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Register ``flowdrive merge``."""
    parser = subparsers.add_parser(
        "merge",
        help="join results files of one evaluation run in parts (e.g. --types chunks) into one",
        description="Join results JSONs of flowdrive simulate --output that hold different scenarios of the same "
        "evaluation (same planner, suite, agent mode, threads and planner-step settings) into one file, and print "
        "its per-type table. A scenario in two parts, or parts that differ in those settings, are refused.",
    )
    parser.add_argument("parts", type=Path, nargs="+", metavar="PART.json", help="results JSONs (two or more)")
    parser.add_argument("--output", type=Path, required=True, help="the merged results JSON")
    parser.set_defaults(func=_merge)


def _merge(args: argparse.Namespace) -> int:
    from flowdrive_planner.atomic_files import atomic_write_bytes
    from flowdrive_planner.world.simulation.merge import merge_results
    from flowdrive_planner.world.simulation.suite import format_type_rows

    parts = [json.loads(Path(path).read_text()) for path in args.parts]
    merged = merge_results(parts, [str(path) for path in args.parts])
    atomic_write_bytes(args.output, (json.dumps(merged, indent=2, sort_keys=True) + "\n").encode())
    meta = merged["meta"]
    print(f"{meta.get('planner', '?')}: {meta['scenarios']} scenarios from {len(args.parts)} parts -> {args.output}")
    print(format_type_rows(merged["types"]))
    return 0
