"""Driven comfort: nuPlan's closed-loop comfort metric over the drive so far joined to a candidate's start.

nuPlan's comfort metrics filter the whole driven trajectory with short windows (8 frames for accelerations, 15 for
their derivatives, scipy's polynomial fits at the edges), while PDM's scorer checks each candidate on its own with
one window over its whole horizon (:mod:`flowdrive_planner.scoring.comfort`). A candidate that starts with another
acceleration than the one ego drives now passes PDM's check, yet driving it puts a step into the driven
acceleration; at the first frames of a run the metric's one-sided edge fit turns a step of about 1.7 m/s^2 into a
longitudinal jerk above the 4.13 m/s^3 bound, and the whole scenario loses its comfort term.

:func:`driven_comfort` evaluates the metric's per-frame bounds on ``driven ⊕ candidate`` (the last
:data:`DRIVEN_FRAMES` driven frames, then :data:`LOOKAHEAD_STEPS` steps of the candidate) and keeps the frames whose
filter windows the join fully determines: the frames within :data:`EDGE_FRAMES` of the end of the joined series
are dropped (the candidate goes on, the series does not), and so are those of its start unless the run itself
starts there (then the edge fit is what the metric will compute).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from flowdrive_planner.scene import EgoState
from flowdrive_planner.scoring.comfort import ComfortBounds, savgol_smooth
from flowdrive_planner.state_index import NUM_STATE_CHANNELS, StateIndex
from flowdrive_planner.validation import check_array

__all__ = [
    "DRIVEN_FRAMES",
    "EDGE_FRAMES",
    "LOOKAHEAD_STEPS",
    "DrivenHistory",
    "closed_loop_comfort",
    "driven_comfort",
    "driven_history",
    "driven_states",
]

DRIVEN_FRAMES = 30  # driven frames joined before a candidate (3 s at 0.1 s)
LOOKAHEAD_STEPS = 20  # candidate steps joined after them (2 s at 0.1 s)
EDGE_FRAMES = 11  # frames an edge reaches into the filters (7 of the 15-frame window + 4 of the 8-frame one)
_MIN_FRAMES = 15  # the longest filter window
_BOUNDS = ComfortBounds()


def closed_loop_comfort(
    states: np.ndarray, dt: float, rear_axle_to_center: float, bounds: ComfortBounds = _BOUNDS
) -> np.ndarray:
    """Per frame, whether every closed-loop comfort bound holds: ``[..., F]`` of states ``[..., F, 11]``.

    The signals of nuPlan's ego comfort metrics, at the ego's centre (rear-axle accelerations moved by
    ``rear_axle_to_center`` [m]): longitudinal and lateral acceleration (8 frames, order 2), jerk of the
    acceleration magnitude and longitudinal jerk (15 frames, order 2, first derivative of the 8-frame filter), yaw
    rate (15 / 2 / 1) and yaw acceleration (15 / 3 / 2) of the unwrapped heading; ``dt`` [s] between frames.
    Windows longer than the series are shortened to it.
    """
    if states.ndim < 2 or states.shape[-1] != NUM_STATE_CHANNELS or states.shape[-2] < 4:
        raise ValueError(f"closed_loop_comfort.states: expected shape [..., F >= 4, 11], got {list(states.shape)}")
    omega = states[..., StateIndex.ANGULAR_VELOCITY]
    alpha = states[..., StateIndex.ANGULAR_ACCELERATION]
    ax = states[..., StateIndex.ACCELERATION_X] - omega**2 * rear_axle_to_center
    ay = states[..., StateIndex.ACCELERATION_Y] + alpha * rear_axle_to_center
    heading = np.unwrap(states[..., StateIndex.HEADING], axis=-1)
    lon = savgol_smooth(ax, 8, 2)
    lat = savgol_smooth(ay, 8, 2)
    jerk = savgol_smooth(savgol_smooth(np.hypot(ax, ay), 8, 2), 15, 2, 1, dt)
    lon_jerk = savgol_smooth(lon, 15, 2, 1, dt)
    yaw_rate = savgol_smooth(heading, 15, 2, 1, dt)
    yaw_acc = savgol_smooth(heading, 15, 3, 2, dt)
    return (
        (lon > bounds.min_lon_acceleration)
        & (lon < bounds.max_lon_acceleration)
        & (np.abs(lat) < bounds.max_abs_lat_acceleration)
        & (np.abs(jerk) < bounds.max_abs_jerk)
        & (np.abs(lon_jerk) < bounds.max_abs_lon_jerk)
        & (np.abs(yaw_rate) < bounds.max_abs_yaw_rate)
        & (np.abs(yaw_acc) < bounds.max_abs_yaw_acceleration)
    )


def driven_states(ego: EgoState, since_s: float) -> np.ndarray:
    """The ego history from ``since_s`` [s] on (at least the current frame) as states ``[D, 11]``.

    Yaw rates default to the heading's finite differences and angular accelerations are the yaw rate's (the
    history carries neither a steering rate nor an angular acceleration; the steering rate stays 0).
    """
    times = np.asarray(ego.time_s, dtype=np.float64)
    keep = times >= since_s - 1e-6
    keep[-1] = True
    times = times[keep]
    states = np.zeros((len(times), NUM_STATE_CHANNELS))
    states[:, StateIndex.X : StateIndex.HEADING + 1] = np.asarray(ego.rear_axle)[keep]
    states[:, StateIndex.VELOCITY_X : StateIndex.VELOCITY_Y + 1] = np.asarray(ego.velocity)[keep]
    states[:, StateIndex.ACCELERATION_X : StateIndex.ACCELERATION_Y + 1] = np.asarray(ego.acceleration)[keep]
    if ego.steering_angle is not None:
        states[:, StateIndex.STEERING_ANGLE] = np.asarray(ego.steering_angle)[keep]
    heading = np.unwrap(states[:, StateIndex.HEADING])
    if ego.yaw_rate is not None:
        yaw_rate = np.asarray(ego.yaw_rate, dtype=np.float64)[keep]
    else:
        yaw_rate = np.gradient(heading, times) if len(times) > 1 else np.zeros(1)
    states[:, StateIndex.ANGULAR_VELOCITY] = yaw_rate
    if len(times) > 1:
        states[:, StateIndex.ANGULAR_ACCELERATION] = np.gradient(yaw_rate, times)
    return states


@dataclass(frozen=True, eq=False)
class DrivenHistory:
    """What ego has driven in this run: ``states`` ``[D, 11]`` one step apart (the last one now), and whether
    ``states[0]`` is the first frame of the run (``starts_run``)."""

    states: np.ndarray
    starts_run: bool


def driven_history(ego: EgoState, run_start_s: float, dt: float) -> Optional[DrivenHistory]:
    """The history since ``run_start_s`` [s] (the time of the run's first planning step), or None when its
    frames are not ``dt`` [s] apart (within 1 ms; the closed-loop filters assume one step between frames)."""
    states = driven_states(ego, run_start_s)
    times = np.asarray(ego.time_s, dtype=np.float64)[-len(states) :]
    if len(times) > 1 and not np.allclose(np.diff(times), dt, rtol=0.0, atol=1e-3):
        return None
    return DrivenHistory(states, starts_run=bool(times[0] <= run_start_s + 1e-6))


def driven_comfort(
    driven: np.ndarray,
    states: np.ndarray,
    dt: float,
    rear_axle_to_center: float,
    run_start_included: bool,
    bounds: ComfortBounds = _BOUNDS,
) -> np.ndarray:
    """Whether driving each candidate keeps the closed-loop comfort metric within its bounds: ``[K]`` bool.

    Args:
        driven: ``[D, 11]`` driven ego states, ``dt`` apart, the last one now.
        states: ``[K, T+1, 11]`` simulated candidates, row 0 now (its driven value is used in its place).
        dt: [s] between frames of both.
        rear_axle_to_center: [m] of the ego vehicle.
        run_start_included: ``driven[0]`` is the first frame of the run (the metric's edge fit starts there).
        bounds: the comfort bounds.

    Every candidate passes when no frame is fully determined (a history of one or two frames of a run that
    started before it).

    Raises:
        ValueError: bad shapes, or fewer than 15 joined frames (the longest filter window).
    """
    driven = check_array("driven_comfort.driven", driven, (None, NUM_STATE_CHANNELS))
    states = check_array("driven_comfort.states", states, (None, None, NUM_STATE_CHANNELS))
    if len(driven) < 1 or states.shape[1] < 2:
        raise ValueError(
            f"driven_comfort: expected driven [D >= 1, 11] and states [K, T+1 >= 2, 11], got "
            f"{list(driven.shape)} and {list(states.shape)}"
        )
    start_included = run_start_included and len(driven) <= DRIVEN_FRAMES
    past = driven[-DRIVEN_FRAMES:]
    future = states[:, 1 : LOOKAHEAD_STEPS + 1]
    frames = len(past) + future.shape[1]
    first = 0 if start_included else EDGE_FRAMES
    if frames < _MIN_FRAMES:
        raise ValueError(
            f"driven_comfort: expected at least {_MIN_FRAMES} joined frames, got {frames} "
            f"({len(past)} driven + {future.shape[1]} candidate steps)"
        )
    if frames - EDGE_FRAMES <= first:  # a short history of a run that started before it: nothing determined
        return np.ones(len(states), dtype=bool)
    joined = np.concatenate([np.broadcast_to(past, (len(states), *past.shape)), future], axis=1)  # [K, F, 11]
    inside = closed_loop_comfort(joined, dt, rear_axle_to_center, bounds)  # [K, F]
    return np.asarray(inside[:, first : frames - EDGE_FRAMES].all(axis=1))
