"""Median wall time of one full planning step (FlowDrive* and FlowDrive), per recipe step.

Default (official-size) network with random weights, CPU, ``torch.set_num_threads(--threads)``; the scene is a
5-lane one-way road cut into 10 roadblocks (50 lanes, all on the route) with 50 vehicles around ego and 5 cones.
Each mode runs ``--warmup`` untimed steps, then ``--repeats`` timed ones with a fresh seeded generator each.

    PYTHONPATH=. .venv/bin/python benchmarks/planner_step.py [--repeats 15] [--warmup 3] [--threads 2]
        [--candidate-mode independent|branching]

The ``score`` row is the scorer alone (scoring context + LQR/bicycle re-simulation + metrics) on the step's 30
post-processed candidates; random-weight candidates are not realistic trajectories, so it is indicative only.
"""

from __future__ import annotations

import argparse
import statistics
from typing import Dict, List

import numpy as np
import torch

from flowdrive_planner.model import FlowDriveNet
from flowdrive_planner.planning import CoreConfig, FlowDriveCore, SamplingConfig
from flowdrive_planner.planning.stages import CORE_STAGES
from flowdrive_planner.scene import AgentTracks, AgentType, EgoState, Lane, MapView, Scene, StaticObjects

LANE_WIDTH = 3.5  # [m]
SEGMENT_M = 20.0  # [m]
HISTORY = 21  # frames
STEPS = (*CORE_STAGES, "total")


def _line(xs: np.ndarray, y: float) -> np.ndarray:
    return np.stack([xs, np.full_like(xs, y)], axis=-1)


def build_scene(num_agents: int = 50, lanes_across: int = 5, segments: int = 10, seed: int = 0) -> Scene:
    """The benchmark scene (global frame; ego at the origin in the middle lane at 8 m/s)."""
    rng = np.random.default_rng(seed)
    lanes: List[Lane] = []
    for segment in range(segments):
        x0 = -60.0 + segment * SEGMENT_M
        xs = np.arange(x0, x0 + SEGMENT_M + 1e-9, 1.0)
        for lane in range(lanes_across):
            low = (lane - lanes_across // 2 - 0.5) * LANE_WIDTH
            lanes.append(
                Lane(
                    id=f"l{segment}_{lane}",
                    centerline=_line(xs, low + LANE_WIDTH / 2),
                    left_boundary=_line(xs, low + LANE_WIDTH),
                    right_boundary=_line(xs, low),
                    roadblock_id=f"rb{segment}",
                    speed_limit_mps=13.4,
                    successors=(f"l{segment + 1}_{lane}",) if segment + 1 < segments else (),
                    predecessors=(f"l{segment - 1}_{lane}",) if segment else (),
                )
            )
    times = np.arange(-(HISTORY - 1), 1) * 0.1
    ego = EgoState(
        time_s=times,
        rear_axle=np.stack([8.0 * times, np.zeros(HISTORY), np.zeros(HISTORY)], axis=-1),
        velocity=np.tile([8.0, 0.0], (HISTORY, 1)),
        acceleration=np.zeros((HISTORY, 2)),
    )
    lane_index = rng.integers(0, lanes_across, num_agents)
    x = rng.uniform(-50.0, 50.0, num_agents)
    x[np.abs(x) < 6.0] += 12.0  # keep ego's own footprint free
    y = (lane_index - lanes_across // 2) * LANE_WIDTH + rng.normal(0.0, 0.2, num_agents)
    speed = rng.uniform(0.0, 12.0, num_agents)
    poses = np.stack(
        [x[:, None] + speed[:, None] * times, np.repeat(y[:, None], HISTORY, 1), np.zeros((num_agents, HISTORY))],
        axis=-1,
    )
    velocities = np.stack([np.repeat(speed[:, None], HISTORY, 1), np.zeros((num_agents, HISTORY))], axis=-1)
    agents = AgentTracks(
        tuple(f"agent_{i}" for i in range(num_agents)),
        np.full(num_agents, AgentType.VEHICLE),
        poses,
        velocities,
        np.tile([2.0, 4.8], (num_agents, HISTORY, 1)),
        np.ones((num_agents, HISTORY), dtype=bool),
    )
    cones = StaticObjects(
        np.full(5, 2),
        np.stack([np.linspace(15, 45, 5), np.full(5, 2 * LANE_WIDTH), np.zeros(5)], 1),
        np.full((5, 2), 0.5),
    )
    return Scene(
        ego=ego,
        agents=agents,
        static_objects=cones,
        map=MapView(tuple(lanes)),
        route_roadblock_ids=tuple(f"rb{s}" for s in range(segments)),
    )


def time_mode(core: FlowDriveCore, scene: Scene, repeats: int, warmup: int) -> Dict[str, float]:
    """Median [ms] of every timing key over ``repeats`` steps (after ``warmup``)."""
    samples: Dict[str, List[float]] = {}
    for run in range(warmup + repeats):
        plan = core.plan(scene, torch.Generator().manual_seed(run))
        if plan.fallback:
            print(f"warning: run {run} fell back: {plan.fallback_reason}")
        if run >= warmup:
            for name, value in plan.timings_ms.items():
                samples.setdefault(name, []).append(value)
    return {name: statistics.median(values) for name, values in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--candidate-mode", choices=("independent", "branching"), default="independent")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    scene = build_scene()
    net = FlowDriveNet().eval()  # random weights, official size
    sampling = SamplingConfig(candidate_mode=args.candidate_mode)
    results = {}
    for mode in ("flowdrive_star", "flowdrive"):
        core = FlowDriveCore(net, CoreConfig(mode=mode, sampling=sampling))
        results[mode] = time_mode(core, scene, args.repeats, args.warmup)
    print(
        f"planner step, {len(scene.agents)} agents, {len(scene.map)} lanes, {args.threads} threads, "
        f"sampling {args.candidate_mode}; median of {args.repeats} steps [ms]"
    )
    print(f"{'step':<15}{'FlowDrive* (K=30)':>20}{'FlowDrive (K=1)':>18}")
    for step in STEPS:
        cells = [f"{results[mode][step]:.1f}" if step in results[mode] else "-" for mode in results]
        print(f"{step:<15}{cells[0]:>20}{cells[1]:>18}")


if __name__ == "__main__":
    main()
