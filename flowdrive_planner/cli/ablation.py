"""``flowdrive ablation``: the balancing ablation (:mod:`flowdrive_planner.training.ablation`, ``docs/results.md``)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any, List, Tuple

from flowdrive_planner.cli.backend_arguments import add_backend_arguments, check_backend_arguments
from flowdrive_planner.cli.numeric_options import check_positive_options

__all__ = ["register"]

STAGES = ("train", "evaluate", "report", "all")


def _split(text: str) -> Tuple[str, ...]:
    return tuple(item.strip() for item in text.split(",") if item.strip())


def _reactivity(text: str) -> Tuple[bool, ...]:
    names = _split(text)
    bad = [n for n in names if n not in ("nr", "r")]
    if bad or not names:
        raise ValueError(f"--agents: expected a comma-separated subset of nr,r; got {text!r}")
    return tuple(n == "r" for n in names)


def _run(args: argparse.Namespace) -> int:
    from flowdrive_planner.training.ablation import AblationPlan, evaluate, evaluations, render_report, train_strategy
    from flowdrive_planner.training.config import load_training_config

    check_backend_arguments(args)
    check_positive_options(args, "--per-type")
    overrides: List[str] = list(args.overrides)
    if args.data is not None:
        overrides.append(f"data.path={args.data}")
    config = load_training_config(args.config, overrides)
    if not config.data.path and args.stage in ("train", "all"):
        raise ValueError("ablation: no training data; give --data DATA (a `flowdrive generate` folder)")
    plan = AblationPlan(
        root=Path(args.root),
        config=config,
        strategies=_split(args.strategies),
        modes=_split(args.modes),
        reactive=_reactivity(args.agents),
        per_type=args.per_type,
        workers=args.workers,
        planner_seed=args.planner_seed,
        backend=args.backend,
        ray_address=args.ray_address,
    )
    if args.stage in ("train", "all"):
        for strategy in plan.strategies:
            print(f"{strategy}: {train_strategy(plan, strategy)}")
    if args.stage in ("evaluate", "all"):
        for item in evaluations(plan):
            if item.strategy is None and args.no_baseline:
                continue
            print(f"evaluated -> {evaluate(plan, item, progress=not args.no_progress)}")
    if args.stage in ("report", "all"):
        command = args.command_line or "flowdrive " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        text = render_report(plan, [command], args.title)
        if args.report is None:
            print(text)
        else:
            Path(args.report).parent.mkdir(parents=True, exist_ok=True)
            Path(args.report).write_text(text)
            print(f"report -> {args.report}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``flowdrive ablation``."""
    parser = subparsers.add_parser(
        "ablation",
        help="train no / scenario / cluster balanced models with equal budgets and compare them in closed loop",
        description="Stage train: one run per strategy under ROOT/<strategy> (same config apart from data.balance; "
        "finished runs are kept). Stage evaluate: constant velocity and every strategy x mode x agents on the "
        "suite, one JSON each under ROOT/eval (existing files are kept). Stage report: Markdown tables. Stages "
        "can run in parallel shells, e.g. one `--stage train --strategies none` per core.",
    )
    parser.add_argument("--root", required=True, help="ablation folder (runs and evaluations)")
    parser.add_argument("--stage", choices=STAGES, default="all", help="what to do (default all)")
    parser.add_argument("--config", type=Path, default=None, help="training YAML shared by every strategy")
    parser.add_argument("--data", default=None, help="training data (same as data.path=...)")
    parser.add_argument("--strategies", default="none,scenario,cluster", help="comma-separated (default all three)")
    parser.add_argument("--modes", default="flowdrive,flowdrive_star", help="planner modes evaluated")
    parser.add_argument("--agents", default="nr,r", help="nr (log replay), r (IDM agents) or both (default)")
    parser.add_argument("--per-type", type=int, default=None, help="only the first N suite scenarios of each type")
    add_backend_arguments(parser, "simulation worker processes")
    parser.add_argument("--planner-seed", type=int, default=0, help="sampling-noise seed of the planners")
    parser.add_argument("--no-baseline", action="store_true", help="skip the constant-velocity evaluations")
    parser.add_argument("--report", type=Path, default=None, help="write the Markdown report here (default stdout)")
    parser.add_argument("--command-line", default=None, help="reproduction command printed in the report")
    parser.add_argument("--title", default="Balancing ablation", help="heading of the report")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="training configuration overrides")
    parser.set_defaults(func=_run)
