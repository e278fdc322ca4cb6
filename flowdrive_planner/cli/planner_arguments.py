"""Options shared by the sub-commands that run a planner of the embedded world (``simulate``, ``render``)."""

from __future__ import annotations

import argparse
import json
from typing import Dict

__all__ = ["add_planner_arguments", "planner_options"]


def add_planner_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--checkpoint``, ``--checkpoint-format``, ``--planner-seed``, ``--core`` and ``--core-set`` (the
    learned planners' options)."""
    parser.add_argument(
        "--checkpoint", default=None, help="network checkpoint (flowdrive / flowdrive_star; default: the shipped model)"
    )
    parser.add_argument(
        "--checkpoint-format", default="flowdrive", choices=["flowdrive", "official"], help="checkpoint format"
    )
    parser.add_argument("--planner-seed", type=int, default=0, help="sampling-noise seed of learned planners")
    parser.add_argument(
        "--core",
        default="default",
        help="planner-step preset of flowdrive / flowdrive_star: a name in config/core (default, official) or a "
        "YAML path",
    )
    parser.add_argument(
        "--core-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one planner-step setting (repeatable), e.g. --core-set sampling.num_steps=4",
    )


def planner_options(args: argparse.Namespace) -> Dict[str, str]:
    """The options of :func:`add_planner_arguments` as the ``make_planner`` option mapping."""
    options = {
        "checkpoint_format": args.checkpoint_format,
        "seed": str(args.planner_seed),
        "core": str(args.core),
        "core_set": json.dumps(list(args.core_set)),
    }
    if args.checkpoint is not None:
        options["checkpoint"] = str(args.checkpoint)
    return options
