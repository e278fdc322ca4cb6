"""A plan of the core (global rear-axle poses with times) -> devkit ``EgoState`` objects.

:func:`plan_to_ego_states` starts with the current state, for an ``InterpolatedTrajectory``;
:func:`extend_constant_velocity` lengthens a plan (4 s -> 8 s for the leaderboard).
"""

from __future__ import annotations

import math
from typing import List, Tuple

import numpy as np
from nuplan.common.actor_state.ego_state import EgoState as DevkitEgoState
from nuplan.common.actor_state.state_representation import StateSE2, StateVector2D, TimePoint

from flowdrive_planner.geometry import wrap_angle

__all__ = ["extend_constant_velocity", "plan_to_ego_states"]


def extend_constant_velocity(poses: np.ndarray, times_s: np.ndarray, total_steps: int) -> Tuple[np.ndarray, np.ndarray]:
    """Lengthen a plan ``[T+1, 3]`` to ``total_steps + 1`` poses at the same step, at its final speed.

    The added poses continue along the last heading at the speed of the last segment (|p_T - p_{T-1}| / dt); a
    plan that is already long enough is returned unchanged.
    """
    poses = np.asarray(poses, dtype=np.float64)
    times_s = np.asarray(times_s, dtype=np.float64)
    steps = poses.shape[0] - 1
    if total_steps <= steps:
        return poses, times_s
    dt = float(times_s[-1] - times_s[-2])
    speed = float(np.linalg.norm(poses[-1, :2] - poses[-2, :2])) / dt
    offsets = np.arange(1, total_steps - steps + 1) * dt
    heading = poses[-1, 2]
    extra = np.stack(
        [
            poses[-1, 0] + speed * offsets * math.cos(heading),
            poses[-1, 1] + speed * offsets * math.sin(heading),
            np.full_like(offsets, heading),
        ],
        axis=-1,
    )
    return np.concatenate([poses, extra]), np.concatenate([times_s, times_s[-1] + offsets])


def plan_to_ego_states(
    poses: np.ndarray, times_s: np.ndarray, current: DevkitEgoState, min_steering_speed_mps: float = 0.2
) -> List[DevkitEgoState]:
    """Devkit ego states for global rear-axle ``poses [N, 3]`` at ``times_s [N]`` from now (``times_s[0] = 0``).

    The first state is ``current`` itself. Later states get body-frame rear-axle velocity and acceleration from
    finite differences of the poses (the current velocity anchors the first difference), the yaw rate and yaw
    acceleration from the unwrapped headings, and the steering angle atan(wheel_base * yaw_rate / v) (0 below
    ``min_steering_speed_mps``). Time stamps are the current time plus ``times_s``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    times_s = np.asarray(times_s, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3 or poses.shape[0] < 2 or times_s.shape != (poses.shape[0],):
        raise ValueError(
            f"plan_to_ego_states: expected poses [N >= 2, 3] and times [N], got "
            f"{list(poses.shape)} and {list(times_s.shape)}"
        )
    if not np.all(np.isfinite(poses)) or not np.all(np.diff(times_s) > 0):
        raise ValueError("plan_to_ego_states: expected finite poses and strictly increasing times")
    vehicle = current.car_footprint.vehicle_parameters
    heading_now = current.rear_axle.heading
    body_velocity = current.dynamic_car_state.rear_axle_velocity_2d
    cos_now, sin_now = math.cos(heading_now), math.sin(heading_now)
    velocity_now = np.array(
        [cos_now * body_velocity.x - sin_now * body_velocity.y, sin_now * body_velocity.x + cos_now * body_velocity.y]
    )
    velocity = np.gradient(poses[:, :2], times_s, axis=0)
    velocity[0] = velocity_now
    acceleration = np.gradient(velocity, times_s, axis=0)
    headings = np.unwrap(poses[:, 2])
    yaw_rate = np.gradient(headings, times_s)
    yaw_acceleration = np.gradient(yaw_rate, times_s)
    cos, sin = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    body_v = np.stack([cos * velocity[:, 0] + sin * velocity[:, 1], -sin * velocity[:, 0] + cos * velocity[:, 1]], -1)
    body_a = np.stack(
        [cos * acceleration[:, 0] + sin * acceleration[:, 1], -sin * acceleration[:, 0] + cos * acceleration[:, 1]], -1
    )
    speed = np.linalg.norm(velocity, axis=-1)
    steering = np.where(
        speed > min_steering_speed_mps, np.arctan(vehicle.wheel_base * yaw_rate / np.maximum(speed, 1e-6)), 0.0
    )
    now_us = int(current.time_us)
    states = [current]
    for k in range(1, poses.shape[0]):
        states.append(
            DevkitEgoState.build_from_rear_axle(
                rear_axle_pose=StateSE2(float(poses[k, 0]), float(poses[k, 1]), float(wrap_angle(poses[k, 2]))),
                rear_axle_velocity_2d=StateVector2D(float(body_v[k, 0]), float(body_v[k, 1])),
                rear_axle_acceleration_2d=StateVector2D(float(body_a[k, 0]), float(body_a[k, 1])),
                tire_steering_angle=float(steering[k]),
                time_point=TimePoint(now_us + int(np.rint(times_s[k] * 1e6))),
                vehicle_parameters=vehicle,
                is_in_auto_mode=True,
                angular_vel=float(yaw_rate[k]),
                angular_accel=float(yaw_acceleration[k]),
            )
        )
    return states
