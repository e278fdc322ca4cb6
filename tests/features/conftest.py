"""Hand-built and random scenes for the feature tests, exposed through the session fixture ``kit``."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
import pytest

from flowdrive_planner.geometry import local_to_global_points, local_to_global_poses, local_to_global_vectors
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

Pose = Tuple[float, float, float]


def straight_lane(
    lane_id: str,
    start: Sequence[float],
    end: Sequence[float],
    roadblock_id: str = "rb",
    width: float = 3.5,
    num_points: int = 11,
    speed_limit_mps: Optional[float] = None,
) -> Lane:
    """A straight lane from ``start`` to ``end`` [m] with parallel boundaries ``width / 2`` to each side."""
    start_xy, end_xy = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    centre = start_xy + np.linspace(0.0, 1.0, num_points)[:, None] * (end_xy - start_xy)
    direction = (end_xy - start_xy) / np.linalg.norm(end_xy - start_xy)
    left = np.array([-direction[1], direction[0]]) * width / 2
    return Lane(lane_id, centre, centre + left, centre - left, roadblock_id, speed_limit_mps)


def agents(
    poses: Sequence[Pose],
    velocities: Optional[Sequence[Sequence[float]]] = None,
    types: Optional[Sequence[int]] = None,
    sizes: Optional[Sequence[Sequence[float]]] = None,
    num_frames: int = 1,
    valid: Optional[np.ndarray] = None,
) -> AgentTracks:
    """Agents holding the given current state on every one of ``num_frames`` frames (ids "a0", "a1", ...)."""
    count = len(poses)
    pose_array = np.repeat(np.asarray(poses, dtype=float).reshape(count, 1, 3), num_frames, axis=1)
    velocity = np.zeros((count, 2)) if velocities is None else np.asarray(velocities, dtype=float)
    size = np.tile([2.0, 4.5], (count, 1)) if sizes is None else np.asarray(sizes, dtype=float)
    return AgentTracks(
        track_ids=tuple(f"a{i}" for i in range(count)),
        types=np.zeros(count, dtype=int) if types is None else np.asarray(types),
        poses=pose_array,
        velocities=np.repeat(velocity.reshape(count, 1, 2), num_frames, axis=1),
        sizes=np.repeat(size.reshape(count, 1, 2), num_frames, axis=1),
        valid=np.ones((count, num_frames), dtype=bool) if valid is None else valid,
    )


def ego_at(pose: Pose, velocity: Sequence[float] = (0.0, 0.0)) -> EgoState:
    """A one-frame ego history at ``pose``."""
    return EgoState.from_current(np.asarray(pose, dtype=float), np.asarray(velocity, dtype=float))


def _random_lane(rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A curved centreline with its two boundaries (canonical frame), all points within 90 m of the origin."""
    points = int(rng.integers(3, 30))
    length = rng.uniform(5.0, 40.0)
    start = rng.uniform(-45.0, 45.0, 2)
    heading = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.normal(0.0, 0.05, points - 1))
    steps = rng.dirichlet(np.ones(points - 1)) * length  # irregular vertex spacing
    centre = np.concatenate(
        [start[None], start + np.cumsum(steps[:, None] * np.stack([np.cos(heading), np.sin(heading)], -1), axis=0)]
    )
    normal = np.stack([-np.sin(heading), np.cos(heading)], -1)
    normal = np.concatenate([normal[:1], normal])
    half = rng.uniform(1.5, 2.0)
    return centre, centre + half * normal, centre - half * normal


def random_world(seed: int, transform: Pose = (0.0, 0.0, 0.0), num_agents: int = 40, num_lanes: int = 30) -> Scene:
    """A random scene drawn from ``seed`` in a canonical frame and then moved rigidly by ``transform``
    (x [m], y [m], rotation [rad]); the same seed with different transforms gives the same scene seen from
    different world frames. Lanes lie well inside 100 m of the ego (so the radius query is unambiguous) or
    far outside it; the ego history turns and agents have gaps in their 21-frame histories."""
    rng = np.random.default_rng(seed)
    anchor = np.asarray(transform, dtype=float)
    frames = 21

    ego_poses = np.zeros((frames, 3))
    ego_poses[:, 2] = np.cumsum(rng.normal(0.0, 0.03, frames)) + rng.uniform(-np.pi, np.pi)
    ego_poses[:, :2] = rng.normal(0.0, 2.0, 2) + np.cumsum(
        np.stack([np.cos(ego_poses[:, 2]), np.sin(ego_poses[:, 2])], -1), 0
    )
    ego_poses[:, :2] -= ego_poses[-1, :2] - rng.uniform(-3.0, 3.0, 2)
    ego = EgoState(
        time_s=np.arange(frames) * 0.1 + 1000.0,
        rear_axle=local_to_global_poses(ego_poses, anchor),
        velocity=np.stack([rng.uniform(0.5, 15.0, frames), rng.normal(0.0, 0.3, frames)], -1),
        acceleration=rng.normal(0.0, 1.0, (frames, 2)),
    )

    poses = np.concatenate(
        [rng.uniform(-80.0, 80.0, (num_agents, frames, 2)), rng.uniform(-np.pi, np.pi, (num_agents, frames, 1))], -1
    )
    valid = rng.random((num_agents, frames)) < 0.8
    valid[: num_agents - 3, -1] = True  # three agents may be absent now
    tracks = AgentTracks(
        track_ids=tuple(f"agent{i}" for i in range(num_agents)),
        types=rng.choice([0, 0, 1, 2], num_agents),
        poses=local_to_global_poses(poses, anchor),
        velocities=local_to_global_vectors(rng.normal(0.0, 5.0, (num_agents, frames, 2)), anchor),
        sizes=rng.uniform(0.5, 5.0, (num_agents, frames, 2)),
        valid=valid,
    )

    static_poses = np.concatenate([rng.uniform(-60.0, 60.0, (8, 2)), rng.uniform(-np.pi, np.pi, (8, 1))], -1)
    statics = StaticObjects(
        rng.integers(0, 4, 8), local_to_global_poses(static_poses, anchor), rng.uniform(0.2, 3.0, (8, 2))
    )

    roadblocks = 8
    lanes = []
    for index in range(num_lanes):
        centre, left, right = _random_lane(rng)
        if index % 2:  # boundaries stored against the driving direction must be re-oriented
            left, right = left[::-1], right[::-1]
        if index >= num_lanes - 3:  # a few lanes far outside the query radius
            shift = np.array([400.0, 0.0])
            centre, left, right = centre + shift, left + shift, right + shift
        limit = None if rng.random() < 0.3 else float(rng.uniform(5.0, 30.0))
        lanes.append(
            Lane(
                f"lane{index}",
                local_to_global_points(centre, anchor),
                local_to_global_points(left, anchor),
                local_to_global_points(right, anchor),
                f"rb{int(rng.integers(0, roadblocks))}",
                limit,
            )
        )
    lights: Dict[str, TrafficLightStatus] = {
        f"lane{i}": TrafficLightStatus(int(rng.integers(0, 4))) for i in range(num_lanes) if rng.random() < 0.5
    }
    route = tuple(f"rb{i}" for i in rng.permutation(roadblocks + 2)[: roadblocks // 2 + 2])
    return Scene(ego, tracks, statics, MapView(tuple(lanes)), TrafficLights(lights), route)


@pytest.fixture(scope="session")
def kit() -> SimpleNamespace:
    """The scene builders of this module."""
    return SimpleNamespace(straight_lane=straight_lane, agents=agents, ego_at=ego_at, random_world=random_world)
