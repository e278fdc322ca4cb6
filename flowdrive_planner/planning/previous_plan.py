"""Plan persistence: the previous step's driven plan, re-timed to now, as one more candidate for the scorer.

nuPlan scores comfort over the driven history, not over one candidate: when the chosen FlowDrive* candidate
changes from step to step, each choice can be smooth while the drive jerks. With ``CoreConfig.keep_previous_plan``
the core remembers the plan it returned (global poses with absolute times) and, at the next step, offers it again
next to the sampled candidates: its poses at ``now + dt, ..., now + T dt`` (linear in x, y and unwrapped heading),
the tail beyond its end extended along its last segment at that segment's speed, in the current ego frame. It is
candidate 0, so it wins ties (the scorer takes the first maximum) and a new sample replaces it only by scoring
strictly better. Every candidate, this one included, is re-simulated from the true current state by the scorer's
tracker, so the tracking error of the last step is accounted for.

The same re-timing serves ``CoreConfig.network_interval_steps``: a :class:`DrivenPlan` may hold several plans on
one time grid (``poses [K, T+1, 3]``), the network's samples of an earlier step, and :func:`retimed_candidate`
re-times them all at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowdrive_planner.geometry import global_to_local_poses, wrap_angle

__all__ = ["DrivenPlan", "retimed_candidate"]


@dataclass(frozen=True, eq=False)
class DrivenPlan:
    """A returned plan: ``time_s [T+1]`` absolute, strictly increasing times [s] and ``poses [T+1, 3]`` global
    rear-axle poses (x [m], y [m], heading [rad]); or ``K`` plans on that time grid, ``poses [K, T+1, 3]``."""

    time_s: np.ndarray
    poses: np.ndarray

    def __post_init__(self) -> None:
        times = np.asarray(self.time_s, dtype=np.float64)
        poses = np.asarray(self.poses, dtype=np.float64)
        if times.ndim != 1 or times.shape[0] < 2 or not np.all(np.diff(times) > 0):
            raise ValueError(f"DrivenPlan.time_s: expected >= 2 strictly increasing times, got shape {times.shape}")
        if poses.ndim not in (2, 3) or poses.shape[-2:] != (times.shape[0], 3) or not np.all(np.isfinite(poses)):
            raise ValueError(
                f"DrivenPlan.poses: expected finite [{times.shape[0]}, 3] or [K, {times.shape[0]}, 3] poses, got "
                f"{poses.shape}"
            )
        object.__setattr__(self, "time_s", times)
        object.__setattr__(self, "poses", poses)


def retimed_candidate(plan: DrivenPlan, now_s: float, offsets_s: np.ndarray, ego_pose: np.ndarray) -> np.ndarray:
    """``plan`` at the times ``now_s + offsets_s`` (``[T]``, > 0), in the frame of ``ego_pose [3]`` -> ``[T, 3]``
    (``[K, T, 3]`` for ``K`` plans).

    Inside the plan's time span poses are interpolated linearly (heading unwrapped); past its end they continue
    along the last segment at its speed and heading; before its start the first pose is held.
    """
    times = now_s + np.asarray(offsets_s, dtype=np.float64)  # [T]
    grid = plan.time_s  # [T+1]
    poses = plan.poses.reshape(-1, *plan.poses.shape[-2:])  # [K, T+1, 3]
    values = np.concatenate([poses[..., :2], np.unwrap(poses[..., 2], axis=-1)[..., None]], axis=-1)  # [K, T+1, 3]
    clipped = np.clip(times, grid[0], grid[-1])
    upper = np.clip(np.searchsorted(grid, clipped, side="right"), 1, grid.shape[0] - 1)  # [T]
    weight = ((clipped - grid[upper - 1]) / (grid[upper] - grid[upper - 1]))[:, None]  # [T, 1]
    out = values[:, upper - 1] * (1.0 - weight) + values[:, upper] * weight  # [K, T, 3]
    beyond = times > grid[-1]
    if np.any(beyond):
        velocity = (values[:, -1, :2] - values[:, -2, :2]) / (grid[-1] - grid[-2])  # [K, 2] m/s of the last segment
        extra = times[beyond] - grid[-1]  # [E]
        out[:, beyond, :2] = values[:, -1, None, :2] + velocity[:, None] * extra[None, :, None]
        out[:, beyond, 2] = values[:, -1, None, 2]
    out[..., 2] = wrap_angle(out[..., 2])
    local = global_to_local_poses(out, np.asarray(ego_pose, dtype=np.float64))  # [K, T, 3]
    return local.reshape(*plan.poses.shape[:-2], *local.shape[-2:])
