"""What actors react to: the obstacle table (one row per box), obstacle kinds, and scripted pedestrians."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import List, Sequence, Tuple

import numpy as np

from flowdrive_planner.scene import StaticObjects

__all__ = ["ObstacleKind", "Obstacles", "PedestrianWalk", "pedestrian_obstacles"]


class ObstacleKind(IntEnum):
    """Rows of :class:`Obstacles`."""

    VEHICLE = 0
    PEDESTRIAN = 1
    BICYCLE = 2
    STATIC = 3
    EGO = 4


@dataclass(frozen=True, eq=False)
class Obstacles:
    """Everything an actor may have to avoid at one instant (global frame).

    Attributes:
        ids: ``M`` identifiers.
        kind: ``[M]`` :class:`ObstacleKind` values.
        xy: ``[M, 2]`` box centres [m].
        heading: ``[M]`` [rad].
        velocity: ``[M, 2]`` [m/s].
        width / length: ``[M]`` box size [m].
    """

    ids: Tuple[str, ...]
    kind: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    velocity: np.ndarray
    width: np.ndarray
    length: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)

    @staticmethod
    def from_static_objects(statics: StaticObjects) -> Obstacles:
        """Static objects as rows of kind STATIC (ids ``static_<i>``, zero velocity)."""
        return Obstacles(
            tuple(f"static_{i}" for i in range(len(statics))),
            np.full(len(statics), int(ObstacleKind.STATIC)),
            statics.poses[:, :2],
            statics.poses[:, 2],
            np.zeros((len(statics), 2)),
            statics.sizes[:, 0],
            statics.sizes[:, 1],
        )

    @staticmethod
    def concatenate(parts: Sequence[Obstacles]) -> Obstacles:
        """Stack several tables."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return Obstacles(
                (), np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0), np.zeros(0)
            )
        return Obstacles(
            ids=tuple(i for p in parts for i in p.ids),
            kind=np.concatenate([p.kind for p in parts]),
            xy=np.concatenate([p.xy for p in parts]),
            heading=np.concatenate([p.heading for p in parts]),
            velocity=np.concatenate([p.velocity for p in parts]),
            width=np.concatenate([p.width for p in parts]),
            length=np.concatenate([p.length for p in parts]),
        )


@dataclass(frozen=True)
class PedestrianWalk:
    """A scripted pedestrian: stands at ``waypoints[0]`` until ``start_s``, walks the polyline at ``speed``, then
    stands at the end.

    Attributes:
        track_id: identifier.
        waypoints: ``((x, y), ...)`` [m], at least two.
        speed: walking speed [m/s].
        start_s: scenario time [s] at which walking starts.
        size: (width, length) [m].
    """

    track_id: str
    waypoints: Tuple[Tuple[float, float], ...]
    speed: float
    start_s: float
    size: Tuple[float, float] = (0.6, 0.6)

    def states(self, times_s: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Poses ``[T, 3]`` (heading along the walk) and velocities ``[T, 2]`` at ``times_s`` ``[T]``."""
        points = np.asarray(self.waypoints, dtype=np.float64)
        lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=-1))])
        walked = np.clip((np.asarray(times_s) - self.start_s) * self.speed, 0.0, lengths[-1])
        x, y = np.interp(walked, lengths, points[:, 0]), np.interp(walked, lengths, points[:, 1])
        segment = np.clip(np.searchsorted(lengths, walked, side="right") - 1, 0, len(points) - 2)
        direction = points[segment + 1] - points[segment]
        heading = np.arctan2(direction[:, 1], direction[:, 0])
        moving = (np.asarray(times_s) >= self.start_s) & (walked < lengths[-1])
        unit = direction / np.maximum(np.linalg.norm(direction, axis=-1, keepdims=True), 1e-9)
        velocity = np.where(moving[:, None], unit * self.speed, 0.0)
        return np.stack([x, y, heading], -1), velocity


def pedestrian_obstacles(
    walks: Sequence[PedestrianWalk], poses: np.ndarray, velocities: np.ndarray, horizons_s: Sequence[float] = (0.0,)
) -> Obstacles:
    """Pedestrian rows at their current poses ``[P, 3]`` and, for each extra horizon [s], at the constant-velocity
    forecast position (forecast rows are stationary obstacles named ``"{id}@{horizon}"``)."""
    parts: List[Obstacles] = []
    if not walks:
        return Obstacles.concatenate(parts)
    sizes = np.array([walk.size for walk in walks], dtype=np.float64)
    for horizon in horizons_s:
        xy = poses[:, :2] + velocities * horizon
        ids = tuple(walk.track_id if horizon == 0 else f"{walk.track_id}@{horizon:g}" for walk in walks)
        velocity = velocities if horizon == 0 else np.zeros_like(velocities)
        parts.append(
            Obstacles(
                ids,
                np.full(len(walks), int(ObstacleKind.PEDESTRIAN)),
                xy,
                poses[:, 2],
                velocity,
                sizes[:, 0],
                sizes[:, 1],
            )
        )
    return Obstacles.concatenate(parts)
