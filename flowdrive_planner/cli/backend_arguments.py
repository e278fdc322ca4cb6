"""Options shared by the sub-commands that run on worker processes (``simulate``, ``generate``, ``ablation``):
``--workers``, ``--backend`` and ``--ray-address``."""

from __future__ import annotations

import argparse

__all__ = ["add_backend_arguments", "check_backend_arguments"]


def add_backend_arguments(parser: argparse.ArgumentParser, workers_help: str = "worker processes") -> None:
    """Add ``--workers`` (default 1), ``--backend`` (``pool`` | ``ray``, default ``pool``) and ``--ray-address``."""
    parser.add_argument("--workers", type=int, default=1, help=f"{workers_help} (default 1)")
    parser.add_argument(
        "--backend",
        default="pool",
        choices=["pool", "ray"],
        help='where the workers run: pool (local processes, default) or ray (pip install "flowdrive-planner[ray]")',
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        help="with --backend ray: the cluster to connect to (auto, ray://HOST:10001, ...); default: a local Ray "
        "with --workers CPUs",
    )


def check_backend_arguments(args: argparse.Namespace) -> None:
    """Exit with a message when ``--workers`` is below 1 or the chosen backend cannot run here (Ray missing)."""
    from flowdrive_planner.world.parallel import check_backend

    if args.workers < 1:
        raise SystemExit(f"flowdrive {args.command}: --workers expected an integer >= 1, got {args.workers}")
    if args.ray_address is not None and args.backend != "ray":
        raise SystemExit(f"flowdrive {args.command}: --ray-address needs --backend ray")
    try:
        check_backend(args.backend)
    except ImportError as error:
        raise SystemExit(f"flowdrive {args.command}: {error}") from error
