"""The ego state a failed planner step brakes from, and the stationary plan when even the brake cannot be built.

A devkit ego state is *finite* (:func:`is_finite_ego_state`) when every number the output trajectory copies from it
is a finite float: the rear-axle pose (x, y, heading [m, m, rad]), the body-frame rear-axle velocity and acceleration
[m/s, m/s^2], the tire steering angle [rad], the yaw rate and yaw acceleration [rad/s, rad/s^2] and the wheel base
[m]; an object that lacks any of them is not finite. :func:`newest_finite_ego_state` finds the newest such state of
a history buffer and never raises, whatever the buffer holds. :func:`retimed_ego_state` moves a state to another time
stamp, :func:`stationary_ego_states` holds its pose.
"""

from __future__ import annotations

import math
from typing import Any, List, Optional

import numpy as np
from nuplan.common.actor_state.ego_state import EgoState as DevkitEgoState
from nuplan.common.actor_state.state_representation import StateSE2, StateVector2D, TimePoint

__all__ = ["is_finite_ego_state", "newest_finite_ego_state", "retimed_ego_state", "stationary_ego_states"]


def _finite_number(value: Any) -> bool:
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, bool)
        and math.isfinite(float(value))
    )


def is_finite_ego_state(state: Any) -> bool:
    """Whether ``state`` is a devkit ``EgoState`` whose pose, velocities, accelerations, steering angle, wheel base
    and time stamp are all finite (never raises)."""
    if not isinstance(state, DevkitEgoState):
        return False
    try:
        pose = state.rear_axle
        dynamics = state.dynamic_car_state
        values = [
            pose.x,
            pose.y,
            pose.heading,
            dynamics.rear_axle_velocity_2d.x,
            dynamics.rear_axle_velocity_2d.y,
            dynamics.rear_axle_acceleration_2d.x,
            dynamics.rear_axle_acceleration_2d.y,
            dynamics.angular_velocity,
            dynamics.angular_acceleration,
            state.tire_steering_angle,
            state.car_footprint.vehicle_parameters.wheel_base,
        ]
        time_us = state.time_us
    except Exception:  # a malformed object: not a state to brake from
        return False
    return all(_finite_number(value) for value in values) and _finite_number(time_us) and int(time_us) >= 0


def newest_finite_ego_state(history: Any) -> Optional[DevkitEgoState]:
    """The newest finite ego state of a devkit history buffer (``history.ego_states``, oldest first), or None when
    there is none or the buffer cannot be read (never raises)."""
    try:
        states = list(history.ego_states)
    except Exception:  # a malformed history: nothing to read
        return None
    for state in reversed(states):
        if is_finite_ego_state(state):
            return state
    return None


def retimed_ego_state(state: DevkitEgoState, time_us: int) -> DevkitEgoState:
    """A copy of ``state`` (pose, velocities, accelerations, steering, vehicle) stamped ``time_us`` [us]."""
    dynamics = state.dynamic_car_state
    return DevkitEgoState.build_from_rear_axle(
        rear_axle_pose=StateSE2(state.rear_axle.x, state.rear_axle.y, state.rear_axle.heading),
        rear_axle_velocity_2d=StateVector2D(dynamics.rear_axle_velocity_2d.x, dynamics.rear_axle_velocity_2d.y),
        rear_axle_acceleration_2d=StateVector2D(
            dynamics.rear_axle_acceleration_2d.x, dynamics.rear_axle_acceleration_2d.y
        ),
        tire_steering_angle=state.tire_steering_angle,
        time_point=TimePoint(int(time_us)),
        vehicle_parameters=state.car_footprint.vehicle_parameters,
        is_in_auto_mode=state.is_in_auto_mode,
        angular_vel=dynamics.angular_velocity,
        angular_accel=dynamics.angular_acceleration,
    )


def stationary_ego_states(current: DevkitEgoState, times_s: np.ndarray) -> List[DevkitEgoState]:
    """Devkit ego states standing still at ``current``'s rear-axle pose at ``times_s [N]`` from now
    (``times_s[0] = 0``, strictly increasing, N >= 2): ``current`` itself, then states with zero velocity,
    acceleration, steering angle and yaw rate.

    Built from the devkit's constructors alone (not :func:`~flowdrive_planner.nuplan.simulation.trajectory.
    plan_to_ego_states`), so it is the one plan that needs nothing but a finite ``current``.

    Raises:
        ValueError: fewer than two times, or times that do not start at 0 and increase.
    """
    times_s = np.asarray(times_s, dtype=np.float64)
    if times_s.ndim != 1 or times_s.shape[0] < 2 or times_s[0] != 0.0 or not np.all(np.diff(times_s) > 0):
        raise ValueError(f"stationary_ego_states: expected times [N >= 2] from 0, increasing, got {times_s!r}")
    pose = current.rear_axle
    vehicle = current.car_footprint.vehicle_parameters
    now_us = int(current.time_us)
    states = [current]
    for time_s in times_s[1:]:
        states.append(
            DevkitEgoState.build_from_rear_axle(
                rear_axle_pose=StateSE2(pose.x, pose.y, pose.heading),
                rear_axle_velocity_2d=StateVector2D(0.0, 0.0),
                rear_axle_acceleration_2d=StateVector2D(0.0, 0.0),
                tire_steering_angle=0.0,
                time_point=TimePoint(now_us + int(np.rint(time_s * 1e6))),
                vehicle_parameters=vehicle,
                is_in_auto_mode=True,
                angular_vel=0.0,
                angular_accel=0.0,
            )
        )
    return states
