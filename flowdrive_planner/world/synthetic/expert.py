"""The rule-based expert: route following on a lane sequence, IDM speed control, lane changes, overtaking,
nudging around parked obstacles, stops at red lights and for pedestrians at crosswalks.

The plan lives in the Frenet frame of the current target lane sequence: a lateral offset ``d(s)`` that converges
to a target profile with a quintic (zero offset, or a nudge around an obstacle; a lane change switches the target
sequence, so the offset starts near one lane width and decays), and an IDM speed profile integrated step by step
against obstacles forecast at constant velocity along the path. Poses are rear-axle poses; speed changes are
jerk-limited, the speed follows the curvature (lateral acceleration bound), so plans are kinematically feasible.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Dict, List, Mapping, Optional, Tuple

import numpy as np
import shapely
from shapely.geometry import LineString, Point

from flowdrive_planner.scene import TrafficLightStatus, VehicleParameters
from flowdrive_planner.world.synthetic.agents import (
    COARSE_STEP_M,
    ObstacleKind,
    Obstacles,
    idm_acceleration,
    speed_profile,
)
from flowdrive_planner.world.synthetic.expert_config import ExpertConfig, ExpertIntent, ExpertPlan
from flowdrive_planner.world.synthetic.maneuvers import bump_profile, gap_is_free, neighbor_sequence, quintic_decay
from flowdrive_planner.world.synthetic.path import ReferencePath
from flowdrive_planner.world.synthetic.road_network import RoadNetwork

__all__ = ["ExpertConfig", "ExpertDriver", "ExpertIntent", "ExpertPlan"]

PACIFICA = VehicleParameters()

# s [m] -> (offset d [m], slope dd/ds, second derivative d2d/ds2 [1/m])
LateralProfile = Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass
class _PathInfo:
    path: ReferencePath
    coarse: ReferencePath  # the same path every ~2 m, for projecting obstacles
    lane_starts: np.ndarray  # [n] arc length where each lane starts
    stop_lines: List[Tuple[float, str]]  # (arc length, connector id) of signalled connectors
    crosswalks: List[Tuple[float, float, object]]  # (s start, s end, polygon)
    desired: np.ndarray  # desired speed every COARSE_STEP_M


class ExpertDriver:
    """Stateful expert for one scenario (lane changes and overtakes are remembered between calls).

    Args:
        road_network: the road network (lanes, neighbours, crosswalks, signals).
        intent: route and behaviour.
        vehicle: ego geometry.
        config: tuning.
    """

    def __init__(
        self,
        road_network: RoadNetwork,
        intent: ExpertIntent,
        vehicle: VehicleParameters = PACIFICA,
        config: Optional[ExpertConfig] = None,
    ) -> None:
        self.road_network = road_network
        self.intent = intent
        self.vehicle = vehicle
        self.config = config if config is not None else ExpertConfig()
        self.lanes: Tuple[str, ...] = tuple(intent.lane_ids)
        self.lane_change_done = intent.lane_change is None
        self.overtake_state = "follow"
        self.overtaken: Optional[str] = None
        self.return_lanes: Tuple[str, ...] = ()
        self._info: Dict[Tuple[str, ...], _PathInfo] = {}
        self._hint: Optional[float] = None
        self._last: Optional[Tuple[Tuple[str, ...], np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = None

    # ---------------------------------------------------------------------------------------------- lane changes

    def _gap_is_free(
        self, target: Tuple[str, ...], s_ego: float, speed: float, obstacles: Obstacles, ignore: Optional[str] = None
    ) -> bool:
        """:func:`gap_is_free` for the lane sequence ``target`` from arc length ``s_ego`` on the current lanes."""
        ego_xy = self.info(self.lanes).path.position(np.array(s_ego))
        width = self.road_network.lane_widths.get(target[0], 3.5)
        return gap_is_free(self.info(target).path, ego_xy, width, self.vehicle, speed, obstacles, ignore)

    # ---------------------------------------------------------------------------------------------- path data
    def info(self, lanes: Tuple[str, ...]) -> _PathInfo:
        """Cached path, lane starts, stop lines, crosswalk spans and desired speeds of a lane sequence."""
        if lanes not in self._info:
            road_network = self.road_network
            path = road_network.path(lanes)
            lengths = [
                float(np.sum(np.linalg.norm(np.diff(road_network.lane(i).centerline, axis=0), axis=-1))) for i in lanes
            ]
            starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]]) * path.length / max(sum(lengths), 1e-9)
            signalled = set(road_network.signals.lane_ids)
            stops = [(float(start), lane) for start, lane in zip(starts, lanes) if lane in signalled]
            line = LineString(path.xy)
            spans = []
            for polygon in road_network.crosswalks:
                if line.intersects(polygon):
                    s, _ = path.project(shapely.get_coordinates(line.intersection(polygon)))
                    spans.append((float(s.min()), float(s.max()), polygon))
            grid = np.arange(int(np.ceil(path.length / COARSE_STEP_M)) + 60) * COARSE_STEP_M
            lane_index = np.clip(np.searchsorted(starts, grid, side="right") - 1, 0, len(lanes) - 1)
            limits = np.array([road_network.lane(lane).speed_limit_mps or 13.4 for lane in lanes])[lane_index]
            allowed = speed_profile(path, limits, self.config.lateral_accel, self.config.idm.decel_comfort)
            step = max(round(2.0 / path.spacing), 1)
            coarse = ReferencePath.from_polyline(np.concatenate([path.xy[::step], path.xy[-1:]]), 2.0)
            self._info[lanes] = _PathInfo(path, coarse, starts, stops, spans, allowed * self.intent.speed_factor)
        return self._info[lanes]

    def _project(self, info: _PathInfo, pose: np.ndarray) -> Tuple[float, float, float]:
        """(s, d, dd/ds) of the rear axle on the path; a windowed search around the previous s when known."""
        path = info.path
        if self._hint is None:
            s, d = path.project(pose[None, :2])
        else:
            s, d = path.project(pose[None, :2], self._hint - 20.0, self._hint + 40.0)
        _, tangent, kappa = path.sample(s)
        heading_error = float(np.arctan2(np.sin(pose[2] - tangent[0]), np.cos(pose[2] - tangent[0])))
        scale = 1.0 - float(kappa[0]) * float(d[0])
        return float(s[0]), float(d[0]), float(np.tan(min(max(heading_error, -1.2), 1.2)) * scale)

    def _switch(self, lanes: Tuple[str, ...]) -> None:
        self.lanes = lanes
        self._hint = None

    # ------------------------------------------------------------------------------------------------ planning
    def plan(
        self,
        pose: np.ndarray,
        speed: float,
        accel: float,
        time_s: float,
        obstacles: Obstacles,
        lights: Mapping[str, int],
        horizon_steps: int = 80,
        curvature: float = 0.0,
    ) -> ExpertPlan:
        """Plan ``horizon_steps`` steps of ``config.dt`` from the rear-axle ``pose`` [3], ``speed`` [m/s],
        ``accel`` [m/s^2] and path ``curvature`` [1/m] at ``time_s`` [s], given the obstacles and the light
        states (lane id -> status)."""
        config, vehicle = self.config, self.vehicle
        info = self.info(self.lanes)
        s0, d0, slope0 = self._project(info, pose)
        before = self.lanes
        self._maneuver(info, s0, speed, time_s, obstacles)
        if self.lanes != before:
            info = self.info(self.lanes)
            s0, d0, slope0 = self._project(info, pose)
        self._hint = s0
        path = info.path
        half = 0.5 * vehicle.width
        s_obs, d_obs, half_lat, half_lon, v_along, kind, _ = self._on_path(info, s0, obstacles)
        offsets = self._nudges(s0, speed, s_obs, d_obs, half_lat, half_lon, v_along, kind)
        length = max(config.min_lateral_m, speed * config.lateral_time_s)
        target0 = offsets(np.array([s0]))
        # Lateral curvature relative to the path (small-angle), from the vehicle's curvature.
        bend0 = (float(curvature) - float(path.curvature_at(np.array(s0)))) if speed > 1.0 else 0.0
        # Re-plan laterally from the previous plan while the vehicle tracks it closely (a tracking error is left
        # to the controller, so that planning and tracking do not chase each other).
        last = self._last
        if last is not None and last[0] == self.lanes and last[1][0] <= time_s <= last[1][-1]:
            planned = [float(np.interp(time_s, last[1], values)) for values in last[2:]]
            if abs(planned[0] - d0) < config.replan_lateral_m and abs(planned[1] - slope0) < config.replan_slope:
                d0, slope0, bend0 = planned
        errors = (float(d0 - target0[0][0]), float(slope0 - target0[1][0]), float(bend0 - target0[2][0]))

        def lateral(s: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
            target = offsets(s)
            decay = quintic_decay(s - s0, length, *errors)
            return target[0] + decay[0], target[1] + decay[1], target[2] + decay[2]

        # Obstacles in the corridor of the planned lateral profile: moving ones are IDM leaders, the others (and
        # stop lines) are stop targets.
        d_plan = lateral(s_obs)[0] if s_obs.size else np.zeros(0)
        margin = np.where(kind == ObstacleKind.PEDESTRIAN, config.pedestrian_margin_m, config.corridor_margin_m)
        blocking = (np.abs(d_obs - d_plan) < half + half_lat + margin) & (
            s_obs + half_lon > s0 + vehicle.front_length * 0.5
        )
        moving = blocking & (v_along > 0.3)
        still = blocking & ~moving
        lead_s, lead_v = s_obs[moving] - half_lon[moving], v_along[moving]
        stops = self._stop_positions(info, s0, speed, time_s, obstacles, lights, lateral)
        targets = np.concatenate([s_obs[still] - half_lon[still] - config.standstill_gap_m, stops])

        steps = int(horizon_steps)
        s, v, a = np.empty(steps + 1), np.empty(steps + 1), np.empty(steps + 1)
        s[0], v[0], a[0] = s0, max(speed, 0.0), accel
        previous = accel
        desired = info.desired
        for k in range(steps):
            t = k * config.dt
            front = s[k] + vehicle.front_length
            gap, lead_speed = np.inf, 0.0
            if lead_s.size:
                positions = lead_s + lead_v * t
                gaps = np.where(positions > s[k], positions - front, np.inf)
                nearest = int(np.argmin(gaps))
                gap, lead_speed = float(gaps[nearest]), float(lead_v[nearest])
            index = min(int(max(s[k], 0.0) / COARSE_STEP_M), desired.shape[0] - 1)
            wanted = float(idm_acceleration(v[k], desired[index], gap, lead_speed, config.idm))
            if targets.size:
                wanted = min(wanted, self._stop_law(float(np.min(targets - front)), float(v[k])))
            urgent = wanted < -1.5 * config.idm.decel_comfort
            low = previous - (config.jerk_down * 3.0 if urgent else config.jerk_down) * config.dt
            command = float(np.clip(wanted, low, previous + config.jerk_up * config.dt))
            if v[k] <= 0.0 and command < 0.0:
                command = 0.0
            new_v = max(v[k] + command * config.dt, 0.0)
            s[k + 1] = s[k] + 0.5 * (v[k] + new_v) * config.dt
            v[k + 1] = new_v
            a[k + 1] = (new_v - v[k]) / config.dt
            previous = a[k + 1]
        d, slope, bend = lateral(s)
        poses = path.frenet_to_global(s, d, slope)
        times = time_s + np.arange(steps + 1) * config.dt
        self._last = (self.lanes, times, d, slope, bend)
        return ExpertPlan(times, poses, v, a, path.curvature_at(s) + bend)

    def _stop_law(self, gap: float, speed: float) -> float:
        """Acceleration [m/s^2] bound to halt within ``gap`` [m]: the constant deceleration that stops exactly
        there once it exceeds ``brake_start``; near the target at low speed, a firm hold."""
        config = self.config
        if gap <= 0.05:
            return -config.idm.decel_max if speed > 0.0 else 0.0
        if speed < 0.5 and gap < 4.0:
            return -speed / 0.5
        needed = speed * speed / (2.0 * gap)
        return -min(needed, config.idm.decel_max) if needed >= config.brake_start else np.inf

    # ------------------------------------------------------------------------------------------------- helpers
    def _on_path(self, info: _PathInfo, s0: float, obstacles: Obstacles) -> Tuple[np.ndarray, ...]:
        """Obstacles within the lookahead, in path coordinates."""
        path = info.coarse
        empty = np.zeros(0)
        if not len(obstacles):
            return empty, empty, empty, empty, empty, np.zeros(0, np.int64), np.zeros(0, np.int64)
        here = path.position(np.array(s0))
        offset = obstacles.xy - here
        reach = self.config.lookahead_m + 15.0
        rows = np.flatnonzero(np.einsum("md,md->m", offset, offset) < reach * reach)
        s, d = path.project(obstacles.xy[rows], s0 - 15.0, s0 + self.config.lookahead_m)
        near = (s > s0 - 15.0) & (s < s0 + self.config.lookahead_m) & (np.abs(d) < 15.0)
        rows, s, d = rows[near], s[near], d[near]
        tangent = path.heading_at(s)
        relative = obstacles.heading[rows] - tangent
        cos, sin = np.abs(np.cos(relative)), np.abs(np.sin(relative))
        width, length = obstacles.width[rows], obstacles.length[rows]
        half_lat = 0.5 * (width * cos + length * sin)
        half_lon = 0.5 * (length * cos + width * sin)
        velocity = obstacles.velocity[rows]
        v_along = velocity[:, 0] * np.cos(tangent) + velocity[:, 1] * np.sin(tangent)
        kind = obstacles.kind[rows]
        # Pedestrians: add constant-velocity forecast points as stationary rows.
        walkers = np.flatnonzero(kind == ObstacleKind.PEDESTRIAN)
        if walkers.size:
            horizons = np.arange(0.5, self.config.pedestrian_horizon_s + 1e-9, 0.5)
            future = obstacles.xy[rows[walkers]][:, None] + velocity[walkers][:, None] * horizons[None, :, None]
            fs, fd = path.project(future.reshape(-1, 2), s0 - 15.0, s0 + self.config.lookahead_m)
            count = fs.shape[0]
            s = np.concatenate([s, fs])
            d = np.concatenate([d, fd])
            half_lat = np.concatenate([half_lat, np.repeat(half_lat[walkers], horizons.size)])
            half_lon = np.concatenate([half_lon, np.repeat(half_lon[walkers], horizons.size)])
            v_along = np.concatenate([np.where(kind == ObstacleKind.PEDESTRIAN, 0.0, v_along), np.zeros(count)])
            kind = np.concatenate([kind, np.full(count, int(ObstacleKind.PEDESTRIAN))])
            rows = np.concatenate([rows, np.repeat(rows[walkers], horizons.size)])
        return s, d, half_lat, half_lon, v_along, kind, rows

    def _nudges(
        self,
        s0: float,
        speed: float,
        s_obs: np.ndarray,
        d_obs: np.ndarray,
        half_lat: np.ndarray,
        half_lon: np.ndarray,
        v_along: np.ndarray,
        kind: np.ndarray,
    ) -> LateralProfile:
        """Target lateral profile ``(s) -> (offset, slope)`` around parked or static obstacles."""
        config, half = self.config, 0.5 * self.vehicle.width
        bumps: List[Tuple[float, float, float]] = []  # (start, end, offset)
        if self.intent.nudge and s_obs.size:
            still = ((kind == ObstacleKind.STATIC) | (kind == ObstacleKind.VEHICLE)) & (np.abs(v_along) < 0.3)
            overlap = np.abs(d_obs) < half + half_lat + config.corridor_margin_m
            for row in np.flatnonzero(still & overlap & (s_obs > s0)):
                if d_obs[row] < 0:
                    offset = d_obs[row] + half_lat[row] + half + config.nudge_margin_m
                else:
                    offset = d_obs[row] - half_lat[row] - half - config.nudge_margin_m
                if abs(offset) > config.max_nudge_m or np.sign(offset) == np.sign(d_obs[row]):
                    continue
                if not self._drivable_beside(s_obs[row], offset + np.sign(offset) * half):
                    continue
                ramp = max(12.0, 2.0 * speed)
                bumps.append((s_obs[row] - half_lon[row] - ramp - 4.0, s_obs[row] + half_lon[row] + 4.0, offset))
        return bump_profile(bumps, max(12.0, 2.0 * speed))

    def _drivable_beside(self, s: float, lateral: float) -> bool:
        point = self.info(self.lanes).path.frenet_to_global(np.array(s), np.array(lateral))
        return bool(self.road_network.drivable_union().contains(Point(float(point[0]), float(point[1]))))  # type: ignore[attr-defined]

    def _stop_positions(
        self,
        info: _PathInfo,
        s0: float,
        speed: float,
        time_s: float,
        obstacles: Obstacles,
        lights: Mapping[str, int],
        lateral: LateralProfile,
    ) -> np.ndarray:
        """Arc lengths where the expert must stop: red (or stoppable yellow) lights, crosswalks with pedestrians
        heading into the corridor, and the end of the route."""
        config = self.config
        front = s0 + self.vehicle.front_length
        stops: List[float] = [info.path.length]
        for stop, lane_id in info.stop_lines:
            if stop < front - 0.3:
                continue
            status = lights.get(lane_id, int(TrafficLightStatus.UNKNOWN))
            gap = max(stop - front, 0.1)
            if status == TrafficLightStatus.RED or (
                status == TrafficLightStatus.YELLOW and speed**2 / (2 * gap) < config.yellow_decel
            ):
                stops.append(stop - 0.5)
        walkers = np.flatnonzero(obstacles.kind == ObstacleKind.PEDESTRIAN) if len(obstacles) else np.zeros(0, int)
        if walkers.size and info.crosswalks:
            points = obstacles.xy[walkers]
            ahead = points + obstacles.velocity[walkers] * config.pedestrian_horizon_s
            s_now, d_now = info.path.project(points, s0 - 10.0, s0 + config.lookahead_m)
            _, d_next = info.path.project(ahead, s0 - 10.0, s0 + config.lookahead_m)
            reach = 0.5 * self.vehicle.width + config.pedestrian_margin_m + 0.5
            for start, end, polygon in info.crosswalks:
                if start < front - 0.5 or start > s0 + config.lookahead_m:
                    continue
                centre = lateral(np.array([0.5 * (start + end)]))[0]
                low, high = np.minimum(d_now, d_next) - centre[0], np.maximum(d_now, d_next) - centre[0]
                crossing = (low < reach) & (high > -reach)
                near = (s_now > start - config.crosswalk_buffer_m - 1.0) & (
                    s_now < end + config.crosswalk_buffer_m + 1.0
                )
                on = shapely.dwithin(polygon, shapely.points(points), config.crosswalk_buffer_m)
                if np.any(crossing & near & on):
                    stops.append(start - 1.0)
        return np.array(stops, dtype=np.float64)

    def _maneuver(self, info: _PathInfo, s0: float, speed: float, time_s: float, obstacles: Obstacles) -> None:
        """Scheduled lane changes and overtakes (switch the target lane sequence when the gap is free)."""
        lane_index = int(np.clip(np.searchsorted(info.lane_starts, s0, side="right") - 1, 0, len(self.lanes) - 1))
        if not self.lane_change_done and self.intent.lane_change is not None:
            earliest, side = self.intent.lane_change
            if time_s >= earliest:
                target = neighbor_sequence(self.road_network, self.lanes[lane_index:], side)
                if target is not None and self._gap_is_free(target, s0, speed, obstacles):
                    self.lane_change_done = True
                    self._switch(target)
            return
        if not self.intent.overtake:
            return
        if self.overtake_state == "follow":
            lead = self._slow_lead(info, s0, speed, obstacles)
            if lead is not None:
                target = neighbor_sequence(self.road_network, self.lanes[lane_index:], "left")
                if target is not None and self._gap_is_free(target, s0, speed, obstacles, ignore=lead):
                    self.overtake_state, self.overtaken = "passing", lead
                    self.return_lanes = self.lanes[lane_index:]
                    self._switch(target)
        elif self.overtake_state == "passing" and self.overtaken in obstacles.ids:
            row = obstacles.ids.index(self.overtaken)
            s_lead, _ = info.path.project(obstacles.xy[row : row + 1], s0 - 60.0, s0 + 60.0)
            clearance = s0 - self.vehicle.rear_length - (s_lead[0] + 0.5 * obstacles.length[row])
            if clearance > max(8.0, 0.8 * speed):
                target = neighbor_sequence(self.road_network, self.lanes[lane_index:], "right")
                if target is not None and self._gap_is_free(target, s0, speed, obstacles):
                    self.overtake_state = "done"
                    self._switch(target)

    def _slow_lead(self, info: _PathInfo, s0: float, speed: float, obstacles: Obstacles) -> Optional[str]:
        """Id of a slow vehicle ahead in the lane (within 45 m) worth overtaking, or None."""
        s_obs, d_obs, _, _, v_along, kind, rows = self._on_path(info, s0, obstacles)
        if not s_obs.size:
            return None
        desired = float(info.desired[min(int(s0 / COARSE_STEP_M), info.desired.shape[0] - 1)])
        ahead = (s_obs > s0) & (s_obs < s0 + 45.0) & (np.abs(d_obs) < 1.5) & (kind == ObstacleKind.VEHICLE)
        slow = ahead & (v_along < self.config.overtake_ratio * desired) & (v_along > 0.5)
        if not np.any(slow):
            return None
        nearest = np.flatnonzero(slow)[np.argmin(s_obs[slow])]
        return obstacles.ids[int(rows[nearest])]
