"""The check of the sub-commands' count options (``--per-type``, ``--threads``, ``--num-scenarios``, ...): each
must be an integer >= 1 when given."""

from __future__ import annotations

import argparse

__all__ = ["check_positive_options"]


def check_positive_options(args: argparse.Namespace, *options: str) -> None:
    """Exit with ``flowdrive COMMAND: --OPTION expected an integer >= 1, got VALUE`` for the first of ``options``
    (``"--per-type"`` reads ``args.per_type``) that is below 1; an option left at None (not given) passes."""
    for option in options:
        value = getattr(args, option.lstrip("-").replace("-", "_"))
        if value is not None and value < 1:
            raise SystemExit(f"flowdrive {args.command}: {option} expected an integer >= 1, got {value}")
