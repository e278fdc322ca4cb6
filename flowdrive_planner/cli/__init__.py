"""The ``flowdrive`` command line: one module per sub-command, registered the same way.

Adding a sub-command: write ``flowdrive_planner/cli/NAME.py`` with ``register(subparsers) -> None``, which creates
its parser with ``subparsers.add_parser(...)``, adds arguments and sets ``func`` (a
``Callable[[argparse.Namespace], int]``) with ``parser.set_defaults(func=...)``; then add the module's name to
:data:`SUBCOMMANDS`. Import heavy modules (torch, the model) inside the handler so that ``flowdrive --help`` stays
fast. Handlers return the exit status; a ``ValueError`` or ``OSError`` they raise is printed as
``flowdrive NAME: error: ...`` with exit status 1.

The CLI sits at the top of the layers: it may import anything and nothing imports it.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from typing import Optional, Sequence, Tuple

from flowdrive_planner import __version__

__all__ = ["SUBCOMMANDS", "build_parser", "main"]

SUBCOMMANDS: Tuple[str, ...] = (
    "import_official",
    "generate",
    "simulate",
    "failures",
    "compare",
    "merge",
    "report",
    "render",
    "plot",
    "video",
    "train",
    "combine",
    "cluster",
    "ablation",
    "dagger",
)
"""Modules of :mod:`flowdrive_planner.cli`, in ``--help`` order; each has ``register(subparsers)``."""


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered sub-command."""
    parser = argparse.ArgumentParser(prog="flowdrive", description="FlowDrive planner tools")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(subparsers)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``flowdrive`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(func(args))
    except (ValueError, OSError) as error:
        print(f"flowdrive {args.command}: error: {error}", file=sys.stderr)
        return 1
