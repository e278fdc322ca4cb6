"""``flowdrive video``: a GIF (or MP4) of a recorded run, one frame every ``--stride`` steps."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flowdrive_planner.cli.numeric_options import check_positive_options

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Register ``flowdrive video``."""
    parser = subparsers.add_parser(
        "video",
        help="GIF / MP4 of a run recorded by `flowdrive simulate --record DIR`",
        description="Draw every --stride-th step of a recorded scenario (as `flowdrive render --record`) and write "
        "them as an animation: ceil(steps / stride) frames. .gif needs nothing more; .mp4 needs the viz extra "
        '(pip install "flowdrive-planner[viz]").',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--record", type=Path, required=True, metavar="DIR", help="folder of recorded runs")
    parser.add_argument("--token", default=None, help="the scenario (default: DIR's only record)")
    parser.add_argument("--output", type=Path, default=Path("scenario.gif"), help=".gif or .mp4 path")
    parser.add_argument("--stride", type=int, default=1, help="draw every N-th simulated step")
    parser.add_argument("--fps", type=float, default=10.0, help="frames per second")
    parser.add_argument("--radius", type=float, default=50.0, help="half width of the view [m]")
    parser.add_argument("--dpi", type=int, default=80, help="pixels per inch of the 8 x 8 inch frames")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=_video)


def _video(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from flowdrive_planner.world.replay import frame_steps, load_record, record_frame_pixels
    from flowdrive_planner.world.video import write_animation

    check_positive_options(args, "--stride", "--dpi")
    if not args.radius > 0:
        raise ValueError(f"--radius: expected a view half width > 0 m, got {args.radius}")
    record = load_record(args.record, args.token)
    steps = frame_steps(record, args.stride)
    frames = record_frame_pixels(record, steps, radius=args.radius, dpi=args.dpi)
    progress = tqdm(frames, total=len(steps), unit="frame", disable=args.no_progress, desc=record.token)
    count = write_animation(args.output, progress, fps=args.fps)
    print(f"wrote {args.output} ({count} frames of {record.steps} steps, stride {args.stride})")
    return 0
