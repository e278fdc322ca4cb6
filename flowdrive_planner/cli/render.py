"""``flowdrive render``: a top-down PNG of a scenario of the embedded world at a given time."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flowdrive_planner.cli.planner_arguments import add_planner_arguments, planner_options

__all__ = ["register"]


def register(subparsers: Any) -> None:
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
    add_planner_arguments(parser)
    parser.add_argument("--radius", type=float, default=50.0, help="half width of the view [m] (default 50)")
    parser.add_argument("--output", type=Path, default=Path("scenario.png"), help="PNG path (default scenario.png)")
    parser.set_defaults(func=_render)


def _render(args: argparse.Namespace) -> int:
    from flowdrive_planner.world.render import render_scene
    from flowdrive_planner.world.simulation.baselines import make_planner
    from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario, scene_at
    from flowdrive_planner.world.synthetic.scenarios import generate_scenario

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
        result = run_scenario(scenario, make_planner(args.planner, scenario, planner_options(args)), config)
        scene = scene_at(result, scenario, step)
        plan, candidates = result.plans[step].poses, result.plans[step].candidates
        title += f" ({args.planner})"
    path = render_scene(
        args.output,
        scene,
        road_network=scenario.road_network,
        plan=plan,
        candidates=candidates,
        title=title,
        radius=args.radius,
    )
    print(f"wrote {path}")
    return 0
