"""``flowdrive generate``: a synthetic training set from the embedded world."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from flowdrive_planner.cli.backend_arguments import add_backend_arguments, check_backend_arguments
from flowdrive_planner.cli.numeric_options import check_positive_options

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Register ``flowdrive generate``."""
    parser = subparsers.add_parser(
        "generate",
        help="generate a synthetic training set (features + expert futures, sharded .npz + index.json)",
        description="Draw scenarios from the long-tailed type distribution, sample planning instants, build the "
        "FlowDrive features and the expert's 4 s future, and write sharded float32 .npz files with a JSON index.",
    )
    parser.add_argument("--output", type=Path, required=True, help="output folder (empty or new, see --overwrite)")
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="write into a folder that is not empty: its old index.json and shard_*.npz are deleted first",
    )
    parser.add_argument("--num-scenarios", type=int, default=1000, help="scenarios to generate (default 1000)")
    parser.add_argument("--first-seed", type=int, default=0, help="seed of the first scenario (default 0)")
    parser.add_argument("--scenarios-per-shard", type=int, default=16, help="scenarios per shard (default 16)")
    parser.add_argument("--stride", type=float, default=1.0, help="spacing of planning instants [s] (default 1)")
    parser.add_argument(
        "--map-styles",
        default="standard",
        metavar="NAME[,NAME...]",
        help="map styles of the scenarios (default standard: the data as before map styles); with several, each "
        "seed's style is drawn from its own random stream (deterministic). The held-out style tight is refused "
        "unless --allow-held-out",
    )
    parser.add_argument(
        "--allow-held-out",
        action="store_true",
        help="accept a held-out map style (evaluation only, the synthetic-heldout suite) in --map-styles",
    )
    add_backend_arguments(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=_generate)


def _generate(args: argparse.Namespace) -> int:
    from omegaconf import OmegaConf

    from flowdrive_planner.world.simulation.suite import suite_path
    from flowdrive_planner.world.synthetic.export import ExportConfig, export_dataset, read_index
    from flowdrive_planner.world.synthetic.map_styles import check_training_map_styles

    check_backend_arguments(args)
    check_positive_options(args, "--num-scenarios", "--scenarios-per-shard")
    offset = int(OmegaConf.load(suite_path("synthetic-val")).seed_offset)
    if args.first_seed < 0 or args.first_seed + args.num_scenarios > offset:
        raise ValueError(
            f"--first-seed/--num-scenarios: training seeds must lie in [0, {offset}) (the synthetic-val suite starts "
            f"there), got [{args.first_seed}, {args.first_seed + args.num_scenarios})"
        )
    styles = tuple(name.strip() for name in args.map_styles.split(",") if name.strip())
    try:
        check_training_map_styles(styles, args.allow_held_out)
    except ValueError as error:
        raise ValueError(f"--map-styles: {error}") from None
    config = ExportConfig(
        map_styles=styles,
        allow_held_out=args.allow_held_out,
        num_scenarios=args.num_scenarios,
        first_seed=args.first_seed,
        scenarios_per_shard=args.scenarios_per_shard,
        instant_stride_s=args.stride,
        workers=args.workers,
        backend=args.backend,
        ray_address=args.ray_address,
    )
    tic = time.perf_counter()
    index = read_index(export_dataset(args.output, config, progress=not args.no_progress, overwrite=args.overwrite))
    elapsed = time.perf_counter() - tic
    samples = int(index["num_samples"])  # type: ignore[call-overload]
    print(
        f"wrote {samples} samples from {args.num_scenarios} scenarios to {args.output} "
        f"in {elapsed:.1f} s ({samples / max(elapsed, 1e-9):.1f} samples/s)"
    )
    return 0
