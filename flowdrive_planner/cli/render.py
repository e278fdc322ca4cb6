"""``flowdrive render``: a top-down PNG of a scenario of the embedded world at a given time, from the log, from a
fresh closed-loop run or from a recorded run (``--record``, no simulation)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flowdrive_planner.cli.planner_arguments import add_planner_arguments, planner_options

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Register ``flowdrive render``."""
    from flowdrive_planner.world.synthetic.map_styles import map_style_names

    parser = subparsers.add_parser(
        "render",
        help="top-down PNG of a synthetic scenario (lanes, lights, agents, ego, plan)",
        description="Render a scenario at a given time. Without --planner the plan drawn is the expert's logged "
        "4 s future; with --planner the scenario is simulated in closed loop up to that time and the planner's "
        "trajectory (and candidates, if it returns any) is drawn. With --record DIR the frame of a run recorded by "
        "`flowdrive simulate --record DIR` is drawn without simulating: its plan, the candidates coloured by score "
        "and the infractions so far.",
    )
    parser.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    parser.add_argument("--type", dest="scenario_type", default=None, help="scenario type (default: drawn)")
    parser.add_argument(
        "--map-style",
        default="standard",
        metavar="NAME",
        help="map style of the scenario: " + " | ".join(map_style_names()) + " (default standard)",
    )
    parser.add_argument("--time", type=float, default=0.0, help="scenario time [s] in [0, 14.9] (default 0)")
    parser.add_argument("--planner", default=None, help="simulate this planner up to --time and draw its plan")
    parser.add_argument("--reactive", action="store_true", help="IDM agents when simulating")
    parser.add_argument("--record", type=Path, default=None, metavar="DIR", help="draw a frame of a recorded run")
    parser.add_argument("--token", default=None, help="with --record: the scenario (default: DIR's only record)")
    add_planner_arguments(parser)
    parser.add_argument("--radius", type=float, default=50.0, help="half width of the view [m] (default 50)")
    parser.add_argument("--output", type=Path, default=Path("scenario.png"), help="PNG path (default scenario.png)")
    parser.set_defaults(func=_render)


def _render(args: argparse.Namespace) -> int:
    from flowdrive_planner.world.render import render_scene
    from flowdrive_planner.world.simulation.baselines import make_planner
    from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario, scene_at
    from flowdrive_planner.world.synthetic.scenarios import generate_scenario

    if args.record is not None:
        return _render_record(args)
    if args.token is not None:
        raise ValueError("--token needs --record DIR")
    if not 0.0 <= args.time < 15.0:
        raise ValueError(f"--time: expected a scenario time in [0, 15) s, got {args.time}")
    scenario = generate_scenario(args.seed, args.scenario_type, args.map_style)
    step = round(args.time / 0.1)
    title = f"{scenario.scenario_type} seed {args.seed}"
    if scenario.map_style != "standard":
        title += f" ({scenario.map_style} map style)"
    if args.planner is None:
        index = scenario.start_index + step
        scene = scenario.scene_at(index)
        plan, candidates, scores = scenario.ego[index : index + 41, :3], None, None
        title += " (log, expert future)"
    else:
        config = SimulationConfig(reactive=args.reactive, steps=step + 1, record_plans=True)
        result = run_scenario(scenario, make_planner(args.planner, scenario, planner_options(args)), config)
        scene = scene_at(result, scenario, step)
        chosen = result.plans[step]
        plan, candidates, scores = chosen.poses, chosen.candidates, chosen.candidate_scores
        title += f" ({args.planner})"
    path = render_scene(
        args.output,
        scene,
        road_network=scenario.road_network,
        plan=plan,
        candidates=candidates,
        candidate_scores=scores,
        title=title,
        radius=args.radius,
    )
    print(f"wrote {path}")
    return 0


def _render_record(args: argparse.Namespace) -> int:
    from flowdrive_planner.world.replay import draw_record_frame, load_record, record_scenario

    if args.planner is not None:
        raise ValueError("--planner: a recorded run has its planner; give --record or --planner, not both")
    if args.map_style != "standard":
        raise ValueError("--map-style: a recorded run has its map style; give --record or --map-style, not both")
    record = load_record(args.record, args.token)
    step = record.step_of(args.time)
    figure = draw_record_frame(record, record_scenario(record), step, radius=args.radius)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.output, dpi=110, bbox_inches="tight")
    print(f"wrote {args.output}")
    return 0
