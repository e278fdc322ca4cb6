"""A tiny FlowDriveNet overfits 8 fixed samples: flow-matching loss < 1e-3 (encoder, decoder and loss wiring).

With a fresh (noise, t) draw every step the loss is bounded below by the conditional variance of the target and
cannot reach 1e-3; so each sample keeps ONE fixed noise and ONE fixed flow time, and the network only has to
memorise 8 velocity fields. It needs ~310 Adam steps (~10 s on one CPU thread; budget 800 steps), well within
60 s; the test asserts the loss, never the time.
"""

from __future__ import annotations

import math

import torch

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.flow.loss import flow_matching_loss
from flowdrive_planner.flow.path import draw_noise, sample_time
from flowdrive_planner.model import FlowDriveNet, ModelConfig

TINY = ModelConfig(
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


def random_features(batch: int, generator: torch.Generator) -> FlowDriveFeatures:
    """Raw features with 16 valid agents, 2 static objects and 35 valid lanes per scene (the rest padding)."""

    def uniform(*shape: int, low: float, high: float) -> torch.Tensor:
        return low + (high - low) * torch.rand(*shape, generator=generator)

    ego = torch.zeros(batch, 10)
    ego[:, 2], ego[:, 4] = 1.0, uniform(batch, low=0.0, high=15.0)
    agents = torch.zeros(batch, 32, 21, 11)
    heading = uniform(batch, 16, 1, low=-math.pi, high=math.pi)
    agents[:, :16, :, 0] = uniform(batch, 16, 1, low=-40.0, high=40.0) + torch.linspace(-2.0, 0.0, 21)
    agents[:, :16, :, 1] = uniform(batch, 16, 1, low=-20.0, high=20.0)
    agents[:, :16, :, 2], agents[:, :16, :, 3] = heading.cos(), heading.sin()
    agents[:, :16, :, 4] = uniform(batch, 16, 1, low=0.0, high=10.0)
    agents[:, :16, :, 6:9] = torch.tensor([2.0, 4.5, 1.0])  # width, length, vehicle
    statics = torch.zeros(batch, 5, 10)
    statics[:, :2, 0], statics[:, :2, 1] = (
        uniform(batch, 2, low=-30.0, high=30.0),
        uniform(batch, 2, low=-9.0, high=9.0),
    )
    statics[:, :2, 2], statics[:, :2, 4:6], statics[:, :2, 8] = 1.0, 0.5, 1.0  # cos, size, traffic cone
    lanes = torch.zeros(batch, 70, 20, 12)
    arc = torch.linspace(0.0, 40.0, 20)
    lanes[:, :35, :, 0] = uniform(batch, 35, 1, low=-50.0, high=10.0) + arc
    lanes[:, :35, :, 1] = uniform(batch, 35, 1, low=-20.0, high=20.0)
    lanes[:, :35, :-1, 2] = arc[1] - arc[0]
    lanes[:, :35, :, 5], lanes[:, :35, :, 7], lanes[:, :35, :, 11] = 1.75, -1.75, 1.0
    limit = torch.zeros(batch, 70, 1)
    limit[:, :35] = 13.4
    route = torch.zeros(batch, 70, 1, dtype=torch.int64)
    route[:, :17] = 1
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


def test_tiny_network_overfits_eight_fixed_samples() -> None:
    generator = torch.Generator().manual_seed(0)
    features = random_features(8, generator)
    targets = 0.5 * torch.randn(8, 40, 4, generator=generator)  # fixed normalized futures
    noise = draw_noise(8, 40, 4, generator)  # one fixed noise per sample ...
    t = sample_time(8, "grid", generator)  # ... and one fixed flow time
    with torch.random.fork_rng(devices=[]):  # deterministic initial weights without touching the global RNG
        torch.manual_seed(0)
        net = FlowDriveNet(TINY)
    optimizer = torch.optim.Adam(net.parameters(), lr=3e-3)
    initial = loss = float("inf")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny ops: one thread is nearly as fast and immune to a busy, shared 2-core machine
    try:
        for step in range(800):
            value = flow_matching_loss(net, net.encode(features), targets, noise=noise, t=t)
            loss = float(value.detach())
            if step == 0:
                initial = loss
            if loss < 1e-3:
                break
            optimizer.zero_grad()
            value.backward()
            optimizer.step()
    finally:
        torch.set_num_threads(threads)
    assert initial > 0.5  # the task is not trivially solved at initialisation
    assert loss < 1e-3, f"flow loss after {step + 1} steps: {loss:.2e}"
