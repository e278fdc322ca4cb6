"""Median time to score (and to re-simulate) 30 candidates x 41 poses with 50 agents and 50 lanes.

Usage: ``python benchmarks/scorer.py [--repeats 50] [--fixtures]``. The synthetic scene is a 10-lane road cut into
5 segments (50 lane polygons of 0.5 m vertex spacing, alternating directions), 50 vehicles driving along their
lanes around ego, and 30 candidates (5 lateral offsets x 6 speed profiles) tracked from the ego state.
"""

from __future__ import annotations

import argparse
import time
from functools import partial
from typing import Callable, List, Tuple

import numpy as np
from shapely.geometry import Polygon

from flowdrive_planner.scoring import DrivableArea, ObstacleForecast, ScorerConfig, ScoringContext, score_candidates
from flowdrive_planner.scoring.tracker import simulate
from flowdrive_planner.state_index import StateIndex

LANE_WIDTH = 3.5  # [m]
DT = 0.1  # [s]


def _lane_polygon(x_start: float, x_end: float, y_low: float) -> Polygon:
    xs = np.arange(x_start, x_end + 1e-9, 0.5)
    lower = np.stack([xs, np.full_like(xs, y_low)], axis=-1)
    upper = np.stack([xs[::-1], np.full_like(xs, y_low + LANE_WIDTH)], axis=-1)
    return Polygon(np.concatenate([lower, upper]))


def build_scene(
    num_agents: int = 50, num_lanes: int = 50, num_candidates: int = 30, seed: int = 0
) -> Tuple[np.ndarray, np.ndarray, ScoringContext]:
    """Reference poses ``[K, 41, 3]``, simulated states ``[K, 41, 11]`` and the context of a synthetic scene."""
    rng = np.random.default_rng(seed)
    lanes_across, segments = 10, max(num_lanes // 10, 1)
    edges = np.linspace(-60.0, 90.0, segments + 1)
    polygons, on_route = [], []
    for lane in range(lanes_across):
        for segment in range(segments):
            polygons.append(_lane_polygon(edges[segment], edges[segment + 1], (lane - 5) * LANE_WIDTH))
            on_route.append(lane == 4)
    drivable = DrivableArea(
        ids=tuple(f"lane_{i}" for i in range(len(polygons))),
        polygons=tuple(polygons),
        on_route=np.array(on_route),
        speed_limit_mps=np.full(len(polygons), 13.4),
    )
    lane_index = rng.integers(0, lanes_across, num_agents)
    direction = np.where(lane_index < 5, 1.0, -1.0)
    x = rng.uniform(-50.0, 50.0, num_agents)
    y = (lane_index - 5 + 0.5) * LANE_WIDTH + rng.normal(0.0, 0.2, num_agents)
    speed = rng.uniform(0.0, 12.0, num_agents) * direction
    half = np.array([[2.4, 1.0], [-2.4, 1.0], [-2.4, -1.0], [2.4, -1.0]])
    base = np.stack([x, y], axis=-1)[:, None] + half[None]  # [M, 4, 2]
    hold = np.floor(np.arange(50) / 2.0) * 2.0 * DT  # PDM holds each map for two steps
    corners = base[None] + hold[:, None, None, None] * np.stack([speed, np.zeros_like(speed)], -1)[None, :, None]
    obstacles = ObstacleForecast(
        tokens=tuple(f"agent_{i}" for i in range(num_agents)),
        corners=corners,
        is_agent=np.ones(num_agents, bool),
        is_stopped=np.abs(speed) <= 0.05,
        types=("VEHICLE",) * num_agents,
    )
    ego = np.zeros(11)
    ego[StateIndex.Y] = -0.5 * LANE_WIDTH
    ego[StateIndex.VELOCITY_X] = 8.0
    times = np.arange(41) * DT
    offsets = np.linspace(-2.0, 2.0, 5)
    accelerations = np.linspace(-3.0, 1.5, 6)
    poses = []
    for offset in offsets:
        for accel in accelerations:
            speed_profile = np.maximum(8.0 + accel * times, 0.0)
            along = np.concatenate([[0.0], np.cumsum(speed_profile[:-1] * DT)])
            lateral = ego[StateIndex.Y] + offset * np.clip(times / 2.0, 0.0, 1.0)
            heading = np.arctan2(np.gradient(lateral), np.maximum(np.gradient(along), 1e-3))
            poses.append(np.stack([along, lateral, heading], axis=-1))
    reference = np.stack(poses)[:num_candidates]
    context = ScoringContext(
        ego_state=ego,
        obstacles=obstacles,
        drivable_area=drivable,
        centerline=np.array([[-60.0, -0.5 * LANE_WIDTH], [90.0, -0.5 * LANE_WIDTH]]),
        dt=DT,
    )
    states = simulate(reference, ego, context.vehicle, DT)
    return reference, states, context


def _median_ms(function: Callable[[], object], repeats: int) -> float:
    function()  # warm-up (caches, lazy imports)
    times: List[float] = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--fixtures", action="store_true", help="also time the four PDM parity fixtures")
    args = parser.parse_args()
    reference, states, context = build_scene()
    for mode in ("pdm_compat", "default"):
        config = ScorerConfig(mode=mode)
        result = score_candidates(states, context, config)
        elapsed = _median_ms(partial(score_candidates, states, context, config), args.repeats)
        colliding = int((result.metrics.no_at_fault_collision < 1).sum())
        print(
            f"score  30 x 41, 50 agents, 50 lanes, mode={mode:<10}: {elapsed:7.2f} ms median "
            f"(best {result.best_index}, {colliding} colliding)"
        )
    elapsed = _median_ms(partial(simulate, reference, context.ego_state, context.vehicle, DT), args.repeats)
    print(f"track  30 x 41 (LQR + bicycle)                        : {elapsed:7.2f} ms median")
    if args.fixtures:
        from flowdrive_planner.scoring.pdm_fixture import FIXTURE_NAMES, load_pdm_fixture

        compat = ScorerConfig(mode="pdm_compat")
        for name in FIXTURE_NAMES:
            fixture = load_pdm_fixture(name)
            elapsed = _median_ms(
                partial(score_candidates, fixture.simulated_states, fixture.context, compat), args.repeats
            )
            print(f"score  fixture {name:<16}                        : {elapsed:7.2f} ms median")


if __name__ == "__main__":
    main()
