"""Shared builders for the training tests: raw feature batches with padding, futures, a tiny network config."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Dict

import numpy as np
import torch

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.model.config import ModelConfig

TINY = ModelConfig(
    hidden_dim=32,
    num_heads=2,
    encoder_depth=1,
    decoder_depth=1,
    mixer_token_dim=16,
    mixer_channel_dim=32,
    time_frequency_dim=32,
)


def random_features(batch: int, generator: torch.Generator, speed: float = 8.0) -> FlowDriveFeatures:
    """Raw features: ego at the origin moving at ``speed`` m/s; 5 agents, 2 static objects and 10 lanes per scene
    (the other rows all-zero padding); agent 1 misses its 5 oldest frames (zero rows inside a valid agent)."""

    def uniform(*shape: int, low: float, high: float) -> torch.Tensor:
        return low + (high - low) * torch.rand(*shape, generator=generator)

    ego = torch.zeros(batch, 10)
    ego[:, 2], ego[:, 4], ego[:, 5] = 1.0, speed, uniform(batch, low=-0.3, high=0.3)
    ego[:, 6], ego[:, 7], ego[:, 9] = uniform(batch, low=-1, high=1), 0.1, uniform(batch, low=-0.2, high=0.2)
    agents = torch.zeros(batch, 32, 21, 11)
    heading = uniform(batch, 5, 21, low=-math.pi, high=math.pi)
    agents[:, :5, :, 0] = uniform(batch, 5, 21, low=-40.0, high=40.0)
    agents[:, :5, :, 1] = uniform(batch, 5, 21, low=-20.0, high=20.0)
    agents[:, :5, :, 2], agents[:, :5, :, 3] = heading.cos(), heading.sin()
    agents[:, :5, :, 4:6] = uniform(batch, 5, 21, 2, low=-10.0, high=10.0)
    agents[:, :5, :, 6:9] = torch.tensor([2.0, 4.5, 1.0])
    agents[:, 1, :5] = 0.0
    statics = torch.zeros(batch, 5, 10)
    statics[:, :2, :2] = uniform(batch, 2, 2, low=-20.0, high=20.0)
    angle = uniform(batch, 2, low=-3.0, high=3.0)
    statics[:, :2, 2], statics[:, :2, 3], statics[:, :2, 4:6], statics[:, :2, 8] = angle.cos(), angle.sin(), 0.5, 1.0
    lanes = torch.zeros(batch, 70, 20, 12)
    arc = torch.linspace(0.0, 38.0, 20)
    lanes[:, :10, :, 0] = uniform(batch, 10, 1, low=-50.0, high=10.0) + arc
    lanes[:, :10, :, 1] = uniform(batch, 10, 1, low=-20.0, high=20.0)
    lanes[:, :10, :-1, 2] = 2.0
    lanes[:, :10, :, 5], lanes[:, :10, :, 7], lanes[:, :10, :, 11] = 1.75, -1.75, 1.0
    limit = torch.zeros(batch, 70, 1)
    limit[:, :10] = 13.4
    route = torch.zeros(batch, 70, 1, dtype=torch.int64)
    route[:, :4] = 1
    route_lanes = torch.zeros(batch, 25, 20, 12)
    route_lanes[:, :4] = lanes[:, :4]
    route_limit = torch.zeros(batch, 25, 1)
    route_limit[:, :4] = 13.4
    return FlowDriveFeatures(
        ego, agents, statics, lanes, limit, limit > 0, route, route_lanes, route_limit, route_limit > 0
    )


def arc_future(
    batch: int, speed: torch.Tensor, curvature: torch.Tensor, steps: int = 40, dt: float = 0.1
) -> torch.Tensor:
    """``[B, T, 3]`` constant-speed, constant-curvature futures from the origin (heading 0)."""
    t = torch.arange(1, steps + 1, dtype=torch.float64) * dt
    s = speed.double()[:, None] * t
    k = curvature.double()[:, None]
    small = k.abs() < 1e-9
    safe = torch.where(small, torch.ones_like(k), k)
    x = torch.where(small, s, torch.sin(k * s) / safe)
    y = torch.where(small, 0.5 * k * s**2, (1 - torch.cos(k * s)) / safe)
    return torch.stack([x, y, k * s], dim=-1).float()


def write_official_npz(folder: Path, count: int, seed: int = 0) -> Dict[str, np.ndarray]:
    """``count`` official-format per-scenario files ``scene_{i}.npz`` (raw features, future, 0-d metadata);
    returns the first file's arrays."""
    folder.mkdir(parents=True, exist_ok=True)
    generator = torch.Generator().manual_seed(seed)
    first: Dict[str, np.ndarray] = {}
    for i in range(count):
        arrays = random_features(1, generator)[0].to_official_dict()
        arrays["ego_agent_future"] = arc_future(1, torch.tensor([5.0 + i]), torch.tensor([0.01]))[0].numpy()
        arrays["scenario_type"] = np.array("turn" if i % 2 else "straight")
        arrays["map_name"], arrays["token"] = np.array("us-nv-las-vegas-strip"), np.array(f"token{i}")
        np.savez(folder / f"scene_{i}.npz", **arrays)
        first = first or arrays
    return first
