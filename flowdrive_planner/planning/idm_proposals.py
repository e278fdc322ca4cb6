"""IDM proposals along lateral offsets of a reference path (PDM-Closed's proposal generator), vectorised over the
proposals.

``L`` paths (the centreline shifted by each lateral offset) times ``V`` target speeds (fractions of the speed
limit) give ``K = L * V`` proposals, lateral-major: proposal ``k`` follows path ``k // V`` at fraction ``k % V``.
Each proposal starts on its path at the projection of the rear axle, at ego's longitudinal speed, and advances
with the intelligent driver model, explicit Euler (``x += dt v``, then ``v += dt a``)::

    s* = s0 + v T + v (v - v_lead) / (2 sqrt(a_max b_max)),     s = max(x_lead - x - l_rear, s0)
    a  = clip(a_max (1 - (v / v0)^delta - (s* / s)^2), -b_max, a_max)

The leader is refreshed at the first step and then every ``leader_refresh_steps`` steps, from the obstacles at
that step that intersect the path's driving corridor (the path from the initial progress over the distance the
fastest policy covers in the full trajectory horizon, buffered by half the ego width, square caps): among those
whose centroid projects ahead of the proposal's progress, the nearest to the ego box sets ``x_lead = x + distance``,
``v_lead`` = its speed projected on ego's heading (0 for static objects and red lights) and ``l_rear = 0``;
without one the leader is the path's end (``x_lead = length``, ``v_lead = 0``, ``l_rear`` = half the ego
length). Poses are the path poses at the progress.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import AbstractSet, Dict, List, Optional, Tuple

import numpy as np
import shapely
from shapely.geometry import Polygon

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.planning.proposal_path import ProposalPath
from flowdrive_planner.scene import Scene, VehicleParameters
from flowdrive_planner.scoring.collisions import box_polygons
from flowdrive_planner.scoring.context import ScoringContext
from flowdrive_planner.scoring.states import ego_box_coords
from flowdrive_planner.state_index import NUM_STATE_CHANNELS
from flowdrive_planner.validation import check_array, check_fields, check_int, check_numbers, check_positive

__all__ = ["IDMProposalConfig", "IDMProposals", "LeaderObstacles", "idm_policy_acceleration", "leader_obstacles"]

_MIN_TARGET_MPS = 1e-3  # [m/s] a zero speed limit still gives a finite free-road term (a full brake)


@dataclass(frozen=True)
class IDMProposalConfig:
    """Proposal settings (tuplan_garage's PDM-Closed values; units in the comments)."""

    speed_limit_fractions: Tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)  # target speeds / speed limit
    fallback_speed_limit_mps: float = 15.0  # [m/s] where the lane has no limit
    lateral_offsets_m: Tuple[float, ...] = (0.0, -1.0, 1.0)  # [m] left positive; path 0 is the progress line
    min_gap_m: float = 1.0  # [m] s0
    headway_s: float = 1.5  # [s] T
    accel_max_mps2: float = 1.5  # [m/s^2]
    decel_max_mps2: float = 3.0  # [m/s^2] (positive)
    accel_exponent: int = 10  # delta
    proposal_steps: int = 40  # poses after the current one of each scored proposal
    trajectory_steps: int = 80  # poses after the current one of the returned trajectory
    dt_s: float = 0.1  # [s]
    leader_refresh_steps: int = 2  # the leader is recomputed every this many steps (and at the first)

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_numbers, ("speed_limit_fractions",), min_length=1, above=0)
        check_fields(self, check_numbers, ("lateral_offsets_m",), min_length=1)
        check_fields(self, check_positive, ("fallback_speed_limit_mps", "min_gap_m", "accel_max_mps2"))
        check_fields(self, check_positive, ("decel_max_mps2", "dt_s"))
        check_fields(self, check_int, ("accel_exponent", "leader_refresh_steps", "proposal_steps"), minimum=1)
        check_int("IDMProposalConfig.trajectory_steps", self.trajectory_steps, minimum=self.proposal_steps)
        if self.headway_s < 0:
            raise ValueError(f"IDMProposalConfig.headway_s: expected >= 0, got {self.headway_s}")

    @property
    def num_proposals(self) -> int:
        """``K = L * V``."""
        return len(self.lateral_offsets_m) * len(self.speed_limit_fractions)


def idm_policy_acceleration(
    velocity: np.ndarray,
    target_velocity: np.ndarray,
    gap_m: np.ndarray,
    lead_velocity: np.ndarray,
    config: IDMProposalConfig = IDMProposalConfig(),
) -> np.ndarray:
    """IDM acceleration ``[...]`` [m/s^2] (module docstring); ``gap_m = x_lead - x - l_rear`` before clamping."""
    s_star = (
        config.min_gap_m
        + velocity * config.headway_s
        + velocity * (velocity - lead_velocity) / (2.0 * np.sqrt(config.accel_max_mps2 * config.decel_max_mps2))
    )
    gap = np.maximum(gap_m, config.min_gap_m)
    with np.errstate(over="ignore"):
        free = (velocity / target_velocity) ** config.accel_exponent
    acceleration = config.accel_max_mps2 * (1.0 - free - (s_star / gap) ** 2)
    return np.clip(acceleration, -config.decel_max_mps2, config.accel_max_mps2)


@dataclass(frozen=True, eq=False)
class LeaderObstacles:
    """What IDM may follow: forecast boxes (agents, static objects) and static polygons (red lights).

    Attributes:
        corners: ``[S, M, 4, 2]`` forecast box corners [m] at step ``s`` (holds applied; later steps use the last).
        speeds: ``[M]`` speed [m/s] along the box heading (0 for static objects).
        headings: ``[M]`` box headings [rad].
        active: ``[M]`` False for obstacles to ignore (already touched by ego).
        static_polygons: red-light lane connectors (never move, speed 0).
    """

    corners: np.ndarray
    speeds: np.ndarray
    headings: np.ndarray
    active: np.ndarray
    static_polygons: Tuple[Polygon, ...] = ()
    _cache: Dict[int, Tuple[np.ndarray, np.ndarray]] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        corners = check_array("LeaderObstacles.corners", self.corners, (None, None, 4, 2))
        count = corners.shape[1]
        object.__setattr__(self, "corners", corners)
        object.__setattr__(self, "speeds", check_array("LeaderObstacles.speeds", self.speeds, (count,)))
        object.__setattr__(self, "headings", check_array("LeaderObstacles.headings", self.headings, (count,)))
        object.__setattr__(self, "active", check_array("LeaderObstacles.active", self.active, (count,), dtype=bool))
        object.__setattr__(self, "static_polygons", tuple(self.static_polygons))

    def geometries(self, step: int) -> Tuple[np.ndarray, np.ndarray]:
        """The active obstacle geometries at ``step`` and their indices (``>= M`` for static polygons)."""
        step = min(int(step), self.corners.shape[0] - 1)
        if step not in self._cache:
            boxes = box_polygons(self.corners[step]) if self.corners.shape[1] else np.zeros(0, dtype=object)
            geometries = np.concatenate([boxes, np.array(self.static_polygons, dtype=object).reshape(-1)])
            indices = np.concatenate([np.flatnonzero(self.active), len(boxes) + np.arange(len(self.static_polygons))])
            self._cache[step] = (geometries[indices], indices.astype(np.int64))
        return self._cache[step]

    def projected_speeds(self, indices: np.ndarray, ego_headings: np.ndarray) -> np.ndarray:
        """Speeds ``[n]`` [m/s] of obstacles ``indices`` ``[n]`` along ``ego_headings`` ``[n]`` (0 for statics)."""
        boxes = indices < len(self.speeds)
        safe = np.where(boxes, indices, 0)
        speeds = self.speeds[safe] * np.cos(self.headings[safe] - ego_headings) if len(self.speeds) else 0.0
        return np.where(boxes, speeds, 0.0)


def _ego_polygons(poses: np.ndarray, vehicle: VehicleParameters) -> np.ndarray:
    """Ego boxes ``[n]`` (shapely) at rear-axle poses ``[n, 3]``."""
    states = np.zeros((poses.shape[0], NUM_STATE_CHANNELS))
    states[:, :3] = poses
    return box_polygons(ego_box_coords(states, vehicle)[:, :4])


class IDMProposals:
    """The IDM proposals of one planning step (module docstring).

    Args:
        centerline: the reference path (offset 0).
        obstacles: what the proposals may follow.
        ego_pose: ``[3]`` current rear-axle pose (global).
        ego_speed_mps: current longitudinal rear-axle speed [m/s].
        speed_limit_mps: limit of the lane ego drives in, or None (``fallback_speed_limit_mps``).
        vehicle: ego geometry (default: the Pacifica).
        config: the policies and horizons.
    """

    def __init__(
        self,
        centerline: ProposalPath,
        obstacles: LeaderObstacles,
        ego_pose: np.ndarray,
        ego_speed_mps: float,
        speed_limit_mps: Optional[float],
        vehicle: Optional[VehicleParameters] = None,
        config: IDMProposalConfig = IDMProposalConfig(),
    ) -> None:
        self.config = config
        self.vehicle = vehicle = vehicle if vehicle is not None else VehicleParameters()
        self.obstacles = obstacles
        self.paths: List[ProposalPath] = [centerline.offset(float(offset)) for offset in config.lateral_offsets_m]
        fractions = np.asarray(config.speed_limit_fractions, dtype=np.float64)
        limit = config.fallback_speed_limit_mps if speed_limit_mps is None else float(speed_limit_mps)
        count, policies = config.num_proposals, len(fractions)
        self.lateral = np.repeat(np.arange(len(self.paths)), policies)  # [K]
        self.target_mps = np.tile(fractions * limit, len(self.paths))  # [K]
        steps = config.trajectory_steps + 1
        self.progress = np.zeros((count, steps))  # [K, T+1] [m]
        self.velocity = np.zeros((count, steps))  # [K, T+1] [m/s]
        self.leader = np.zeros((count, 3))  # [K, (x_lead, v_lead, l_rear)]
        self.done = np.zeros(count, dtype=np.int64)  # [K] last computed step
        reach = abs(float(np.max(self.target_mps))) * config.trajectory_steps * config.dt_s
        corridors: List[Polygon] = []
        for index, path in enumerate(self.paths):
            start = float(path.project(np.asarray(ego_pose, dtype=np.float64)[None, :2])[0])
            self.progress[self.lateral == index, 0] = start
            corridors.append(path.corridor(start, start + reach, vehicle.width / 2.0))
        self.corridors = np.array(corridors, dtype=object)  # [L] driving corridors
        self.velocity[:, 0] = float(ego_speed_mps)

    def proposals(self) -> np.ndarray:
        """``[K, P+1, 3]`` global rear-axle poses of every proposal over ``proposal_steps`` (row 0 on the path)."""
        rows = np.arange(len(self.lateral))
        end = self.config.proposal_steps
        self._unroll(rows, end)
        return self._poses(rows, self.progress[:, : end + 1])

    def trajectory(self, index: int) -> np.ndarray:
        """``[T+1, 3]`` proposal ``index`` continued to ``trajectory_steps`` with the same policy and path."""
        if not 0 <= index < len(self.lateral):
            raise ValueError(f"IDMProposals.trajectory.index: expected 0 <= index < {len(self.lateral)}, got {index}")
        rows = np.array([index])
        self._unroll(rows, self.config.trajectory_steps)
        return self._poses(rows, self.progress[rows])[0]

    def _poses(self, rows: np.ndarray, progress: np.ndarray) -> np.ndarray:
        """Poses ``[n, ..., 3]`` of ``rows`` ``[n]`` at their progress ``[n, ...]`` along their paths."""
        poses = np.zeros((*progress.shape, 3))
        for lateral in np.unique(self.lateral[rows]):
            selected = self.lateral[rows] == lateral
            poses[selected] = self.paths[int(lateral)].interpolate(progress[selected])
        return poses

    def _unroll(self, rows: np.ndarray, end: int) -> None:
        start = int(self.done[rows].min())
        if np.any(self.done[rows] != start):
            raise ValueError("IDMProposals: rows unrolled to different steps")
        for step in range(start + 1, end + 1):
            if step == 1 or step % self.config.leader_refresh_steps == 0:
                self._update_leaders(rows, step)
            self._advance(rows, step)
        self.done[rows] = max(start, end)

    def _update_leaders(self, rows: np.ndarray, step: int) -> None:
        """Leaders of ``rows`` for ``step`` from the obstacles at ``step`` and the proposals at ``step - 1``."""
        lateral = self.lateral[rows]
        progress = self.progress[rows, step - 1]
        lengths = np.array([path.length for path in self.paths])[lateral]
        found = np.zeros(len(rows), dtype=bool)
        distance = np.zeros(len(rows))
        lead_speed = np.zeros(len(rows))
        geometries, indices = self.obstacles.geometries(step)
        hit = shapely.intersects(self.corridors[:, None], geometries[None, :])  # [L, G]
        columns = np.flatnonzero(hit[np.unique(lateral)].any(axis=0))
        if columns.size:
            candidates = geometries[columns]
            centroids = shapely.get_coordinates(shapely.centroid(candidates))
            ahead = np.zeros((len(self.paths), columns.size))  # [L, H] centroid progress along each path
            for path_index in np.unique(lateral):
                ahead[path_index] = self.paths[int(path_index)].project(centroids)
            poses = self._poses(rows, progress)
            distances = shapely.distance(_ego_polygons(poses, self.vehicle)[:, None], candidates[None, :])  # [n, H]
            relevant = hit[lateral][:, columns] & (ahead[lateral] > progress[:, None])
            distances = np.where(relevant, distances, np.inf)
            nearest = np.argmin(distances, axis=1)
            distance = distances[np.arange(len(rows)), nearest]
            found = np.isfinite(distance)
            lead_speed = self.obstacles.projected_speeds(indices[columns][nearest], poses[:, 2])
        self.leader[rows, 0] = np.where(found, progress + np.where(found, distance, 0.0), lengths)
        self.leader[rows, 1] = np.where(found, lead_speed, 0.0)
        self.leader[rows, 2] = np.where(found, 0.0, self.vehicle.length / 2.0)

    def _advance(self, rows: np.ndarray, step: int) -> None:
        """One Euler step of the IDM for ``rows`` into ``step``."""
        progress, velocity = self.progress[rows, step - 1], self.velocity[rows, step - 1]
        lead = self.leader[rows]
        target = np.maximum(self.target_mps[rows], _MIN_TARGET_MPS)
        gap = lead[:, 0] - progress - lead[:, 2]
        acceleration = idm_policy_acceleration(velocity, target, gap, lead[:, 1], self.config)
        self.progress[rows, step] = progress + self.config.dt_s * velocity
        self.velocity[rows, step] = velocity + self.config.dt_s * acceleration


def leader_obstacles(scene: Scene, context: ScoringContext, ignored_red: AbstractSet[str]) -> LeaderObstacles:
    """The context's forecast obstacles (minus the touched ones) and red lights (minus ``ignored_red``)."""
    obstacles = context.obstacles
    agents = scene.agents
    row = {track_id: index for index, track_id in enumerate(agents.track_ids)}
    speeds = np.zeros(len(obstacles))
    headings = np.zeros(len(obstacles))
    for position, (token, is_agent) in enumerate(zip(obstacles.tokens, obstacles.is_agent)):
        if is_agent and token in row:
            index = row[token]
            speeds[position] = float(np.hypot(*agents.velocities[index, -1]))
            headings[position] = float(agents.poses[index, -1, 2])
    active = np.array([token not in context.collided_tokens for token in obstacles.tokens], dtype=bool)
    red = context.red_lights
    polygons = tuple(polygon for lane_id, polygon in zip(red.lane_ids, red.polygons) if lane_id not in ignored_red)
    return LeaderObstacles(obstacles.corners, speeds, headings, active, polygons)
