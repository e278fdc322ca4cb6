"""Hand-built planning scenes (global frame) and a small random network for the core tests."""

from __future__ import annotations

import functools
from typing import List, Sequence, Tuple

import numpy as np
import torch

from flowdrive_planner.model import FlowDriveNet, ModelConfig
from flowdrive_planner.planning import CoreConfig
from flowdrive_planner.scene import AgentTracks, AgentType, EgoState, Lane, MapView, Scene

LANE_WIDTH = 3.5  # [m]
SEGMENT_LENGTH = 60.0  # [m]
PUBLISHED = CoreConfig.published()  # the published FlowDrive* step (the core unit tests pin it)
HISTORY = 21  # frames (2 s at 0.1 s)


def straight_road(
    segments: int = 3,
    lanes_across: int = 2,
    speed_limit_mps: float = 13.0,
    start_x: float = -30.0,
    point_spacing_m: float = 1.0,
) -> Tuple[Lane, ...]:
    """``lanes_across`` lanes along +x (lane 0 at y in [-3.5, 0], lane 1 above it), cut into ``segments``
    roadblocks ``rb{s}`` of ``SEGMENT_LENGTH`` m with successor links; lane ids ``l{s}_{i}``."""
    result: List[Lane] = []
    for segment in range(segments):
        x0 = start_x + segment * SEGMENT_LENGTH
        xs = np.arange(x0, x0 + SEGMENT_LENGTH + 1e-9, point_spacing_m)
        for lane in range(lanes_across):
            low = (lane - 1) * LANE_WIDTH
            centre = np.stack([xs, np.full_like(xs, low + LANE_WIDTH / 2)], axis=-1)
            result.append(
                Lane(
                    id=f"l{segment}_{lane}",
                    centerline=centre,
                    left_boundary=np.stack([xs, np.full_like(xs, low + LANE_WIDTH)], axis=-1),
                    right_boundary=np.stack([xs, np.full_like(xs, low)], axis=-1),
                    roadblock_id=f"rb{segment}",
                    speed_limit_mps=speed_limit_mps,
                    successors=(f"l{segment + 1}_{lane}",) if segment + 1 < segments else (),
                    predecessors=(f"l{segment - 1}_{lane}",) if segment > 0 else (),
                )
            )
    return tuple(result)


def ego_history(x: float = 0.0, y: float = -LANE_WIDTH / 2, speed: float = 8.0, heading: float = 0.0) -> EgoState:
    """Ego driving at constant ``speed`` [m/s] along ``heading``, now at (x, y), 21 frames."""
    times = np.arange(-(HISTORY - 1), 1) * 0.1
    direction = np.array([np.cos(heading), np.sin(heading)])
    xy = np.array([x, y]) + times[:, None] * speed * direction
    poses = np.concatenate([xy, np.full((HISTORY, 1), heading)], axis=-1)
    velocity = np.tile([speed, 0.0], (HISTORY, 1))
    return EgoState(time_s=times, rear_axle=poses, velocity=velocity, acceleration=np.zeros((HISTORY, 2)))


def vehicles(positions: Sequence[Tuple[float, float, float]]) -> AgentTracks:
    """Vehicles at (x [m], y [m], speed along +x [m/s]) now, with constant-velocity histories."""
    count = len(positions)
    if count == 0:
        return AgentTracks.empty(HISTORY)
    times = np.arange(-(HISTORY - 1), 1) * 0.1
    poses = np.zeros((count, HISTORY, 3))
    velocities = np.zeros((count, HISTORY, 2))
    for index, (x, y, speed) in enumerate(positions):
        poses[index, :, 0] = x + times * speed
        poses[index, :, 1] = y
        velocities[index, :, 0] = speed
    return AgentTracks(
        track_ids=tuple(f"car{index}" for index in range(count)),
        types=np.full(count, AgentType.VEHICLE),
        poses=poses,
        velocities=velocities,
        sizes=np.tile([2.0, 4.8], (count, HISTORY, 1)),
        valid=np.ones((count, HISTORY), dtype=bool),
    )


def lead_vehicle_scene(ego_speed: float = 8.0, lead_gap_m: float = 25.0, lead_speed: float = 5.0) -> Scene:
    """Two-lane straight road along +x (route on every roadblock), ego in lane 0, a lead vehicle ahead."""
    lanes = straight_road()
    lead = vehicles([(lead_gap_m, -LANE_WIDTH / 2, lead_speed)])
    return Scene(
        ego=ego_history(speed=ego_speed),
        agents=lead,
        map=MapView(lanes),
        route_roadblock_ids=("rb0", "rb1", "rb2"),
    )


def small_config() -> ModelConfig:
    """A tiny network with the default feature layout (fast on CPU)."""
    return ModelConfig(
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


@functools.cache
def small_net(seed: int = 0) -> FlowDriveNet:
    """A small random-weight network in eval mode (seeded without touching the global RNG; read-only use)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = FlowDriveNet(small_config())
    return net.eval()
