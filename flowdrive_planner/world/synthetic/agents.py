"""Simulated traffic: a vectorized fleet of IDM vehicles and bicycles following reference paths, pedestrians on
scripted walks, and the obstacle table every actor reacts to.

Leaders are found geometrically: every obstacle centre is projected onto each follower's path (a coarse 2 m
window ahead of it); an obstacle is a leader when it lies ahead and overlaps the follower's corridor laterally.
Red and yellow lights act as stopped obstacles at the stop line (a yellow only when stopping needs less than
``yellow_decel``), and a scripted stop (a lead that brakes to a halt, a queue head) likewise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple, Union

import numpy as np

from flowdrive_planner.geometry import wrap_angle
from flowdrive_planner.scene import AgentType, TrafficLightStatus
from flowdrive_planner.world.synthetic.obstacles import ObstacleKind, Obstacles, PedestrianWalk, pedestrian_obstacles
from flowdrive_planner.world.synthetic.path import ReferencePath

__all__ = [
    "IDMParameters",
    "ObstacleKind",
    "Obstacles",
    "PedestrianWalk",
    "VehicleFleet",
    "VehicleSpec",
    "idm_acceleration",
    "pedestrian_obstacles",
    "speed_profile",
]

ArrayLike = Union[float, np.ndarray]
COARSE_STEP_M = 2.0  # spacing [m] of the path copies used for leader search
FINE_STEP_M = 0.5  # spacing [m] of the path copies used for poses
WINDOW_SEGMENTS = 45  # coarse segments searched ahead of a follower (90 m)
LATERAL_MARGIN_M = 0.3  # extra clearance [m] for the corridor test


@dataclass(frozen=True)
class IDMParameters:
    """Intelligent Driver Model parameters.

    Attributes:
        accel_max: maximum acceleration [m/s^2].
        decel_comfort: comfortable deceleration b [m/s^2].
        decel_max: hardest braking [m/s^2].
        headway_s: desired time headway T [s].
        min_gap_m: standstill gap s0 [m] (bumper to bumper).
        exponent: free-road exponent delta.
    """

    accel_max: float = 1.5
    decel_comfort: float = 2.0
    decel_max: float = 8.0
    headway_s: float = 1.5
    min_gap_m: float = 2.0
    exponent: float = 4.0


def idm_acceleration(
    speed: ArrayLike, desired: ArrayLike, gap: ArrayLike, lead_speed: ArrayLike, params: IDMParameters
) -> np.ndarray:
    """IDM acceleration [m/s^2] (broadcast); ``gap = inf`` means a free road. Clipped to [-decel_max, accel_max]."""
    speed = np.asarray(speed, dtype=np.float64)
    desired = np.maximum(np.asarray(desired, dtype=np.float64), 0.1)
    root = 2.0 * np.sqrt(params.accel_max * params.decel_comfort)
    wanted = params.min_gap_m + np.maximum(0.0, speed * params.headway_s + speed * (speed - lead_speed) / root)
    with np.errstate(divide="ignore", invalid="ignore"):
        interaction = np.where(np.isfinite(gap), (wanted / np.maximum(gap, 0.05)) ** 2, 0.0)
    free = 1.0 - (speed / desired) ** params.exponent
    return np.clip(params.accel_max * (free - interaction), -params.decel_max, params.accel_max)


def speed_profile(
    path: ReferencePath, speed_limit: np.ndarray, lateral_accel: float, decel: float, step: float = COARSE_STEP_M
) -> np.ndarray:
    """Highest comfortable speed [m/s] every ``step`` [m] along ``path``: below the speed limit ``[n]`` (sampled at
    the same step), below ``sqrt(lateral_accel / |curvature|)``, and reachable by braking at ``decel``."""
    count = speed_limit.shape[0]
    s = np.arange(count) * step
    # Curvature peak over each step (the resampled curvature is smooth but keep the worst value).
    kappa = np.abs(path.curvature_at(np.clip(s, 0.0, path.length)))
    kappa = np.maximum(kappa, np.abs(path.curvature_at(np.clip(s + step / 2.0, 0.0, path.length))))
    allowed = np.minimum(speed_limit, np.sqrt(lateral_accel / np.maximum(kappa, 1e-6)))
    for index in range(count - 2, -1, -1):
        allowed[index] = min(allowed[index], np.sqrt(allowed[index + 1] ** 2 + 2.0 * decel * step))
    return allowed


@dataclass(frozen=True)
class VehicleSpec:
    """A path-following vehicle or bicycle.

    Attributes:
        track_id: identifier.
        kind: VEHICLE or BICYCLE.
        lane_ids: lane sequence of its path.
        s0: initial arc length of the box centre [m] (at the first simulated time).
        v0: initial speed [m/s].
        width / length: box size [m].
        speed_factor: desired speed as a fraction of the allowed speed (limit and curves).
        max_speed: cap on the desired speed [m/s] (e.g. a cyclist's cruising speed).
        lateral_offset: offset of the box centre from the lane centreline [m] (left positive).
        stop_s: arc length [m] of a scripted stop (the box front halts before it), or None.
        stop_window_s: scenario times (from, until) [s] during which the scripted stop holds.
        idm: IDM parameters.
    """

    track_id: str
    kind: AgentType
    lane_ids: Tuple[str, ...]
    s0: float
    v0: float
    width: float = 1.9
    length: float = 4.7
    speed_factor: float = 1.0
    max_speed: float = 40.0
    lateral_offset: float = 0.0
    stop_s: Optional[float] = None
    stop_window_s: Tuple[float, float] = (-1e9, 1e9)
    idm: IDMParameters = field(default_factory=IDMParameters)


class VehicleFleet:
    """State and step of ``N`` IDM followers (arrays over followers; one numpy pass per step).

    Args:
        specs: the followers.
        paths: their reference paths (centreline of ``spec.lane_ids``).
        speed_limits: for each follower, the speed limit [m/s] every ``COARSE_STEP_M`` along its path.
        stop_lines: for each follower, ``(arc length [m], signal column)`` of the signalled stop lines on its path.
        lateral_accel: comfortable lateral acceleration [m/s^2] for curve speeds.
        yellow_decel: a yellow light is treated as red when stopping needs less than this [m/s^2].
    """

    def __init__(
        self,
        specs: Sequence[VehicleSpec],
        paths: Sequence[ReferencePath],
        speed_limits: Sequence[np.ndarray],
        stop_lines: Sequence[Sequence[Tuple[float, int]]],
        lateral_accel: float = 2.0,
        yellow_decel: float = 3.0,
    ) -> None:
        self.specs = tuple(specs)
        self.paths = tuple(paths)
        count = len(self.specs)
        self.count = count
        self.s = np.array([spec.s0 for spec in specs], dtype=np.float64)
        self.v = np.array([spec.v0 for spec in specs], dtype=np.float64)
        self.a = np.zeros(count)
        self.width = np.array([spec.width for spec in specs], dtype=np.float64)
        self.length = np.array([spec.length for spec in specs], dtype=np.float64)
        self.offset = np.array([spec.lateral_offset for spec in specs], dtype=np.float64)
        self.yellow_decel = yellow_decel
        lengths = [path.length for path in paths]
        coarse_count = int(np.ceil(max(lengths, default=0.0) / COARSE_STEP_M)) + WINDOW_SEGMENTS + 3
        grid = np.arange(coarse_count) * COARSE_STEP_M
        self.coarse = np.stack([path.position(grid) for path in paths]) if count else np.zeros((0, coarse_count, 2))
        self.path_length = np.array(lengths, dtype=np.float64)
        fine = np.arange(int(np.ceil(max(lengths, default=0.0) / FINE_STEP_M)) + 400) * FINE_STEP_M
        self._fine_xy = np.stack([path.position(fine) for path in paths]) if count else np.zeros((0, fine.size, 2))
        self._fine_heading = (
            np.stack([np.unwrap(path.heading_at(fine)) for path in paths]) if count else np.zeros((0, fine.size))
        )
        profiles = np.zeros((count, coarse_count))
        for row, (spec, path, limits) in enumerate(zip(specs, paths, speed_limits)):
            padded = np.concatenate([limits, np.full(coarse_count - limits.shape[0], limits[-1])])[:coarse_count]
            allowed = speed_profile(path, padded, lateral_accel, spec.idm.decel_comfort)
            profiles[row] = np.minimum(allowed * spec.speed_factor, spec.max_speed)
        self.desired_profile = profiles
        most = max((len(lines) for lines in stop_lines), default=0)
        self.stop_s = np.full((count, max(most, 1)), np.inf)
        self.stop_column = np.full((count, max(most, 1)), -1, dtype=np.int64)
        for row, lines in enumerate(stop_lines):
            for column, (stop, signal) in enumerate(lines):
                self.stop_s[row, column] = stop
                self.stop_column[row, column] = signal
        self.script_s = np.array([np.inf if spec.stop_s is None else spec.stop_s for spec in specs], dtype=np.float64)
        self.script_window = np.array([spec.stop_window_s for spec in specs], dtype=np.float64).reshape(count, 2)
        params = [spec.idm for spec in specs]
        self._accel_max = np.array([p.accel_max for p in params])
        self._decel_comfort = np.array([p.decel_comfort for p in params])
        self._decel_max = np.array([p.decel_max for p in params])
        self._headway = np.array([p.headway_s for p in params])
        self._min_gap = np.array([p.min_gap_m for p in params])

    # ------------------------------------------------------------------------------------------------------------
    @property
    def active(self) -> np.ndarray:
        """``[N]`` True while a follower is still on its path."""
        return self.s <= self.path_length

    def poses(self) -> np.ndarray:
        """Box-centre poses ``[N, 3]`` (global)."""
        if not self.count:
            return np.zeros((0, 3))
        position = np.maximum(self.s, 0.0) / FINE_STEP_M
        index = np.minimum(np.floor(position).astype(np.int64), self._fine_xy.shape[1] - 2)
        fraction = np.clip(position - index, 0.0, 1.0)
        rows = np.arange(self.count)
        start, end = self._fine_xy[rows, index], self._fine_xy[rows, index + 1]
        heading = self._fine_heading[rows, index] + fraction * (
            self._fine_heading[rows, index + 1] - self._fine_heading[rows, index]
        )
        point = start + (end - start) * fraction[:, None]
        point = point + self.offset[:, None] * np.stack([-np.sin(heading), np.cos(heading)], -1)
        return np.concatenate([point, wrap_angle(heading)[:, None]], -1)

    def _heading_now(self) -> np.ndarray:
        """``[N]`` path headings [rad] at the followers' positions."""
        position = np.maximum(self.s, 0.0) / FINE_STEP_M
        index = np.minimum(np.floor(position).astype(np.int64), self._fine_heading.shape[1] - 1)
        return self._fine_heading[np.arange(self.count), index]

    def obstacles(self, poses: np.ndarray) -> Obstacles:
        """The followers as obstacle rows (only the active ones)."""
        keep = np.flatnonzero(self.active)
        heading = poses[keep, 2]
        velocity = self.v[keep, None] * np.stack([np.cos(heading), np.sin(heading)], -1)
        kind = np.array(
            [ObstacleKind.BICYCLE if self.specs[i].kind == AgentType.BICYCLE else ObstacleKind.VEHICLE for i in keep],
            dtype=np.int64,
        )
        return Obstacles(
            tuple(self.specs[i].track_id for i in keep),
            kind,
            poses[keep, :2],
            heading,
            velocity,
            self.width[keep],
            self.length[keep],
        )

    def _idm(self, gap: np.ndarray, lead_speed: np.ndarray, desired: np.ndarray) -> np.ndarray:
        root = 2.0 * np.sqrt(self._accel_max * self._decel_comfort)
        v = self.v
        wanted = self._min_gap + np.maximum(0.0, v * self._headway + v * (v - lead_speed) / root)
        with np.errstate(divide="ignore", invalid="ignore"):
            interaction = np.where(np.isfinite(gap), (wanted / np.maximum(gap, 0.05)) ** 2, 0.0)
        free = 1.0 - (v / np.maximum(desired, 0.1)) ** 4
        return np.clip(self._accel_max * (free - interaction), -self._decel_max, self._accel_max)

    def leaders(
        self,
        obstacles: Obstacles,
        own_rows: np.ndarray,
        centers: Optional[np.ndarray] = None,
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Gap [m] (front bumper to the obstacle's near edge along the path, ``inf`` if none) and speed along
        the path [m/s] of each follower's nearest leader among ``obstacles``; ``own_rows`` ``[N]`` is the row of
        each follower in ``obstacles`` (-1 if absent), excluded from its own search. ``centers`` ``[N, 2]`` are
        the current box centres (computed when not given)."""
        count, rows = self.count, len(obstacles)
        gap = np.full(count, np.inf)
        lead_speed = np.zeros(count)
        if not count or not rows:
            return gap, lead_speed
        if centers is None:
            centers = self.poses()[:, :2]
        # Candidate pairs: obstacles within reach of the search window, not the follower itself.
        reach = WINDOW_SEGMENTS * COARSE_STEP_M + 12.0
        offset_xy = obstacles.xy[None] - centers[:, None]
        near = np.einsum("nmd,nmd->nm", offset_xy, offset_xy) < reach * reach
        heading = self._heading_now()
        near &= np.einsum("nmd,nd->nm", offset_xy, np.stack([np.cos(heading), np.sin(heading)], -1)) > -8.0
        near &= np.arange(rows)[None] != np.asarray(own_rows)[:, None]
        follower, obstacle = np.nonzero(near)
        if not follower.size:
            return gap, lead_speed
        start = np.clip(np.floor(self.s / COARSE_STEP_M).astype(np.int64) - 1, 0, None)
        index = np.minimum(start[follower, None] + np.arange(WINDOW_SEGMENTS + 1)[None], self.coarse.shape[1] - 1)
        window = self.coarse[follower[:, None], index]  # [P, W+1, 2]
        a = window[:, :-1]
        delta = window[:, 1:] - a  # [P, W, 2]
        relative = obstacles.xy[obstacle, None] - a  # [P, W, 2]
        squared = np.maximum(np.einsum("pwd,pwd->pw", delta, delta), 1e-9)
        t = np.clip(np.einsum("pwd,pwd->pw", relative, delta) / squared, 0.0, 1.0)
        residual = relative - t[..., None] * delta
        distance = np.einsum("pwd,pwd->pw", residual, residual)
        nearest = np.argmin(distance, axis=1)
        pairs = np.arange(follower.size)
        seg = delta[pairs, nearest]
        seg_len = np.sqrt(squared[pairs, nearest])
        along = (start[follower] + nearest + t[pairs, nearest]) * COARSE_STEP_M
        rel = relative[pairs, nearest]
        lateral = (seg[:, 0] * rel[:, 1] - seg[:, 1] * rel[:, 0]) / seg_len
        tangent = seg / seg_len[:, None]
        heading = obstacles.heading[obstacle]
        cos_rel = np.abs(tangent[:, 0] * np.cos(heading) + tangent[:, 1] * np.sin(heading))
        sin_rel = np.sqrt(np.maximum(1.0 - cos_rel**2, 0.0))
        width, length = obstacles.width[obstacle], obstacles.length[obstacle]
        half_lat = 0.5 * (width * cos_rel + length * sin_rel)
        half_lon = 0.5 * (length * cos_rel + width * sin_rel)
        overlap = np.abs(lateral - self.offset[follower]) < 0.5 * self.width[follower] + half_lat + LATERAL_MARGIN_M
        ahead = along > self.s[follower] + 0.1
        close = distance[pairs, nearest] < 144.0
        pair_gap = np.where(
            overlap & ahead & close, along - self.s[follower] - 0.5 * self.length[follower] - half_lon, np.inf
        )
        order = np.lexsort((pair_gap, follower))
        first = np.ones(order.size, dtype=bool)
        first[1:] = follower[order][1:] != follower[order][:-1]
        best = order[first]
        gap[follower[best]] = pair_gap[best]
        speed = np.einsum("pd,pd->p", obstacles.velocity[obstacle[best]], tangent[best])
        lead_speed[follower[best]] = np.where(np.isfinite(pair_gap[best]), np.maximum(speed, 0.0), 0.0)
        return gap, lead_speed

    def step(
        self,
        dt: float,
        obstacles: Obstacles,
        signal_status: np.ndarray,
        time_s: float,
        own_rows: np.ndarray,
        centers: Optional[np.ndarray] = None,
    ) -> None:
        """Advance every follower by ``dt`` [s] given the obstacles (including the ego), the current signal states
        ``[n_signals]`` (:class:`TrafficLightStatus` values) and the scenario time [s]."""
        if not self.count:
            return
        index = np.minimum(
            np.floor(np.maximum(self.s, 0.0) / COARSE_STEP_M).astype(np.int64), self.desired_profile.shape[1] - 1
        )
        desired = self.desired_profile[np.arange(self.count), index]
        gap, lead_speed = self.leaders(obstacles, own_rows, centers)
        accel = self._idm(gap, lead_speed, desired)
        front = self.s + 0.5 * self.length
        # Signals: the nearest stop line not yet passed.
        if signal_status.size:
            status = np.where(self.stop_column >= 0, signal_status[np.maximum(self.stop_column, 0)], -1)
        else:
            status = np.full(self.stop_column.shape, -1)
        ahead = self.stop_s >= front[:, None] - 0.3
        stop_gap = self.stop_s - front[:, None]
        can_stop = self.v[:, None] ** 2 / (2.0 * np.maximum(stop_gap, 0.1)) < self.yellow_decel
        halt = ahead & ((status == TrafficLightStatus.RED) | ((status == TrafficLightStatus.YELLOW) & can_stop))
        light_gap = np.min(np.where(halt, np.maximum(stop_gap, 0.0), np.inf), axis=1)
        accel = np.minimum(accel, self._idm(light_gap + self._min_gap * 0.5, np.zeros(self.count), desired))
        scripted = (
            (time_s >= self.script_window[:, 0]) & (time_s < self.script_window[:, 1]) & (self.script_s >= front - 0.3)
        )
        script_gap = np.where(scripted, np.maximum(self.script_s - front, 0.0), np.inf)
        accel = np.minimum(accel, self._idm(script_gap + self._min_gap * 0.5, np.zeros(self.count), desired))
        new_v = np.maximum(self.v + accel * dt, 0.0)
        self.s = self.s + 0.5 * (self.v + new_v) * dt
        self.a = (new_v - self.v) / dt
        self.v = new_v
