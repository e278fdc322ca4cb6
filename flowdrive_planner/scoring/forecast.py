"""Scene -> :class:`~flowdrive_planner.scoring.context.ScoringContext`: constant-velocity forecasts and the map.

Forecast (PDM with the FlowDrive velocity fix): agents not observed in the current frame (tracks without frames
included) and objects farther than ``map_radius_m`` from the ego box centre are dropped, then the nearest 50
vehicles, 25 pedestrians, 10 bicycles and 50 static objects are kept. Agents translate without rotating along their
velocity vector when faster than 0.5 m/s, otherwise along their heading (flipped when moving backwards) at their
speed; footprints are evaluated every ``hold_steps`` steps and held in between. With ``decelerating_agents`` an
agent whose speed fell by more than ``min_deceleration_mps2`` over the last ``deceleration_window_s`` (history
frames ``dt`` apart) keeps that deceleration along its forecast direction until it stops, instead of keeping its
speed: a braking lead is not forecast to drive away. Map: the lanes and connectors within
``drivable_radius_m`` (default: ``map_radius_m``) of the ego box centre form the drivable area (route flags and
speed limits per lane), lane connectors stand in for intersections, and red lights on route connectors become
red-light polygons. With ``map_drivable_area`` the map's own drivable areas within that radius (roadblocks,
junctions, car parks: the closed-loop metric's layer) also count as on-road for the drivable-area check, so a box
that overhangs a narrow turn connector inside the junction is not off-road.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import FrozenSet, List, Optional, Tuple

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from flowdrive_planner.boxes import box_corners
from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.geometry import wrap_angle
from flowdrive_planner.scene import AgentTracks, AgentType, Scene, StaticObjectType, TrafficLightStatus
from flowdrive_planner.scoring.centerline import route_centerline, route_lanes
from flowdrive_planner.scoring.collisions import box_polygons
from flowdrive_planner.scoring.context import DrivableArea, ObstacleForecast, RedLights, ScoringContext
from flowdrive_planner.scoring.states import ego_box_coords
from flowdrive_planner.state_index import NUM_STATE_CHANNELS, StateIndex
from flowdrive_planner.validation import check_fields, check_int, check_non_negative, check_positive

__all__ = ["ForecastConfig", "build_scoring_context", "ego_state_array", "forecast_obstacles"]


@dataclass(frozen=True)
class ForecastConfig:
    """Forecast and map settings (PDM's values)."""

    map_radius_m: float = 50.0  # [m] around the ego box centre
    max_vehicles: int = 50
    max_pedestrians: int = 25
    max_bicycles: int = 10
    max_static: int = 50
    num_steps: int = 50  # forecast steps (41 states + the 0.9 s TTC look-ahead)
    hold_steps: int = 2  # footprints recomputed every this many steps, held in between
    velocity_direction_min_speed_mps: float = 0.5  # faster: move along the velocity vector
    stopped_speed_mps: float = 0.05  # agents this slow count as stopped
    dt: float = 0.1  # [s]
    centerline_fallback_m: float = 100.0  # [m] straight centreline ahead of ego when there is no route
    drivable_radius_m: Optional[float] = None  # [m] lanes this near the ego box centre are drivable; None: map radius
    decelerating_agents: bool = False  # braking agents keep braking until they stop (PDM: constant velocity)
    deceleration_window_s: float = 0.5  # [s] history span the deceleration is measured over
    min_deceleration_mps2: float = 0.3  # [m/s^2] slower decelerations count as constant velocity
    map_drivable_area: bool = False  # the map's drivable areas (roadblocks, junctions) count as on-road (PDM: lanes)

    def __post_init__(self) -> None:
        check_types(self)
        check_fields(self, check_int, ("num_steps", "hold_steps"), minimum=1)
        check_fields(self, check_int, ("max_vehicles", "max_pedestrians", "max_bicycles", "max_static"), minimum=0)
        check_fields(self, check_positive, ("map_radius_m", "dt", "centerline_fallback_m", "deceleration_window_s"))
        check_fields(self, check_non_negative, ("min_deceleration_mps2",))
        check_fields(self, check_non_negative, ("velocity_direction_min_speed_mps", "stopped_speed_mps"))
        if self.drivable_radius_m is not None:
            check_fields(self, check_positive, ("drivable_radius_m",))


def ego_state_array(scene: Scene) -> np.ndarray:
    """Current ego state ``[11]`` (StateIndex order); steering rate and yaw acceleration by finite differences."""
    ego = scene.ego
    state = np.zeros(NUM_STATE_CHANNELS)
    state[[StateIndex.X, StateIndex.Y, StateIndex.HEADING]] = ego.pose
    state[[StateIndex.VELOCITY_X, StateIndex.VELOCITY_Y]] = ego.velocity[-1]
    state[[StateIndex.ACCELERATION_X, StateIndex.ACCELERATION_Y]] = ego.acceleration[-1]
    steering, yaw_rate = np.asarray(ego.steering_angle), np.asarray(ego.yaw_rate)
    state[StateIndex.STEERING_ANGLE] = steering[-1]
    state[StateIndex.ANGULAR_VELOCITY] = yaw_rate[-1]
    if ego.num_frames > 1:
        step = ego.time_s[-1] - ego.time_s[-2]
        state[StateIndex.STEERING_RATE] = (steering[-1] - steering[-2]) / step
        state[StateIndex.ANGULAR_ACCELERATION] = (yaw_rate[-1] - yaw_rate[-2]) / step
    return state


def _nearest(distances: np.ndarray, candidates: np.ndarray, limit: int) -> np.ndarray:
    order = np.argsort(distances[candidates], kind="stable")
    return candidates[order[:limit]]


def _forecast_velocity(headings: np.ndarray, velocities: np.ndarray, min_speed: float) -> np.ndarray:
    speed = np.hypot(velocities[:, 0], velocities[:, 1])
    backwards = np.abs(wrap_angle(headings - np.arctan2(velocities[:, 1], velocities[:, 0]))) >= np.pi / 2
    direction = np.where(backwards, headings + np.pi, headings)
    along_heading = np.stack([np.cos(direction) * speed, np.sin(direction) * speed], axis=-1)
    return np.where((speed > min_speed)[:, None], velocities, along_heading)


def _decelerations(agents: AgentTracks, kept: np.ndarray, config: ForecastConfig) -> np.ndarray:
    """``[len(kept)]`` deceleration [m/s^2] (>= 0) of the kept agents over the last ``deceleration_window_s``:
    the fall of their speed, or 0 without a valid frame that far back or below ``min_deceleration_mps2``."""
    frames = max(1, round(config.deceleration_window_s / config.dt))
    if agents.num_frames <= frames or kept.size == 0:
        return np.zeros(kept.size)
    speeds = np.hypot(agents.velocities[kept, :, 0], agents.velocities[kept, :, 1])  # [k, H]
    fall = (speeds[:, -1 - frames] - speeds[:, -1]) / (frames * config.dt)
    usable = agents.valid[kept, -1 - frames] & (fall > config.min_deceleration_mps2)
    return np.where(usable, fall, 0.0)


def _braking_distance(speed: np.ndarray, deceleration: np.ndarray, times: np.ndarray) -> np.ndarray:
    """``[S, M]`` distance [m] at ``times [S]`` from ``speed [M]`` braking at ``deceleration [M]`` (> 0) to a stop."""
    stop = speed / deceleration  # [M] [s]
    clipped = np.minimum(times[:, None], stop[None])
    return speed[None] * clipped - 0.5 * deceleration[None] * clipped**2


def forecast_obstacles(scene: Scene, config: ForecastConfig = ForecastConfig()) -> ObstacleForecast:
    """Forecast footprints of the kept agents (then static objects) over ``config.num_steps`` steps."""
    ego_center = ego_box_coords(ego_state_array(scene), scene.ego.vehicle)[4]
    agents, statics = scene.agents, scene.static_objects
    tokens: List[str] = []
    types: List[str] = []
    corners_now: List[np.ndarray] = []
    velocities: List[np.ndarray] = []
    decelerations: List[np.ndarray] = []
    agent_flags: List[np.ndarray] = []
    stopped_flags: List[np.ndarray] = []
    if len(agents) and agents.num_frames:  # agents without frames were never observed: nothing to forecast
        valid = agents.valid[:, -1]
        poses, speeds_now = agents.poses[:, -1], agents.velocities[:, -1]
        distances = np.hypot(poses[:, 0] - ego_center[0], poses[:, 1] - ego_center[1])
        near = valid & (distances <= config.map_radius_m)
        limits = {
            AgentType.VEHICLE: config.max_vehicles,
            AgentType.PEDESTRIAN: config.max_pedestrians,
            AgentType.BICYCLE: config.max_bicycles,
        }
        for agent_type, limit in limits.items():
            kept = _nearest(distances, np.flatnonzero(near & (agents.types == agent_type)), limit)
            tokens += [agents.track_ids[index] for index in kept]
            types += [agent_type.name] * kept.size
            corners_now.append(box_corners(poses[kept, :2], poses[kept, 2], agents.sizes[kept, -1]))
            velocities.append(
                _forecast_velocity(poses[kept, 2], speeds_now[kept], config.velocity_direction_min_speed_mps)
            )
            decelerations.append(
                _decelerations(agents, kept, config) if config.decelerating_agents else np.zeros(kept.size)
            )
            agent_flags.append(np.ones(kept.size, bool))
            stopped_flags.append(np.hypot(speeds_now[kept, 0], speeds_now[kept, 1]) <= config.stopped_speed_mps)
    if len(statics):
        distances = np.hypot(statics.poses[:, 0] - ego_center[0], statics.poses[:, 1] - ego_center[1])
        kept = _nearest(distances, np.flatnonzero(distances <= config.map_radius_m), config.max_static)
        tokens += [f"static_{index}" for index in kept]
        types += [StaticObjectType(int(kind)).name for kind in statics.types[kept]]
        corners_now.append(box_corners(statics.poses[kept, :2], statics.poses[kept, 2], statics.sizes[kept]))
        velocities.append(np.zeros((kept.size, 2)))
        decelerations.append(np.zeros(kept.size))
        agent_flags.append(np.zeros(kept.size, bool))
        stopped_flags.append(np.ones(kept.size, bool))
    if not tokens:
        return ObstacleForecast.empty(config.num_steps)
    base = np.concatenate(corners_now)
    velocity = np.concatenate(velocities)
    held = (np.arange(config.num_steps) // config.hold_steps) * config.hold_steps * config.dt  # [S] [s]
    corners = base[None] + held[:, None, None, None] * velocity[None, :, None, :]
    braking = (np.concatenate(decelerations) > 0.0) & (np.hypot(velocity[:, 0], velocity[:, 1]) > 0.0)  # [M]
    if np.any(braking):
        speed = np.hypot(velocity[braking, 0], velocity[braking, 1])  # [b] > 0
        direction = velocity[braking] / speed[:, None]  # [b, 2]
        distance = _braking_distance(speed, np.concatenate(decelerations)[braking], held)  # [S, b]
        corners[:, braking] = base[None, braking] + distance[..., None, None] * direction[None, :, None, :]
    return ObstacleForecast(
        tuple(tokens), corners, np.concatenate(agent_flags), np.concatenate(stopped_flags), tuple(types)
    )


def _red_lights(scene: Scene) -> RedLights:
    lanes = route_lanes(scene)
    red = [lane for lane_id, lane in lanes.items() if scene.traffic_lights.status_of(lane_id) == TrafficLightStatus.RED]
    return RedLights(tuple(lane.id for lane in red), tuple(lane.polygon for lane in red))


def _surface_near(areas: Tuple[object, ...], center: np.ndarray, radius: float) -> Tuple[Polygon, ...]:
    """The polygons (multi-polygons split) of the map's drivable ``areas`` within ``radius`` [m] of ``center``."""
    point = shapely.points(float(center[0]), float(center[1]))
    parts: List[Polygon] = []
    for area in areas:
        parts.extend(area.geoms if isinstance(area, MultiPolygon) else (area,))
    return tuple(part for part in parts if shapely.distance(part, point) <= radius)


def build_scoring_context(
    scene: Scene,
    config: ForecastConfig = ForecastConfig(),
    centerline: Optional[np.ndarray] = None,
    previously_collided: FrozenSet[str] = frozenset(),
) -> Tuple[ScoringContext, FrozenSet[str]]:
    """The scoring context of ``scene`` and the updated set of collided obstacle tokens.

    Args:
        scene: the planning instant.
        config: forecast settings.
        centerline: ``[P, 2]`` route centreline [m]; computed from the route when None (a straight line of
            ``centerline_fallback_m`` ahead of ego when the scene has no route lane).
        previously_collided: obstacles ego overlapped at earlier planning steps (kept across calls by the caller).

    Returns:
        The context, and ``previously_collided`` plus every obstacle overlapping ego's footprint now (PDM keeps
        these for the rest of the scenario; they are ignored by the collision and TTC metrics).
    """
    ego_state = ego_state_array(scene)
    vehicle = scene.ego.vehicle
    obstacles = forecast_obstacles(scene, config)
    ego_box = ego_box_coords(ego_state, vehicle)
    footprint = Polygon(ego_box[:4])
    touching = shapely.intersects(box_polygons(obstacles.corners[0]), footprint) if len(obstacles) else []
    collided = frozenset(previously_collided) | {token for token, hit in zip(obstacles.tokens, touching) if hit}

    radius = config.map_radius_m if config.drivable_radius_m is None else config.drivable_radius_m
    indices = scene.map.lanes_within(ego_box[4], radius)
    lanes = [scene.map.lanes[int(index)] for index in indices]
    lanes = [lane for lane in lanes if lane.polygon is not None]
    route = set(scene.route_roadblock_ids)
    surface = _surface_near(scene.map.drivable_area, ego_box[4], radius) if config.map_drivable_area else ()
    drivable = DrivableArea(
        ids=tuple(lane.id for lane in lanes),
        polygons=tuple(lane.polygon for lane in lanes),
        on_route=np.array([lane.roadblock_id in route for lane in lanes], dtype=bool),
        speed_limit_mps=np.array([np.nan if lane.speed_limit_mps is None else lane.speed_limit_mps for lane in lanes]),
        surface=surface,
    )
    intersections = tuple(lane.polygon for lane in lanes if lane.is_connector and lane.polygon is not None)
    if centerline is None:
        route_line = route_centerline(scene)
        if route_line is not None:
            centerline = route_line.points
        else:
            heading = ego_state[StateIndex.HEADING]
            ahead = np.array([np.cos(heading), np.sin(heading)]) * config.centerline_fallback_m
            centerline = np.stack([ego_state[:2], ego_state[:2] + ahead])
    context = ScoringContext(
        ego_state=ego_state,
        obstacles=obstacles,
        drivable_area=drivable,
        centerline=centerline,
        intersections=intersections,
        red_lights=_red_lights(scene),
        collided_tokens=collided,
        vehicle=vehicle,
        dt=config.dt,
    )
    return context, collided
