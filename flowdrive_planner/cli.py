"""The ``flowdrive`` command line (argparse subcommands).

Adding a subcommand: write ``def _register_NAME(subparsers) -> None`` that creates its parser with
``subparsers.add_parser(...)``, adds arguments and sets ``func`` (a ``Callable[[argparse.Namespace], int]``) via
``parser.set_defaults(func=...)``; then append it to :data:`SUBCOMMANDS`. Import heavy modules (torch, the model)
inside the handler so that ``flowdrive --help`` stays fast. Handlers return the exit status; a ``ValueError`` or
``OSError`` they raise is printed as ``flowdrive NAME: error: ...`` with exit status 1.
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any, Callable, List, Optional, Sequence

__all__ = ["SUBCOMMANDS", "build_parser", "main"]

Register = Callable[[Any], None]  # receives the object returned by ArgumentParser.add_subparsers()


def _import_official(args: argparse.Namespace) -> int:
    from flowdrive_planner.model.checkpoint import import_official_checkpoint, save_checkpoint
    from flowdrive_planner.model.config import ModelConfig

    config = ModelConfig(first_token_always_valid=args.first_token_always_valid)
    net = import_official_checkpoint(args.input, config=config)
    path = save_checkpoint(args.output, net, extra={"imported_from": str(args.input)})
    print(f"imported {args.input} -> {path} ({net.num_parameters():,} parameters)")
    return 0


def _register_import_official(subparsers: Any) -> None:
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


def _register_training(subparsers: Any) -> None:
    from flowdrive_planner.training.ablation_command import register_ablation
    from flowdrive_planner.training.commands import register_cluster, register_train

    register_train(subparsers)
    register_cluster(subparsers)
    register_ablation(subparsers)


def _register_synthetic(subparsers: Any) -> None:
    from flowdrive_planner.synthetic import commands

    commands.add_generate_parser(subparsers)
    commands.add_simulate_parser(subparsers)
    commands.add_render_parser(subparsers)


SUBCOMMANDS: List[Register] = [_register_import_official, _register_synthetic, _register_training]


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand."""
    parser = argparse.ArgumentParser(prog="flowdrive", description="FlowDrive planner tools")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for register in SUBCOMMANDS:
        register(subparsers)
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


if __name__ == "__main__":
    sys.exit(main())
