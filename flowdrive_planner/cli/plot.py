"""``flowdrive plot``: a per-type bar chart of results files, or the loss curve of a training run."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Register ``flowdrive plot``."""
    parser = subparsers.add_parser(
        "plot",
        help="PNG charts: the per-type score of results files, or a training loss curve",
        description="Draw the mean nuPlan closed-loop score per scenario type (and all) of one or more results "
        "JSONs of flowdrive simulate --output as grouped bars, one bar per file; or, with --losses, the loss curve "
        "of a training run's losses.csv.",
    )
    parser.add_argument("results", nargs="*", type=Path, metavar="RESULTS.json", help="results files")
    parser.add_argument("--losses", type=Path, default=None, metavar="losses.csv", help="plot this loss log instead")
    parser.add_argument("--output", type=Path, required=True, metavar="chart.png", help="the PNG to write")
    parser.add_argument("--dpi", type=int, default=100, help="resolution (default 100)")
    parser.set_defaults(func=_plot)


def _series_label(path: Path, results: Any) -> str:
    meta = results.get("meta", {}) if isinstance(results, dict) else {}
    return f"{meta['planner']} ({path.name})" if "planner" in meta else path.name


def _plot(args: argparse.Namespace) -> int:
    from flowdrive_planner.cli.numeric_options import check_positive_options
    from flowdrive_planner.world.simulation.results_chart import save_figure, type_score_figure

    check_positive_options(args, "--dpi")
    if (args.losses is None) == (not args.results):
        raise SystemExit("flowdrive plot: give RESULTS.json files or --losses losses.csv (one of the two)")
    if args.losses is not None:
        from flowdrive_planner.training.loss_chart import loss_curve_figure
        from flowdrive_planner.training.loss_log import read_loss_log

        if not args.losses.is_file():
            raise ValueError(f"--losses: no file {args.losses}")
        rows = read_loss_log(args.losses)
        if not rows:
            raise ValueError(f"--losses: {args.losses} holds no complete loss rows")
        figure = loss_curve_figure(rows, title=f"training loss ({args.losses})")
    else:
        series = []
        for path in args.results:
            results = json.loads(Path(path).read_text())
            if not isinstance(results, dict) or not isinstance(results.get("types"), dict):
                raise ValueError(f"{path}: not a results file of flowdrive simulate --output (no 'types' table)")
            series.append((_series_label(path, results), results["types"]))
        figure = type_score_figure(series)
    path = save_figure(figure, args.output, dpi=args.dpi)
    width, height = (figure.get_size_inches() * args.dpi).round().astype(int)
    print(f"wrote {path} ({width} x {height} px)")
    return 0
