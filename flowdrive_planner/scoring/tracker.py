"""Batched re-simulation of K candidates: the devkit's LQR tracker driving a kinematic bicycle (rear axle).

Only the candidate poses (x, y, heading) are used as reference. From them a regularised least-squares fit gives
per-candidate velocity / acceleration and curvature / curvature-rate profiles; then, from the true ego state, each
step runs a one-step longitudinal LQR (acceleration) and a lateral LQR over a 10-step linearised horizon (steering
rate), filters the commands with the bicycle's first-order lags and integrates one explicit Euler step of ``dt``.
All K candidates advance together; the only Python loop is over the T steps (and the 10-step horizon composition).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional, Tuple

import numpy as np

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.geometry import local_to_global_poses
from flowdrive_planner.scene import VehicleParameters
from flowdrive_planner.state_index import NUM_STATE_CHANNELS, StateIndex
from flowdrive_planner.validation import check_array, check_fields, check_int, check_positive

__all__ = ["ReferenceProfiles", "TrackerConfig", "candidate_reference_poses", "fit_reference_profiles", "simulate"]


VelocityRegularizer = Literal["pdm", "devkit"]


@dataclass(frozen=True)
class TrackerConfig:
    """LQR tracker and bicycle parameters (devkit ``lqr_tracker.yaml`` and ``KinematicBicycleModel`` defaults)."""

    q_longitudinal: float = 10.0  # velocity error weight
    r_longitudinal: float = 1.0  # acceleration weight
    q_lateral: Tuple[float, float, float] = (1.0, 10.0, 0.0)  # lateral error, heading error, steering angle
    r_lateral: float = 1.0  # steering-rate weight
    tracking_horizon: int = 10  # [steps] LQR look-ahead
    jerk_penalty: float = 1e-4  # velocity-fit regulariser
    curvature_rate_penalty: float = 1e-2  # curvature-fit regulariser
    initial_curvature_penalty: float = 1e-10  # keeps the curvature fit regular at zero speed
    stopping_gain: float = 0.5  # [1/s] P gain of the stopping controller
    stopping_velocity: float = 0.2  # [m/s] below this (reference and ego) the stopping controller acts
    max_steering_angle: float = np.pi / 3.0  # [rad]
    accel_time_constant: float = 0.2  # [s] first-order lag of the acceleration command
    steering_angle_time_constant: float = 0.05  # [s] first-order lag of the steering command
    velocity_regularizer: VelocityRegularizer = "pdm"  # "pdm" (tuplan_garage's batch tracker) | "devkit" (true jerk)

    def __post_init__(self) -> None:
        check_types(self)
        check_int("TrackerConfig.tracking_horizon", self.tracking_horizon, minimum=2)
        positive = (
            "jerk_penalty",
            "curvature_rate_penalty",
            "initial_curvature_penalty",
            "stopping_gain",
            "stopping_velocity",
            "accel_time_constant",
            "steering_angle_time_constant",
        )
        check_fields(self, check_positive, positive)


@dataclass(frozen=True, eq=False)
class ReferenceProfiles:
    """Fitted reference profiles of K pose sequences of N poses: ``velocity`` / ``curvature`` ``[K, N-1]``
    ([m/s], [1/m]) and ``acceleration`` / ``curvature_rate`` ``[K, N-2]`` ([m/s^2], [1/(m s)])."""

    velocity: np.ndarray
    acceleration: np.ndarray
    curvature: np.ndarray
    curvature_rate: np.ndarray


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(angle), np.cos(angle))


def _cumulative_profile(initial: np.ndarray, rates: np.ndarray, dt: float) -> np.ndarray:
    """``[K, n+1]`` profile from ``initial`` ``[K]`` and per-step ``rates`` ``[K, n]``."""
    steps = np.cumsum(rates * dt, axis=-1)
    return initial[:, None] + np.concatenate([np.zeros_like(initial)[:, None], steps], axis=-1)


def _velocity_regularizer(count: int, kind: str) -> np.ndarray:
    """Regulariser ``[M-2, M]`` on the velocity-fit unknowns (v_0, a_0 .. a_{M-2}) for ``M`` displacements.

    ``"devkit"``: first differences of the accelerations (a jerk penalty). ``"pdm"``: the matrix tuplan_garage's
    batch tracker ends up with (its difference band is overwritten by the diagonal): minus each of
    a_0 .. a_{M-3}, plus a_{M-2} in the last row, i.e. mostly an acceleration-magnitude penalty.
    """
    rows = np.arange(count - 2)
    matrix = np.zeros((count - 2, count))
    matrix[rows, rows + 1] = -1.0
    if kind == "devkit":
        matrix[rows, rows + 2] = 1.0
    else:
        matrix[-1, -1] = 1.0
    return matrix


def fit_reference_profiles(poses: np.ndarray, dt: float, config: TrackerConfig = TrackerConfig()) -> ReferenceProfiles:
    """Least-squares velocity and curvature profiles of poses ``[K, N, 3]`` sampled every ``dt`` [s], ``N >= 3``.

    Displacement ``i`` is modelled as ``dt * v_i * (cos h_i, sin h_i)`` with ``v_i = v_0 + dt * sum_{j<i} a_j``
    (jerk-penalised), and heading increment ``i`` as ``dt * v_i * kappa_i`` with
    ``kappa_i = kappa_0 + dt * sum_{j<i} kappa_dot_j`` (curvature-rate penalised).
    """
    num_candidates, num_poses = poses.shape[:2]
    count = num_poses - 1  # displacements
    displacement = np.diff(poses, axis=1)
    heading_step = _wrap(displacement[..., 2])
    headings = poses[:, :-1, 2]

    direction = np.empty((num_candidates, 2 * count))
    direction[:, 0::2], direction[:, 1::2] = np.cos(headings), np.sin(headings)
    design = np.repeat(direction[..., None] * dt**2, count, axis=2)  # [K, 2M, M]
    design[..., 0] = direction * dt
    design[:, np.repeat(np.triu(np.ones((count, count), dtype=bool), k=1), 2, axis=0)] = 0.0
    difference = _velocity_regularizer(count, config.velocity_regularizer)
    design_t = design.transpose(0, 2, 1)
    normal = design_t @ design + config.jerk_penalty * (difference.T @ difference)
    solution = np.linalg.solve(normal, (design_t @ displacement[..., :2].reshape(num_candidates, -1)[..., None]))[
        ..., 0
    ]
    acceleration = solution[:, 1:]
    velocity = _cumulative_profile(solution[:, 0], acceleration, dt)

    lower = np.repeat(np.tri(count)[None], num_candidates, axis=0)
    lower[:, :, 0] = velocity * dt
    lower[:, 1:, 1:] *= (velocity * dt**2)[:, 1:, None]
    penalty = config.curvature_rate_penalty * np.eye(count)
    penalty[0, 0] = config.initial_curvature_penalty
    lower_t = lower.transpose(0, 2, 1)
    solution = np.linalg.solve(lower_t @ lower + penalty, lower_t @ heading_step[..., None])[..., 0]
    curvature_rate = solution[:, 1:]
    curvature = _cumulative_profile(solution[:, 0], curvature_rate, dt)
    return ReferenceProfiles(velocity, acceleration, curvature, curvature_rate)


def _lateral_command(
    lateral_state: np.ndarray,
    velocities: np.ndarray,
    curvatures: np.ndarray,
    dt: float,
    wheel_base: float,
    config: TrackerConfig,
) -> np.ndarray:
    """Steering-rate commands ``[K]`` from errors ``[K, 3]`` and horizon velocity / curvature ``[K, N]``.

    The linearised error dynamics over the N Euler steps (input held) are composed in closed form,
    ``x_N = free + gain * u``; ``u`` minimises ``x_N' Q x_N + R u^2`` with the angle errors of ``free`` wrapped.
    """
    horizon = velocities.shape[1]
    lateral_gain = velocities * dt  # d(lateral error) / d(heading error) per step
    heading_gain = velocities * dt / wheel_base  # d(heading error) / d(steering angle) per step
    drift = -velocities * curvatures * dt  # heading-error drift per step
    steering_ramp = heading_gain * (np.arange(horizon) * dt)  # effect of u through the steering ramp
    zeros = np.zeros_like(lateral_gain[:, :1])
    heading_before = np.concatenate([zeros, np.cumsum(heading_gain, axis=1)[:, :-1]], axis=1)
    ramp_before = np.concatenate([zeros, np.cumsum(steering_ramp, axis=1)[:, :-1]], axis=1)
    drift_before = np.concatenate([zeros, np.cumsum(drift, axis=1)[:, :-1]], axis=1)
    error, heading, steering = lateral_state[:, 0], lateral_state[:, 1], lateral_state[:, 2]
    free = np.stack(
        [
            error
            + lateral_gain.sum(axis=1) * heading
            + (lateral_gain * heading_before).sum(axis=1) * steering
            + (lateral_gain * drift_before).sum(axis=1),
            _wrap(heading + heading_gain.sum(axis=1) * steering + drift.sum(axis=1)),
            _wrap(steering),
        ],
        axis=-1,
    )
    gain = np.stack(
        [(lateral_gain * ramp_before).sum(axis=1), steering_ramp.sum(axis=1), np.full_like(error, horizon * dt)],
        axis=-1,
    )
    weighted_gain = gain * np.asarray(config.q_lateral)  # B' Q
    return (-1.0 / ((weighted_gain * gain).sum(axis=-1) + config.r_lateral)) * (weighted_gain * free).sum(axis=-1)


def simulate(
    reference_poses: np.ndarray,
    ego_state: np.ndarray,
    vehicle: Optional[VehicleParameters] = None,
    dt: float = 0.1,
    config: TrackerConfig = TrackerConfig(),
) -> np.ndarray:
    """Track reference poses ``[K, T+1, 3]`` (global; row 0 ~ the current pose) from ``ego_state`` ``[11]``.

    ``vehicle`` defaults to the Pacifica; ``dt`` [s] is the step between reference poses.

    Returns:
        states ``[K, T+1, 11]`` (:class:`~flowdrive_planner.state_index.StateIndex` order); row 0 is
        ``ego_state`` for every candidate.
    """
    reference_poses = check_array("reference_poses", reference_poses, (None, None, 3))
    ego_state = check_array("ego_state", ego_state, (NUM_STATE_CHANNELS,))
    num_candidates, num_poses = reference_poses.shape[:2]
    if num_candidates < 1 or num_poses < 4:
        raise ValueError(f"reference_poses: expected shape [K >= 1, T+1 >= 4, 3], got {list(reference_poses.shape)}")
    vehicle = vehicle or VehicleParameters()
    profiles = fit_reference_profiles(reference_poses, dt, config)
    horizon = config.tracking_horizon
    last = profiles.velocity.shape[1] - 1
    wheel_base = vehicle.wheel_base
    states = np.zeros((num_candidates, num_poses, NUM_STATE_CHANNELS))
    states[:, 0] = ego_state
    accel_blend = dt / (dt + config.accel_time_constant)
    steer_blend = dt / (dt + config.steering_angle_time_constant)
    for step in range(num_poses - 1):
        state = states[:, step]
        target = reference_poses[:, step]
        dx, dy = state[:, StateIndex.X] - target[:, 0], state[:, StateIndex.Y] - target[:, 1]
        lateral_state = np.stack(
            [
                -dx * np.sin(target[:, 2]) + dy * np.cos(target[:, 2]),
                _wrap(state[:, StateIndex.HEADING] - target[:, 2]),
                state[:, StateIndex.STEERING_ANGLE],
            ],
            axis=-1,
        )
        velocity = state[:, StateIndex.VELOCITY_X]
        reference_index = min(step + horizon, last)
        reference_velocity = profiles.velocity[:, reference_index]
        curvatures = np.repeat(profiles.curvature[:, reference_index, None], horizon, axis=1)
        curvatures[:, : reference_index - step] = profiles.curvature[:, step:reference_index]

        lever = horizon * dt  # velocity after holding the acceleration over the horizon: v + lever * a
        gain = -1.0 / (lever * config.q_longitudinal * lever + config.r_longitudinal) * lever
        accel = gain * config.q_longitudinal * (velocity - reference_velocity)
        horizon_velocity = _cumulative_profile(velocity, np.repeat(accel[:, None], horizon, axis=1), dt)[:, :horizon]
        steering_rate = _lateral_command(lateral_state, horizon_velocity, curvatures, dt, wheel_base, config)
        stopping = (reference_velocity <= config.stopping_velocity) & (velocity <= config.stopping_velocity)
        accel = np.where(stopping, -config.stopping_gain * (velocity - reference_velocity), accel)
        steering_rate = np.where(stopping, 0.0, steering_rate)
        states[:, step + 1] = _propagate(state, accel, steering_rate, dt, wheel_base, accel_blend, steer_blend, config)
    return states


def _propagate(
    state: np.ndarray,
    accel_cmd: np.ndarray,
    steering_rate_cmd: np.ndarray,
    dt: float,
    wheel_base: float,
    accel_blend: float,
    steer_blend: float,
    config: TrackerConfig,
) -> np.ndarray:
    """One Euler step of the kinematic bicycle with first-order command lags; states ``[K, 11]``."""
    accel = state[:, StateIndex.ACCELERATION_X]
    steering = state[:, StateIndex.STEERING_ANGLE]
    velocity = state[:, StateIndex.VELOCITY_X]
    heading = state[:, StateIndex.HEADING]
    filtered_accel = accel_blend * (accel_cmd - accel) + accel
    filtered_steering = steer_blend * ((dt * steering_rate_cmd + steering) - steering) + steering
    filtered_rate = (filtered_steering - steering) / dt
    out = state.copy()
    out[:, StateIndex.X] = state[:, StateIndex.X] + velocity * np.cos(heading) * dt
    out[:, StateIndex.Y] = state[:, StateIndex.Y] + velocity * np.sin(heading) * dt
    turned = heading + velocity * np.tan(steering) / wheel_base * dt
    out[:, StateIndex.HEADING] = (turned + np.pi) % (2.0 * np.pi) - np.pi
    out[:, StateIndex.VELOCITY_X] = velocity + filtered_accel * dt
    out[:, StateIndex.VELOCITY_Y] = 0.0
    out[:, StateIndex.STEERING_ANGLE] = np.clip(
        steering + filtered_rate * dt, -config.max_steering_angle, config.max_steering_angle
    )
    out[:, StateIndex.ANGULAR_VELOCITY] = (
        out[:, StateIndex.VELOCITY_X] * np.tan(out[:, StateIndex.STEERING_ANGLE]) / wheel_base
    )
    out[:, StateIndex.ACCELERATION_X] = filtered_accel
    out[:, StateIndex.ACCELERATION_Y] = 0.0
    out[:, StateIndex.ANGULAR_ACCELERATION] = (
        out[:, StateIndex.ANGULAR_VELOCITY] - state[:, StateIndex.ANGULAR_VELOCITY]
    ) / dt
    out[:, StateIndex.STEERING_RATE] = filtered_rate
    return out


def candidate_reference_poses(local_poses: np.ndarray, ego_state: np.ndarray) -> np.ndarray:
    """Global reference poses ``[K, T+1, 3]`` from candidates ``[K, T, 3]`` in the ego rear-axle frame.

    Row 0 is the current rear-axle pose; headings are the ego heading plus the relative heading, wrapped.
    """
    local_poses = check_array("local_poses", local_poses, (None, None, 3))
    ego_state = check_array("ego_state", ego_state, (NUM_STATE_CHANNELS,))
    anchor = ego_state[[StateIndex.X, StateIndex.Y, StateIndex.HEADING]]
    global_poses = local_to_global_poses(local_poses, anchor)
    first = np.broadcast_to(anchor, (local_poses.shape[0], 1, 3))
    return np.concatenate([first, global_poses], axis=1)
