"""``flowdrive combine``: several export folders as one training set, through one index (nothing is copied)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Register ``flowdrive combine``."""
    parser = subparsers.add_parser(
        "combine",
        help="join export folders (flowdrive generate, DAgger rounds) into one training set without copying",
        description="Write OUTPUT/index.json listing the shards of every SOURCE in order, by their paths relative "
        "to OUTPUT, so that data.path=OUTPUT trains on all of them (balancing weighs the union). Nothing is copied: "
        "the sources must stay where they are. They must share the feature settings. OUTPUT must not hold shards "
        "of its own, and an existing OUTPUT/index.json is replaced only with --overwrite.",
    )
    parser.add_argument("sources", type=Path, nargs="+", metavar="SOURCE", help="export folders (or their index.json)")
    parser.add_argument("--output", type=Path, required=True, help="folder of the combined index")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing OUTPUT/index.json")
    parser.set_defaults(func=_combine)


def _combine(args: argparse.Namespace) -> int:
    from flowdrive_planner.world.synthetic.export import INDEX_NAME, combine_exports, read_index

    output = Path(args.output)
    folders = [source if source.is_dir() else source.parent for source in args.sources]
    if any(output.resolve() == folder.resolve() for folder in folders):
        raise ValueError(f"--output {output} is one of the sources; choose a new folder")
    if output.is_dir() and any(output.glob("shard_*.npz")):
        raise ValueError(f"--output {output} holds shards of its own (an export folder); choose a new folder")
    if (output / INDEX_NAME).exists() and not args.overwrite:
        raise FileExistsError(f"{output / INDEX_NAME} exists; pass --overwrite to replace it")
    index = read_index(combine_exports(output, list(args.sources)))
    shards = index["shards"]
    assert isinstance(shards, list)
    print(
        f"{index['num_samples']} samples of {index['num_scenarios']} scenarios in {len(shards)} shards "
        f"from {len(args.sources)} sources -> {output / INDEX_NAME}"
    )
    return 0
