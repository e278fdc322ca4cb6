"""At-fault collisions and time-to-collision of K candidates against forecast obstacles (PDM semantics).

Both metrics look, for every candidate and obstacle, at the *first* contact only: a contact that is not an
infraction puts the obstacle on that candidate's ignore list for the rest of the horizon, an infraction scores
and (for the time of infraction) the earliest one counts. This is what the reference's sequential loops amount
to, computed here from all contacts at once: bounding-box candidates in numpy, then shapely's exact vectorized
``intersects`` on those pairs (touching counts as contact).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import FrozenSet, Optional, Tuple

import numpy as np
import shapely

from flowdrive_planner.scoring.context import ObstacleForecast
from flowdrive_planner.scoring.states import BoxPoint, speeds
from flowdrive_planner.state_index import StateIndex

__all__ = [
    "CollisionResult",
    "CollisionType",
    "ObstacleOccupancy",
    "TTCResult",
    "at_fault_collisions",
    "box_polygons",
    "time_to_collision",
]

_AHEAD_ANGLE = np.deg2rad(30.0)  # [rad] bearing below which an obstacle is ahead
_BEHIND_ANGLE = np.deg2rad(150.0)  # [rad] bearing above which an obstacle is behind


class CollisionType(IntEnum):
    """Collision classes of the nuPlan devkit (same values)."""

    STOPPED_EGO_COLLISION = 0
    STOPPED_TRACK_COLLISION = 1
    ACTIVE_FRONT_COLLISION = 2
    ACTIVE_REAR_COLLISION = 3
    ACTIVE_LATERAL_COLLISION = 4


@dataclass(frozen=True, eq=False)
class CollisionResult:
    """No-at-fault-collision metric.

    Attributes:
        score: ``[K]`` 1 (none), 0.5 (at fault with a static object only), 0 (at fault with an agent).
        first_step: ``[K]`` first step of an at-fault collision (float, ``inf`` if none).
        candidates, steps, obstacles, types, at_fault: ``[E]`` the first contact of each (candidate, obstacle)
            pair: candidate index, step, obstacle index, :class:`CollisionType` value and fault flag.
    """

    score: np.ndarray
    first_step: np.ndarray
    candidates: np.ndarray
    steps: np.ndarray
    obstacles: np.ndarray
    types: np.ndarray
    at_fault: np.ndarray


@dataclass(frozen=True, eq=False)
class TTCResult:
    """Time-to-collision metric: ``score`` ``[K]`` in {0, 1}; ``first_step`` ``[K]`` (``inf`` if none)."""

    score: np.ndarray
    first_step: np.ndarray


def box_polygons(corners: np.ndarray) -> np.ndarray:
    """Shapely polygons ``[...]`` from box corners ``[..., 4, 2]`` (ring closed on the first corner)."""
    return shapely.polygons(np.concatenate([corners, corners[..., :1, :]], axis=-2))


def _distinct_maps(forecast: ObstacleForecast) -> Tuple[np.ndarray, np.ndarray]:
    """Indices of the distinct footprint sets and, per step, the distinct set it shows (held maps repeat)."""
    corners = forecast.corners
    new = np.ones(corners.shape[0], dtype=bool)
    if corners.shape[1]:
        new[1:] = np.any(corners[1:] != corners[:-1], axis=(1, 2, 3))
    else:
        new[1:] = False
    return np.flatnonzero(new), np.cumsum(new) - 1


def _bearing(states: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Angle [rad] between each ego heading and the direction from its rear axle to ``points`` ``[N, 2]``."""
    dx = points[:, 0] - states[:, StateIndex.X]
    dy = points[:, 1] - states[:, StateIndex.Y]
    norm = np.sqrt(dx * dx + dy * dy)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = np.cos(states[:, StateIndex.HEADING]) * (dx / norm) + np.sin(states[:, StateIndex.HEADING]) * (
            dy / norm
        )
        return np.arccos(cosine)  # NaN (never ahead nor behind) for a point on the rear axle


class ObstacleOccupancy:
    """The forecast footprints prepared for contact queries; obstacles in ``ignored`` never make contact.

    Held steps (identical consecutive footprint sets) share one entry. A query first keeps the (box, obstacle)
    pairs whose axis-aligned bounds overlap (inclusive, so no contact is missed), then evaluates shapely's exact
    ``intersects`` on those pairs only.
    """

    def __init__(self, forecast: ObstacleForecast, ignored: FrozenSet[str] = frozenset()) -> None:
        self.forecast = forecast
        starts, self.map_of_step = _distinct_maps(forecast)
        self.corners = forecast.corners[starts]  # [U, M, 4, 2]
        self.lower = self.corners.min(axis=2)  # [U, M, 2]
        self.upper = self.corners.max(axis=2)
        self.active = np.array([token not in ignored for token in forecast.tokens], dtype=bool)

    def query(
        self, corners: np.ndarray, steps: np.ndarray, valid: Optional[np.ndarray] = None
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Contacts of K groups of Q boxes (corners ``[K, Q, 4, 2]``, box ``(k, q)`` tested at forecast step
        ``steps[k, q]``, skipped where ``valid`` ``[K, Q]`` is False): ``(k, q, obstacle)`` index arrays."""
        empty = np.zeros(0, np.int64)
        if not len(self.forecast) or corners.size == 0:
            return empty, empty, empty
        if steps.max() >= self.forecast.num_steps:
            raise ValueError(
                f"ObstacleForecast.corners: expected at least {int(steps.max()) + 1} forecast steps, "
                f"got {self.forecast.num_steps}"
            )
        lower, upper = corners.min(axis=2), corners.max(axis=2)  # [K, Q, 2]
        if valid is not None:  # empty bounds: such a box overlaps nothing
            lower = np.where(valid[..., None], lower, np.inf)
            upper = np.where(valid[..., None], upper, -np.inf)
        # Coarse: the bounds swept by each group against the bounds swept by each obstacle over the forecast.
        group_lower, group_upper = lower.min(axis=1)[:, None], upper.max(axis=1)[:, None]  # [K, 1, 2]
        sweep_lower, sweep_upper = self.lower.min(axis=0)[None], self.upper.max(axis=0)[None]  # [1, M, 2]
        near = (group_lower <= sweep_upper) & (group_upper >= sweep_lower)
        groups, obstacles = np.nonzero(near[..., 0] & near[..., 1] & self.active[None])
        if groups.size == 0:
            return empty, empty, empty
        # Fine: each box of a near (group, obstacle) pair against the obstacle at that box's step.
        maps = self.map_of_step[steps[groups]]  # [P, Q]
        other_lower = self.lower[maps, obstacles[:, None]]  # [P, Q, 2]
        other_upper = self.upper[maps, obstacles[:, None]]
        fine = (lower[groups] <= other_upper) & (upper[groups] >= other_lower)
        pair, box = np.nonzero(fine[..., 0] & fine[..., 1])
        group, obstacle = groups[pair], obstacles[pair]
        if group.size == 0:
            return empty, empty, empty
        flat = group * corners.shape[1] + box
        unique, inverse = np.unique(flat, return_inverse=True)
        polygons = box_polygons(corners.reshape(-1, 4, 2)[unique])[inverse]
        hit = shapely.intersects(polygons, self.footprints(steps[group, box], obstacle))
        return group[hit], box[hit], obstacle[hit]

    def footprints(self, steps: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
        """Polygons ``[N]`` of the obstacles at the given forecast steps."""
        return box_polygons(self.corners[self.map_of_step[steps], obstacles])

    def centroids(self, steps: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
        """Centroids ``[N, 2]`` of the obstacle footprints at the given forecast steps."""
        if steps.size == 0:
            return np.zeros((0, 2))
        return shapely.get_coordinates(shapely.centroid(self.footprints(steps, obstacles)))


def _first_per_pair(candidate: np.ndarray, obstacle: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Indices of the earliest entry (by ``order``) of every (candidate, obstacle) pair."""
    if candidate.size == 0:
        return np.zeros(0, np.int64)
    sort = np.lexsort((order, obstacle, candidate))
    pair_key = candidate[sort] * (int(obstacle.max()) + 1) + obstacle[sort]
    first = np.ones(sort.size, dtype=bool)
    first[1:] = pair_key[1:] != pair_key[:-1]
    return sort[first]


def at_fault_collisions(
    states: np.ndarray,
    coords: np.ndarray,
    lateral_at_fault: np.ndarray,
    occupancy: ObstacleOccupancy,
    stopped_speed: float = 5e-2,
    static_score: float = 0.5,
) -> CollisionResult:
    """No-at-fault-collision score of states ``[K, T+1, 11]`` with ego boxes ``coords`` ``[K, T+1, 5, 2]``.

    The first contact with an obstacle is classified like the devkit: ego stopped (speed <= ``stopped_speed``
    [m/s]), obstacle stopped, obstacle behind (bearing > 150 deg from the rear axle to its centroid), front
    bumper touching it, else lateral. At fault: stopped-obstacle and front collisions, and lateral ones where
    ``lateral_at_fault`` ``[K, T+1]`` is set (ego in several lanes or off the drivable area).
    """
    num_candidates, num_steps = states.shape[:2]
    forecast = occupancy.forecast
    step_grid = np.broadcast_to(np.arange(num_steps), (num_candidates, num_steps))
    candidate, step, obstacles = occupancy.query(coords[:, :, :4], step_grid)
    first = _first_per_pair(candidate, obstacles, step)
    candidate, step, obstacles = candidate[first], step[first], obstacles[first]

    state = states[candidate, step]
    types = np.full(first.size, int(CollisionType.ACTIVE_LATERAL_COLLISION), dtype=np.int64)
    undecided = np.ones(first.size, dtype=bool)
    ego_stopped = speeds(state) <= stopped_speed
    types[ego_stopped] = CollisionType.STOPPED_EGO_COLLISION
    undecided &= ~ego_stopped
    track_stopped = undecided & forecast.is_stopped[obstacles]
    types[track_stopped] = CollisionType.STOPPED_TRACK_COLLISION
    undecided &= ~track_stopped
    if np.any(undecided):
        rows = np.flatnonzero(undecided)
        bearing = _bearing(state[rows], occupancy.centroids(step[rows], obstacles[rows]))
        behind = bearing > _BEHIND_ANGLE
        types[rows[behind]] = CollisionType.ACTIVE_REAR_COLLISION
        rows = rows[~behind]
        box = coords[candidate[rows], step[rows]]
        bumpers = shapely.linestrings(np.stack([box[:, BoxPoint.FRONT_LEFT], box[:, BoxPoint.FRONT_RIGHT]], axis=1))
        front = shapely.intersects(bumpers, occupancy.footprints(step[rows], obstacles[rows]))
        types[rows[front]] = CollisionType.ACTIVE_FRONT_COLLISION
    at_fault = (
        (types == CollisionType.STOPPED_TRACK_COLLISION)
        | (types == CollisionType.ACTIVE_FRONT_COLLISION)
        | ((types == CollisionType.ACTIVE_LATERAL_COLLISION) & lateral_at_fault[candidate, step])
    )
    score = np.ones(num_candidates, dtype=np.float64)
    first_step = np.full(num_candidates, np.inf)
    if np.any(at_fault):
        value = np.where(forecast.is_agent[obstacles[at_fault]], 0.0, static_score)
        np.minimum.at(score, candidate[at_fault], value)
        np.minimum.at(first_step, candidate[at_fault], step[at_fault].astype(np.float64))
    return CollisionResult(score, first_step, candidate, step, obstacles, types, at_fault)


def time_to_collision(
    states: np.ndarray,
    coords: np.ndarray,
    ego_exposed: np.ndarray,
    occupancy: ObstacleOccupancy,
    dt: float = 0.1,
    offsets: Tuple[int, ...] = (0, 3, 6, 9),
    stopped_speed: float = 5e-3,
) -> TTCResult:
    """Binary TTC score of states ``[K, T+1, 11]`` (boxes ``coords`` ``[K, T+1, 5, 2]``).

    At each step the ego box is pushed forward along its heading at its current speed by each of ``offsets``
    steps of ``dt`` [s] and tested against the obstacles forecast for that later step. Steps slower than
    ``stopped_speed`` [m/s] are skipped. The first contact with an obstacle is an infraction when the obstacle
    is ahead (bearing < 30 deg) or, where ``ego_exposed`` ``[K, T+1]`` holds (several lanes, off-road or in an
    intersection), when it is not behind (bearing <= 150 deg); otherwise the obstacle is ignored afterwards.
    """
    num_candidates = states.shape[0]
    speed = speeds(states)
    heading = states[..., StateIndex.HEADING]
    velocity = np.stack([np.cos(heading) * speed, np.sin(heading) * speed], axis=-1)  # [K, T+1, 2]
    corners = coords[:, :, :4]
    shifted = np.stack([corners + velocity[:, :, None] * (float(offset) * dt) for offset in offsets], axis=2)
    num_offsets = len(offsets)
    target = np.arange(shifted.shape[1])[:, None] + np.asarray(offsets, dtype=np.int64)[None]  # [T+1, D]
    target = np.broadcast_to(target, shifted.shape[:3])
    moving = np.broadcast_to((speed >= stopped_speed)[:, :, None], shifted.shape[:3])  # slow steps are skipped
    candidate, box, obstacles = occupancy.query(
        shifted.reshape(num_candidates, -1, 4, 2),
        target.reshape(num_candidates, -1),
        moving.reshape(num_candidates, -1),
    )
    step, offset = box // num_offsets, box % num_offsets
    first = _first_per_pair(candidate, obstacles, box)
    candidate, step, offset, obstacles = candidate[first], step[first], offset[first], obstacles[first]
    target_step = step + np.asarray(offsets, dtype=np.int64)[offset]
    bearing = _bearing(states[candidate, step], occupancy.centroids(target_step, obstacles))
    infraction = (bearing < _AHEAD_ANGLE) | (ego_exposed[candidate, step] & ~(bearing > _BEHIND_ANGLE))
    score = np.ones(num_candidates, dtype=np.float64)
    first_step = np.full(num_candidates, np.inf)
    score[candidate[infraction]] = 0.0
    np.minimum.at(first_step, candidate[infraction], step[infraction].astype(np.float64))
    return TTCResult(score, first_step)
