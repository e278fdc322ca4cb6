"""The joint rollout that turns a scenario setup into a log: the expert drives the ego, IDM followers drive the
vehicles and bicycles (reacting to the ego and to each other), pedestrians walk their scripts, parked vehicles
and static objects stay put. Everything is stepped together at 0.1 s from -2 s to 15 s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np

from flowdrive_planner.geometry import wrap_angle
from flowdrive_planner.scene import AgentTracks, AgentType, StaticObjects, StaticObjectType, VehicleParameters
from flowdrive_planner.state_index import NUM_STATE_CHANNELS, StateIndex
from flowdrive_planner.world.synthetic.agents import (
    COARSE_STEP_M,
    ObstacleKind,
    Obstacles,
    PedestrianWalk,
    VehicleFleet,
    VehicleSpec,
    pedestrian_obstacles,
)
from flowdrive_planner.world.synthetic.expert import PACIFICA, ExpertConfig, ExpertDriver, ExpertIntent
from flowdrive_planner.world.synthetic.road_network import RoadNetwork
from flowdrive_planner.world.synthetic.scenario import HISTORY_FRAMES, SCENARIO_STEPS, STEP_S, Scenario

__all__ = ["ScenarioSetup", "build_fleet", "ego_obstacle", "ego_states_from_poses", "rollout", "static_obstacles"]

PEDESTRIAN_FORECAST_S = (0.0, 1.0, 2.0)  # horizons [s] at which followers see pedestrians


@dataclass
class ScenarioSetup:
    """Initial conditions of a scenario at the first logged frame (-2 s).

    Attributes:
        road_network: the road layout (with its signal plan).
        intent: the expert's route and behaviour.
        ego_s0: initial arc length of the ego rear axle along ``intent.lane_ids`` [m].
        ego_v0: initial ego speed [m/s].
        vehicles: IDM-driven vehicles and bicycles.
        parked: parked vehicles ``(id, (x, y, heading), (width, length))``.
        statics: static objects ``(type, (x, y, heading), (width, length))``.
        walks: pedestrians.
    """

    road_network: RoadNetwork
    intent: ExpertIntent
    ego_s0: float
    ego_v0: float
    vehicles: List[VehicleSpec] = field(default_factory=list)
    parked: List[Tuple[str, Tuple[float, float, float], Tuple[float, float]]] = field(default_factory=list)
    statics: List[Tuple[StaticObjectType, Tuple[float, float, float], Tuple[float, float]]] = field(
        default_factory=list
    )
    walks: List[PedestrianWalk] = field(default_factory=list)


def build_fleet(road_network: RoadNetwork, specs: Sequence[VehicleSpec]) -> VehicleFleet:
    """A :class:`VehicleFleet` for ``specs`` on ``road_network`` (paths, speed limits every 2 m, signalled stops)."""
    paths, limits, stops = [], [], []
    signalled = {lane_id: column for column, lane_id in enumerate(road_network.signals.lane_ids)}
    for spec in specs:
        path = road_network.path(spec.lane_ids)
        lengths = [
            float(np.sum(np.linalg.norm(np.diff(road_network.lane(i).centerline, axis=0), axis=-1)))
            for i in spec.lane_ids
        ]
        starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]]) * path.length / max(sum(lengths), 1e-9)
        grid = np.arange(int(np.ceil(path.length / COARSE_STEP_M)) + 1) * COARSE_STEP_M
        lane_index = np.clip(np.searchsorted(starts, grid, side="right") - 1, 0, len(spec.lane_ids) - 1)
        limit = np.array([road_network.lane(i).speed_limit_mps or 13.4 for i in spec.lane_ids])[lane_index]
        paths.append(path)
        limits.append(limit)
        stops.append([(float(s), signalled[i]) for s, i in zip(starts, spec.lane_ids) if i in signalled])
    return VehicleFleet(specs, paths, limits, stops)


def static_obstacles(
    parked: Sequence[Tuple[str, Tuple[float, float, float], Tuple[float, float]]], statics: StaticObjects
) -> Obstacles:
    """Parked vehicles and static objects as obstacle rows."""
    parts = []
    if parked:
        poses = np.array([pose for _, pose, _ in parked], dtype=np.float64)
        sizes = np.array([size for _, _, size in parked], dtype=np.float64)
        parts.append(
            Obstacles(
                tuple(i for i, _, _ in parked),
                np.full(len(parked), int(ObstacleKind.VEHICLE)),
                poses[:, :2],
                poses[:, 2],
                np.zeros((len(parked), 2)),
                sizes[:, 0],
                sizes[:, 1],
            )
        )
    parts.append(Obstacles.from_static_objects(statics))
    return Obstacles.concatenate(parts)


def ego_obstacle(pose: np.ndarray, speed: float, vehicle: VehicleParameters) -> Obstacles:
    """The ego box (centre ahead of the rear axle) as one obstacle row named "ego"."""
    direction = np.array([np.cos(pose[2]), np.sin(pose[2])])
    center = pose[:2] + vehicle.rear_axle_to_center * direction
    return Obstacles(
        ("ego",),
        np.array([int(ObstacleKind.EGO)]),
        center[None],
        np.array([pose[2]]),
        (speed * direction)[None],
        np.array([vehicle.width]),
        np.array([vehicle.length]),
    )


def ego_states_from_poses(
    poses: np.ndarray, speed: np.ndarray, accel: np.ndarray, dt: float, vehicle: VehicleParameters
) -> np.ndarray:
    """``[T, 11]`` states from rear-axle poses ``[T, 3]``, speeds and accelerations ``[T]``: body velocity
    ``(v, 0)``, acceleration ``(a, v * yaw_rate)``, yaw rate from the heading, steering from the curvature."""
    heading = np.unwrap(poses[:, 2])
    yaw_rate = np.gradient(heading, dt) if len(heading) > 1 else np.zeros(len(heading))
    moving = speed > 0.2
    curvature = np.where(moving, yaw_rate / np.maximum(speed, 0.2), 0.0)
    steering = np.arctan(curvature * vehicle.wheel_base)
    states = np.zeros((poses.shape[0], NUM_STATE_CHANNELS))
    states[:, StateIndex.X : StateIndex.Y + 1] = poses[:, :2]
    states[:, StateIndex.HEADING] = wrap_angle(poses[:, 2])
    states[:, StateIndex.VELOCITY_X] = speed
    states[:, StateIndex.ACCELERATION_X] = accel
    states[:, StateIndex.ACCELERATION_Y] = speed * yaw_rate
    states[:, StateIndex.STEERING_ANGLE] = steering
    states[:, StateIndex.STEERING_RATE] = np.gradient(steering, dt) if len(heading) > 1 else 0.0
    states[:, StateIndex.ANGULAR_VELOCITY] = yaw_rate
    states[:, StateIndex.ANGULAR_ACCELERATION] = np.gradient(yaw_rate, dt) if len(heading) > 1 else 0.0
    return states


def rollout(
    setup: ScenarioSetup,
    token: str,
    scenario_type: str,
    seed: int,
    config: Optional[ExpertConfig] = None,
    vehicle: VehicleParameters = PACIFICA,
) -> Scenario:
    """Simulate ``setup`` over the 2 s history and the 15 s scenario and return the logged :class:`Scenario`."""
    road_network = setup.road_network
    history = HISTORY_FRAMES - 1
    times = np.round(np.arange(-history, SCENARIO_STEPS + 1) * STEP_S, 10)
    frames = times.shape[0]
    status = road_network.signals.status_array(times)
    light_ids = road_network.signals.lane_ids
    fleet = build_fleet(road_network, setup.vehicles)
    statics = StaticObjects(
        np.array([int(kind) for kind, _, _ in setup.statics], dtype=np.int64),
        np.array([pose for _, pose, _ in setup.statics], dtype=np.float64).reshape(-1, 3),
        np.array([size for _, _, size in setup.statics], dtype=np.float64).reshape(-1, 2),
    )
    fixed = static_obstacles(setup.parked, statics)
    walk_states = [walk.states(times) for walk in setup.walks]
    driver = ExpertDriver(road_network, setup.intent, vehicle, config)
    path = driver.info(tuple(setup.intent.lane_ids)).path
    pose = path.frenet_to_global(np.array(setup.ego_s0), np.array(0.0))
    speed, accel, curvature = float(setup.ego_v0), 0.0, float(path.curvature_at(np.array(setup.ego_s0)))

    n_fleet = fleet.count
    ego_poses = np.zeros((frames, 3))
    ego_speed = np.zeros(frames)
    ego_accel = np.zeros(frames)
    fleet_poses = np.zeros((n_fleet, frames, 3))
    fleet_state = np.zeros((frames, n_fleet, 3))
    fleet_valid = np.zeros((n_fleet, frames), dtype=bool)
    for k in range(frames):
        poses = fleet.poses()
        fleet_poses[:, k] = poses
        fleet_state[k] = np.stack([fleet.s, fleet.v, fleet.a], -1)
        fleet_valid[:, k] = fleet.active & (fleet.s >= 0.0)
        ego_poses[k], ego_speed[k], ego_accel[k] = pose, speed, accel
        if k == frames - 1:
            break
        movers = fleet.obstacles(poses)
        if walk_states:
            ped_poses = np.stack([state[0][k] for state in walk_states])
            ped_velocity = np.stack([state[1][k] for state in walk_states])
            walkers_now = pedestrian_obstacles(setup.walks, ped_poses, ped_velocity)
            walkers_ahead = pedestrian_obstacles(setup.walks, ped_poses, ped_velocity, PEDESTRIAN_FORECAST_S)
        else:
            walkers_now = walkers_ahead = Obstacles.concatenate([])
        lights = {lane_id: int(value) for lane_id, value in zip(light_ids, status[k])}
        plan = driver.plan(
            pose,
            speed,
            accel,
            float(times[k]),
            Obstacles.concatenate([movers, fixed, walkers_now]),
            lights,
            horizon_steps=1,
            curvature=curvature,
        )
        seen = Obstacles.concatenate([movers, ego_obstacle(pose, speed, vehicle), fixed, walkers_ahead])
        own_rows = np.full(n_fleet, -1, dtype=np.int64)
        active = np.flatnonzero(fleet.active)
        own_rows[active] = np.arange(active.size)
        fleet.step(STEP_S, seen, status[k], float(times[k]), own_rows, poses[:, :2])
        pose, speed, accel = plan.poses[1].copy(), float(plan.speed[1]), float(plan.accel[1])
        curvature = float(plan.curvature[1])

    ego = ego_states_from_poses(ego_poses, ego_speed, ego_accel, STEP_S, vehicle)
    agents = _tracks(setup, fleet, fleet_poses, fleet_state, fleet_valid, walk_states, frames)
    return Scenario(
        token=token,
        scenario_type=scenario_type,
        seed=seed,
        road_network=road_network,
        time_s=times,
        ego=ego,
        agents=agents,
        static_objects=statics,
        light_status=status,
        route_roadblock_ids=road_network.roadblocks_of(setup.intent.lane_ids),
        intent=setup.intent,
        fleet_specs=tuple(setup.vehicles),
        fleet_rows=np.arange(n_fleet, dtype=np.int64),
        fleet_state=fleet_state,
        vehicle=vehicle,
    )


def _tracks(
    setup: ScenarioSetup,
    fleet: VehicleFleet,
    fleet_poses: np.ndarray,
    fleet_state: np.ndarray,
    fleet_valid: np.ndarray,
    walk_states: List[Tuple[np.ndarray, np.ndarray]],
    frames: int,
) -> AgentTracks:
    ids: List[str] = [spec.track_id for spec in setup.vehicles]
    types: List[int] = [int(spec.kind) for spec in setup.vehicles]
    direction = np.stack([np.cos(fleet_poses[..., 2]), np.sin(fleet_poses[..., 2])], -1)
    poses = [fleet_poses]
    velocities = [direction * fleet_state[..., 1].T[..., None]]
    sizes = [np.broadcast_to(np.stack([fleet.width, fleet.length], -1)[:, None], (fleet.count, frames, 2))]
    valid = [fleet_valid]
    for track_id, pose, size in setup.parked:
        ids.append(track_id)
        types.append(int(AgentType.VEHICLE))
        poses.append(np.broadcast_to(np.asarray(pose, dtype=np.float64), (1, frames, 3)))
        velocities.append(np.zeros((1, frames, 2)))
        sizes.append(np.broadcast_to(np.asarray(size, dtype=np.float64), (1, frames, 2)))
        valid.append(np.ones((1, frames), dtype=bool))
    for walk, (walk_poses, walk_velocity) in zip(setup.walks, walk_states):
        ids.append(walk.track_id)
        types.append(int(AgentType.PEDESTRIAN))
        poses.append(walk_poses[None])
        velocities.append(walk_velocity[None])
        sizes.append(np.broadcast_to(np.asarray(walk.size, dtype=np.float64), (1, frames, 2)))
        valid.append(np.ones((1, frames), dtype=bool))
    return AgentTracks(
        track_ids=tuple(ids),
        types=np.array(types, dtype=np.int64),
        poses=np.concatenate(poses).reshape(-1, frames, 3),
        velocities=np.concatenate(velocities).reshape(-1, frames, 2),
        sizes=np.concatenate(sizes).reshape(-1, frames, 2),
        valid=np.concatenate(valid).reshape(-1, frames),
    )
