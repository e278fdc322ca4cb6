"""``flowdrive import-official``: the authors' released checkpoint -> a flowdrive checkpoint."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

__all__ = ["register"]


def _import_official(args: argparse.Namespace) -> int:
    from flowdrive_planner.model.checkpoint import import_official_checkpoint, save_checkpoint
    from flowdrive_planner.model.config import ModelConfig

    source, target = Path(args.input), Path(args.output)
    if source.exists() and target.exists() and os.path.samefile(source, target):
        raise ValueError(f"OUT.pt {target} is the input file {source}; write the converted checkpoint elsewhere")
    config = ModelConfig(first_token_always_valid=args.first_token_always_valid)
    net = import_official_checkpoint(args.input, config=config)
    path = save_checkpoint(args.output, net, extra={"imported_from": str(args.input)})
    print(f"imported {args.input} -> {path} ({net.num_parameters():,} parameters)")
    return 0


def register(subparsers: Any) -> None:
    """Add ``flowdrive import-official``."""
    parser = subparsers.add_parser(
        "import-official",
        help="convert an official FlowDrive .pth (EMA weights) into a flowdrive checkpoint",
        description="Read the official checkpoint's positional EMA shadow lists, check them against the network's "
        "parameter order and shapes, flip the output sign (official velocity = noise - data) and save a "
        "flowdrive checkpoint (atomic write).",
    )
    parser.add_argument("input", metavar="IN.pth", help="official checkpoint (e.g. flow_drive_model.pth)")
    parser.add_argument("output", metavar="OUT.pt", help="flowdrive checkpoint to write")
    parser.add_argument(
        "--first-token-always-valid",
        action="store_true",
        help="reproduce the official quirk that scene token 0 counts as valid even without a first neighbour "
        "(default: the fixed behaviour; identical whenever the first neighbour slot is filled)",
    )
    parser.set_defaults(func=_import_official)
