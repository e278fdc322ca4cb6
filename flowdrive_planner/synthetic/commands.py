"""``flowdrive generate | simulate | render``: the embedded world's subcommands.

Each ``add_*_parser(subparsers)`` creates its parser on the object returned by ``add_subparsers()`` and sets
``func`` to the matching ``run_*(args) -> int``; heavy modules are imported inside the handlers.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, Dict

__all__ = [
    "add_generate_parser",
    "add_render_parser",
    "add_simulate_parser",
    "run_generate",
    "run_render",
    "run_simulate",
]


def add_generate_parser(subparsers: Any) -> None:
    """Register ``flowdrive generate``."""
    parser = subparsers.add_parser(
        "generate",
        help="generate a synthetic training set (features + expert futures, sharded .npz + index.json)",
        description="Draw scenarios from the long-tailed type distribution, sample planning instants, build the "
        "FlowDrive features and the expert's 4 s future, and write sharded float32 .npz files with a JSON index.",
    )
    parser.add_argument("--output", type=Path, required=True, help="output folder")
    parser.add_argument("--num-scenarios", type=int, default=1000, help="scenarios to generate (default 1000)")
    parser.add_argument("--first-seed", type=int, default=0, help="seed of the first scenario (default 0)")
    parser.add_argument("--scenarios-per-shard", type=int, default=16, help="scenarios per shard (default 16)")
    parser.add_argument("--stride", type=float, default=1.0, help="spacing of planning instants [s] (default 1)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run_generate)


def run_generate(args: argparse.Namespace) -> int:
    """Handler of ``flowdrive generate``."""
    from omegaconf import OmegaConf

    from flowdrive_planner.simulation.suite import suite_path
    from flowdrive_planner.synthetic.export import ExportConfig, export_dataset, read_index

    offset = int(OmegaConf.load(suite_path("synthetic-val")).seed_offset)
    if args.first_seed < 0 or args.first_seed + args.num_scenarios > offset:
        raise ValueError(
            f"--first-seed/--num-scenarios: training seeds must lie in [0, {offset}) (the synthetic-val suite starts "
            f"there), got [{args.first_seed}, {args.first_seed + args.num_scenarios})"
        )
    config = ExportConfig(
        num_scenarios=args.num_scenarios,
        first_seed=args.first_seed,
        scenarios_per_shard=args.scenarios_per_shard,
        instant_stride_s=args.stride,
        workers=args.workers,
    )
    tic = time.perf_counter()
    index = read_index(export_dataset(args.output, config, progress=not args.no_progress))
    elapsed = time.perf_counter() - tic
    samples = int(index["num_samples"])  # type: ignore[call-overload]
    print(
        f"wrote {samples} samples from {args.num_scenarios} scenarios to {args.output} "
        f"in {elapsed:.1f} s ({samples / max(elapsed, 1e-9):.1f} samples/s)"
    )
    return 0


def _planner_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--checkpoint", default=None, help="network checkpoint (flowdrive / flowdrive_star; default: the shipped model)"
    )
    parser.add_argument(
        "--checkpoint-format", default="flowdrive", choices=["flowdrive", "official"], help="checkpoint format"
    )
    parser.add_argument("--planner-seed", type=int, default=0, help="sampling-noise seed of learned planners")


def _options(args: argparse.Namespace) -> Dict[str, str]:
    options = {"checkpoint_format": args.checkpoint_format, "seed": str(args.planner_seed)}
    if args.checkpoint is not None:
        options["checkpoint"] = str(args.checkpoint)
    return options


def add_simulate_parser(subparsers: Any) -> None:
    """Register ``flowdrive simulate``."""
    parser = subparsers.add_parser(
        "simulate",
        help="closed-loop simulation of a planner on a synthetic suite, with the nuPlan closed-loop score",
        description="Run every scenario of the suite in closed loop (15 s at 0.1 s, LQR + bicycle tracking) and "
        "print the nuPlan closed-loop score per scenario type.",
    )
    parser.add_argument(
        "--planner",
        default="expert",
        help="expert | idm | constant_velocity | flowdrive | flowdrive_star | module:factory",
    )
    parser.add_argument("--suite", default="synthetic-val", help="suite name (config/suite/*.yaml)")
    parser.add_argument("--per-type", type=int, default=None, help="only the first N scenarios of each type")
    parser.add_argument("--types", default=None, help="only these comma-separated scenario types")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--reactive", dest="reactive", action="store_true", default=None, help="IDM agents (CLS-R)")
    mode.add_argument("--non-reactive", dest="reactive", action="store_false", help="log replay (CLS-NR)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    _planner_options(parser)
    parser.add_argument("--output", type=Path, default=None, help="write the results as JSON here")
    parser.add_argument("--per-scenario", action="store_true", help="also print every scenario")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    """Handler of ``flowdrive simulate``."""
    from flowdrive_planner.simulation.suite import format_tables, load_suite, run_suite, write_results

    only = None if args.types is None else [name.strip() for name in args.types.split(",") if name.strip()]
    cases, reactive = load_suite(args.suite, args.per_type, only)
    if args.reactive is not None:
        reactive = bool(args.reactive)
    tic = time.perf_counter()
    scores = run_suite(cases, args.planner, reactive, args.workers, not args.no_progress, _options(args))
    elapsed = time.perf_counter() - tic
    mode = "reactive" if reactive else "non-reactive"
    print(f"{args.planner} on {args.suite} ({len(cases)} scenarios, {mode}, {elapsed:.1f} s)")
    print(format_tables(scores, per_scenario=args.per_scenario))
    if args.output is not None:
        write_results(
            args.output,
            scores,
            {
                "planner": args.planner,
                "suite": args.suite,
                "reactive": reactive,
                "scenarios": len(cases),
                "seconds": round(elapsed, 1),
            },
        )
    return 0


def add_render_parser(subparsers: Any) -> None:
    """Register ``flowdrive render``."""
    parser = subparsers.add_parser(
        "render",
        help="top-down PNG of a synthetic scenario (lanes, lights, agents, ego, plan)",
        description="Render a scenario at a given time. Without --planner the plan drawn is the expert's logged "
        "4 s future; with --planner the scenario is simulated in closed loop up to that time and the planner's "
        "trajectory (and candidates, if it returns any) is drawn.",
    )
    parser.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    parser.add_argument("--type", dest="scenario_type", default=None, help="scenario type (default: drawn)")
    parser.add_argument("--time", type=float, default=0.0, help="scenario time [s] in [0, 14.9] (default 0)")
    parser.add_argument("--planner", default=None, help="simulate this planner up to --time and draw its plan")
    parser.add_argument("--reactive", action="store_true", help="IDM agents when simulating")
    _planner_options(parser)
    parser.add_argument("--radius", type=float, default=50.0, help="half width of the view [m] (default 50)")
    parser.add_argument("--output", type=Path, default=Path("scenario.png"), help="PNG path (default scenario.png)")
    parser.set_defaults(func=run_render)


def run_render(args: argparse.Namespace) -> int:
    """Handler of ``flowdrive render``."""
    from flowdrive_planner.render import render_scene
    from flowdrive_planner.simulation.baselines import make_planner
    from flowdrive_planner.simulation.closed_loop import SimulationConfig, run_scenario, scene_at
    from flowdrive_planner.synthetic.scenarios import generate_scenario

    if not 0.0 <= args.time < 15.0:
        raise ValueError(f"--time: expected a scenario time in [0, 15) s, got {args.time}")
    scenario = generate_scenario(args.seed, args.scenario_type)
    step = round(args.time / 0.1)
    title = f"{scenario.scenario_type} seed {args.seed}"
    if args.planner is None:
        index = scenario.start_index + step
        scene = scenario.scene_at(index)
        plan, candidates = scenario.ego[index : index + 41, :3], None
        title += " (log, expert future)"
    else:
        config = SimulationConfig(reactive=args.reactive, steps=step + 1, record_plans=True)
        result = run_scenario(scenario, make_planner(args.planner, scenario, _options(args)), config)
        scene = scene_at(result, scenario, step)
        plan, candidates = result.plans[step].poses, result.plans[step].candidates
        title += f" ({args.planner})"
    path = render_scene(
        args.output, scene, network=scenario.network, plan=plan, candidates=candidates, title=title, radius=args.radius
    )
    print(f"wrote {path}")
    return 0
