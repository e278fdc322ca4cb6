"""Cost of a recorded run: record size and the time to draw one frame of it (``flowdrive render --record``).

A constant-velocity run of the first ``--type`` scenario of synthetic-val is recorded with FlowDrive*-shaped
candidates attached to every step (``--candidates`` laterally offset copies of the plan's first 40 poses with 5 cm
of noise, as sampled candidates have, and random scores), so that the record has about the size of a FlowDrive* one
without simulating FlowDrive*. Then the steps of ``flowdrive render --record`` are timed: reading the record,
regenerating the scenario, drawing the frame and writing the PNG (Python start-up and imports not included).

    PYTHONPATH=. python benchmarks/render_record.py [--type following_lane_without_lead] [--time 7.0]
        [--candidates 30]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from flowdrive_planner.world.replay import draw_record_frame, record_scenario
from flowdrive_planner.world.simulation.baselines import make_planner
from flowdrive_planner.world.simulation.closed_loop import SimulationConfig, run_scenario
from flowdrive_planner.world.simulation.record import read_record, record_from_result, write_record
from flowdrive_planner.world.simulation.suite import load_suite
from flowdrive_planner.world.synthetic.scenarios import generate_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--type", default="following_lane_without_lead")
    parser.add_argument("--time", type=float, default=7.0)
    parser.add_argument("--candidates", type=int, default=30)
    args = parser.parse_args()
    cases, _ = load_suite("synthetic-val", 1, [args.type])
    scenario = generate_scenario(cases[0].seed, cases[0].scenario_type)
    result = run_scenario(scenario, make_planner("constant_velocity", scenario), SimulationConfig(record_plans=True))
    rng = np.random.default_rng(0)
    plans = []
    for plan in result.plans:
        poses = plan.poses[1:41]
        normal = np.stack([-np.sin(poses[:, 2]), np.cos(poses[:, 2]), np.zeros(len(poses))], -1)
        offsets = np.linspace(-3.0, 3.0, args.candidates)[:, None, None] * np.linspace(0.0, 1.0, len(poses))[:, None]
        candidates = poses[None] + offsets * normal[None] + rng.normal(0.0, 0.05, (args.candidates, len(poses), 3))
        plans.append(
            dataclasses.replace(plan, candidates=candidates, candidate_scores=rng.uniform(size=args.candidates))
        )
    result = dataclasses.replace(result, plans=tuple(plans))
    with tempfile.TemporaryDirectory() as folder:
        path = write_record(Path(folder) / f"{scenario.token}.npz", record_from_result(result, scenario))
        size = path.stat().st_size
        tic = time.perf_counter()
        record = read_record(path)
        read_s = time.perf_counter() - tic
        tic = time.perf_counter()
        regenerated = record_scenario(record)
        scenario_s = time.perf_counter() - tic
        tic = time.perf_counter()
        figure = draw_record_frame(record, regenerated, record.step_of(args.time))
        figure.canvas.draw()
        draw_s = time.perf_counter() - tic
        tic = time.perf_counter()
        figure.savefig(Path(folder) / "frame.png", dpi=110, bbox_inches="tight")
        save_s = time.perf_counter() - tic
    print(f"record of {record.steps} steps x {args.candidates} candidates: {size / 1e6:.2f} MB")
    print("| read | regenerate scenario | draw | write PNG | total |")
    print("|---|---|---|---|---|")
    total = read_s + scenario_s + draw_s + save_s
    print(f"| {read_s:.2f} s | {scenario_s:.2f} s | {draw_s:.2f} s | {save_s:.2f} s | {total:.2f} s |")


if __name__ == "__main__":
    main()
