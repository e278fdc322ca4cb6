"""Scene and network factories for the model tests (raw-unit features with realistic padding)."""

from __future__ import annotations

import functools
from typing import Optional

import numpy as np
import torch

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.model import FlowDriveNet, ModelConfig


def random_scene(
    seed: int, num_agents: int = 12, num_static: int = 3, num_lanes: int = 30, first_agent: bool = True
) -> FlowDriveFeatures:
    """One unbatched scene in raw units: valid elements first, zero padding after; some agents miss early frames,
    some lanes have padded trailing points. ``first_agent=False`` empties neighbour slot 0."""
    rng = np.random.default_rng(seed)
    ego = np.zeros(10, np.float32)
    ego[2], ego[4], ego[6] = 1.0, rng.uniform(0, 15), rng.normal(0, 1)  # cos, vx [m/s], ax [m/s^2]

    agents = np.zeros((32, 21, 11), np.float32)
    for i in range(num_agents):
        heading = rng.uniform(-np.pi, np.pi)
        start = rng.uniform(-40, 40, 2)
        speed = rng.uniform(0, 12)
        steps = np.arange(21)[:, None] * 0.1 * speed * np.array([np.cos(heading), np.sin(heading)])
        first_frame = int(rng.integers(0, 6))
        agents[i, first_frame:, 0:2] = (start + steps)[first_frame:]
        agents[i, first_frame:, 2:6] = (
            np.cos(heading),
            np.sin(heading),
            speed * np.cos(heading),
            speed * np.sin(heading),
        )
        agents[i, first_frame:, 6:8] = (rng.uniform(1.5, 2.5), rng.uniform(3.5, 6.0))
        agents[i, first_frame:, 8 + int(rng.integers(0, 3))] = 1.0
    if not first_agent:
        agents[0] = 0.0

    statics = np.zeros((5, 10), np.float32)
    for i in range(num_static):
        heading = rng.uniform(-np.pi, np.pi)
        statics[i, :6] = (*rng.uniform(-30, 30, 2), np.cos(heading), np.sin(heading), *rng.uniform(0.3, 2, 2))
        statics[i, 6 + int(rng.integers(0, 4))] = 1.0

    lanes = np.zeros((70, 20, 12), np.float32)
    for i in range(num_lanes):
        heading = rng.uniform(-np.pi, np.pi)
        direction = np.array([np.cos(heading), np.sin(heading)])
        centre = rng.uniform(-60, 60, 2) + np.arange(20)[:, None] * 2.0 * direction
        points = 20 if i % 4 else int(rng.integers(11, 20))  # some lanes with padded trailing points
        left = np.array([-direction[1], direction[0]]) * 1.75
        lanes[i, :points, 0:2] = centre[:points]
        lanes[i, : points - 1, 2:4] = 2.0 * direction
        lanes[i, :points, 4:6] = left
        lanes[i, :points, 6:8] = -left
        lanes[i, :points, 8 + int(rng.integers(0, 4))] = 1.0
    speed_limit = np.zeros((70, 1), np.float32)
    has_limit = np.zeros((70, 1), bool)
    has_limit[:num_lanes, 0] = rng.uniform(size=num_lanes) > 0.4
    speed_limit[has_limit] = rng.uniform(8, 25, size=int(has_limit.sum()))
    is_route = np.zeros((70, 1), np.int64)
    is_route[:num_lanes, 0] = rng.uniform(size=num_lanes) > 0.5
    return FlowDriveFeatures.from_official_dict(
        {
            "ego_current_state": ego,
            "neighbor_agents_past": agents,
            "static_objects": statics,
            "lanes": lanes,
            "lanes_speed_limit": speed_limit,
            "lanes_has_speed_limit": has_limit,
            "lanes_is_route": is_route,
        }
    )


def scene_batch(seeds: range, **kwargs: object) -> FlowDriveFeatures:
    """Scenes of different sizes (agents, statics, lanes vary with the seed) collated into one batch."""
    scenes = [
        random_scene(s, num_agents=3 + 5 * s % 30, num_static=s % 6, num_lanes=10 + 13 * s % 60, **kwargs)
        for s in seeds
    ]  # type: ignore[arg-type]
    return FlowDriveFeatures.collate(scenes)


def make_net(seed: int = 0, config: Optional[ModelConfig] = None) -> FlowDriveNet:
    """A randomly initialised network in eval mode (seeded without touching the global RNG state)."""
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        net = FlowDriveNet(config)
        # perturb so that zero-initialised pieces (biases, optional embeddings) also matter in the tests
        with torch.no_grad():
            for parameter in net.parameters():
                parameter.add_(0.02 * torch.randn_like(parameter))
    return net.eval()


@functools.cache
def shared_net(seed: int = 0, config: Optional[ModelConfig] = None) -> FlowDriveNet:
    """:func:`make_net`, built once per process (read-only use: do not train or modify it)."""
    return make_net(seed, config)
