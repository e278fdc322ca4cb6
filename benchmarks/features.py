"""Time :func:`flowdrive_planner.features.build_features` on a random scene (100 agents, 200 lanes within 100 m).

Usage: ``python benchmarks/features.py [--calls 200] [--agents 100] [--lanes 200] [--seed 0]``. Prints the time of
the first call (which also fills the per-map resampling cache) and the median / 90th percentile of the following
calls in milliseconds.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import List

import numpy as np

from flowdrive_planner.features import FeatureConfig, build_features
from flowdrive_planner.scene import (
    AgentTracks,
    EgoState,
    Lane,
    MapView,
    Scene,
    StaticObjects,
    TrafficLights,
    TrafficLightStatus,
)


def random_scene(num_agents: int, num_lanes: int, seed: int, frames: int = 21) -> Scene:
    """A scene around an ego at (1000 m, -500 m): agents and lanes (30-60 vertices each) all within 100 m."""
    rng = np.random.default_rng(seed)
    origin = np.array([1000.0, -500.0])
    heading = 0.3
    ego_poses = np.zeros((frames, 3))
    ego_poses[:, 0] = origin[0] - (frames - 1 - np.arange(frames)) * 0.8
    ego_poses[:, 1] = origin[1]
    ego_poses[:, 2] = heading + np.linspace(-0.05, 0.0, frames)
    ego = EgoState(np.arange(frames) * 0.1, ego_poses, np.tile([8.0, 0.0], (frames, 1)), np.zeros((frames, 2)))

    positions = origin + rng.uniform(-90.0, 90.0, (num_agents, 1, 2)) + np.linspace(-2.0, 0.0, frames)[:, None]
    poses = np.concatenate([positions, rng.uniform(-np.pi, np.pi, (num_agents, frames, 1))], -1)
    agents = AgentTracks(
        track_ids=tuple(f"agent{i}" for i in range(num_agents)),
        types=rng.choice([0, 0, 0, 1, 2], num_agents),
        poses=poses,
        velocities=rng.normal(0.0, 5.0, (num_agents, frames, 2)),
        sizes=np.tile([2.0, 4.5], (num_agents, frames, 1)),
        valid=rng.random((num_agents, frames)) < 0.9,
    )
    static_poses = np.concatenate([origin + rng.uniform(-50.0, 50.0, (20, 2)), rng.uniform(-np.pi, np.pi, (20, 1))], -1)
    statics = StaticObjects(rng.integers(0, 4, 20), static_poses, np.ones((20, 2)))

    lanes: List[Lane] = []
    for index in range(num_lanes):
        points = int(rng.integers(30, 61))
        start = origin + rng.uniform(-70.0, 70.0, 2)
        direction = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.normal(0.0, 0.02, points))
        centre = start + np.cumsum(np.stack([np.cos(direction), np.sin(direction)], -1) * 0.5, axis=0)
        normal = np.stack([-np.sin(direction), np.cos(direction)], -1) * 1.75
        limit = None if index % 4 == 0 else 13.9
        lanes.append(Lane(f"lane{index}", centre, centre + normal, centre - normal, f"rb{index // 3}", limit))
    lights = TrafficLights({f"lane{i}": TrafficLightStatus(i % 4) for i in range(0, num_lanes, 2)})
    route = tuple(f"rb{i}" for i in range(0, num_lanes // 3, 2))
    return Scene(ego, agents, statics, MapView(tuple(lanes)), lights, route)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--calls", type=int, default=200, help="timed calls after the first one (>= 50)")
    parser.add_argument("--agents", type=int, default=100)
    parser.add_argument("--lanes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.calls < 50:
        parser.error("--calls: expected >= 50")

    scene = random_scene(args.agents, args.lanes, args.seed)
    config = FeatureConfig()
    in_range = scene.map.lanes_within(scene.ego.pose[:2], config.map_radius).shape[0]
    start = time.perf_counter()
    build_features(scene, config)
    first_ms = (time.perf_counter() - start) * 1e3
    timings = []
    for _ in range(args.calls):
        start = time.perf_counter()
        build_features(scene, config)
        timings.append((time.perf_counter() - start) * 1e3)
    timings.sort()
    print(f"build_features: {args.agents} agents, {in_range}/{args.lanes} lanes in range, {args.calls} calls")
    print(f"  first call (fills the resampling cache): {first_ms:.2f} ms")
    print(
        f"  median {statistics.median(timings):.3f} ms, p90 {timings[int(0.9 * len(timings))]:.3f} ms, "
        f"min {timings[0]:.3f} ms"
    )


if __name__ == "__main__":
    main()
