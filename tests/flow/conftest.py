"""Toy contexts and velocity fields for the closed-form flow tests (no network needed)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Tuple

import pytest
import torch

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.model import FlowDriveNet, ModelConfig, SceneContext


@dataclass
class ToyContext:
    """Stands in for ``SceneContext``: a per-scene target trajectory plus the ego fields guidance reads."""

    target: torch.Tensor  # [B, T, D]
    ego_state: torch.Tensor  # [B, 10] raw
    ego_pose: torch.Tensor  # [B, 4] normalized

    @property
    def batch_size(self) -> int:
        return int(self.target.shape[0])

    def repeat_interleave(self, repeats: int) -> ToyContext:
        return ToyContext(
            *(value.repeat_interleave(repeats, dim=0) for value in (self.target, self.ego_state, self.ego_pose))
        )


def toy_velocity(x: torch.Tensor, t: torch.Tensor, context: ToyContext) -> torch.Tensor:
    """Depends on x, t and the context through +, *, / only (bit-identical per row whatever the batch size)."""
    tt = t[:, None, None]
    return (context.target - x) / (1.0 - tt) + 0.25 * x * x * tt


def make_toy_context(batch: int, seed: int = 0, speed: float = 0.0) -> ToyContext:
    generator = torch.Generator().manual_seed(seed)
    target = torch.randn(batch, 40, 4, generator=generator)
    ego_state = torch.zeros(batch, 10)
    ego_state[:, 2] = 1.0
    ego_state[:, 4] = speed
    ego_pose = torch.tensor([[-0.5, 0.0, 1.0, 0.0]]).repeat(batch, 1)
    return ToyContext(target, ego_state, ego_pose)


@pytest.fixture
def context_factory() -> Callable[..., ToyContext]:
    return make_toy_context


@pytest.fixture
def velocity() -> Callable[[torch.Tensor, torch.Tensor, ToyContext], torch.Tensor]:
    return toy_velocity


def random_network_features(batch: int, seed: int = 0) -> FlowDriveFeatures:
    """Raw features with a few valid rows of random values (the rest padding), for network-level sampling tests."""
    generator = torch.Generator().manual_seed(seed)
    ego = torch.zeros(batch, 10)
    ego[:, 2], ego[:, 4] = 1.0, 8.0
    agents = torch.zeros(batch, 32, 21, 11)
    agents[:, :4] = torch.randn(batch, 4, 21, 11, generator=generator)
    statics = torch.zeros(batch, 5, 10)
    statics[:, :1] = torch.randn(batch, 1, 10, generator=generator)
    lanes = torch.zeros(batch, 70, 20, 12)
    lanes[:, :10] = torch.randn(batch, 10, 20, 12, generator=generator)
    limit = torch.zeros(batch, 70, 1)
    limit[:, :10] = 10.0
    route = (limit > 0).long()
    return FlowDriveFeatures(
        ego,
        agents,
        statics,
        lanes,
        limit,
        limit > 0,
        route,
        torch.zeros(batch, 25, 20, 12),
        torch.zeros(batch, 25, 1),
        torch.zeros(batch, 25, 1, dtype=torch.bool),
    )


@pytest.fixture(scope="module")
def tiny_scene() -> Tuple[FlowDriveNet, SceneContext]:
    """A small random-weight FlowDriveNet (eval mode) and the context of 2 encoded scenes."""
    config = ModelConfig(
        hidden_dim=32,
        num_heads=2,
        encoder_depth=1,
        decoder_depth=1,
        mixer_token_dim=16,
        mixer_channel_dim=32,
        time_frequency_dim=64,
        dropout=0.0,
        drop_path=0.0,
    )
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        net = FlowDriveNet(config).eval()
    with torch.no_grad():
        context = net.encode(random_network_features(2))
    return net, context
