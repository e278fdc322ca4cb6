"""``flowdrive train``: train a FlowDrive network in one process or under torchrun."""

from __future__ import annotations

from typing import Any

from flowdrive_planner.training.launch import TRAIN_DESCRIPTION, add_train_arguments, train_from_args

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add ``flowdrive train``."""
    parser = subparsers.add_parser(
        "train", help="train a FlowDrive network (single process or under torchrun)", description=TRAIN_DESCRIPTION
    )
    add_train_arguments(parser)
    parser.set_defaults(func=train_from_args)
