"""Plan persistence: the previous step's driven plan, re-timed to now, as one more candidate for the scorer.

nuPlan scores comfort over the driven history, not over one candidate: when the chosen FlowDrive* candidate
changes from step to step, each choice can be smooth while the drive jerks. With ``CoreConfig.keep_previous_plan``
the core remembers the plan it returned (global poses with absolute times) and, at the next step, offers it again
next to the sampled candidates: its poses at ``now + dt, ..., now + T dt`` (linear in x, y and unwrapped heading),
the tail beyond its end extended along its last segment at that segment's speed, in the current ego frame. It is
candidate 0, so it wins ties (the scorer takes the first maximum) and a new sample replaces it only by scoring
strictly better. Every candidate, this one included, is re-simulated from the true current state by the scorer's
tracker, so the tracking error of the last step is accounted for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowdrive_planner.geometry import global_to_local_poses, wrap_angle

__all__ = ["DrivenPlan", "retimed_candidate"]


@dataclass(frozen=True, eq=False)
class DrivenPlan:
    """A returned plan: ``time_s [T+1]`` absolute, strictly increasing times [s] and ``poses [T+1, 3]`` global
    rear-axle poses (x [m], y [m], heading [rad])."""

    time_s: np.ndarray
    poses: np.ndarray

    def __post_init__(self) -> None:
        times = np.asarray(self.time_s, dtype=np.float64)
        poses = np.asarray(self.poses, dtype=np.float64)
        if times.ndim != 1 or times.shape[0] < 2 or not np.all(np.diff(times) > 0):
            raise ValueError(f"DrivenPlan.time_s: expected >= 2 strictly increasing times, got shape {times.shape}")
        if poses.shape != (times.shape[0], 3) or not np.all(np.isfinite(poses)):
            raise ValueError(f"DrivenPlan.poses: expected finite [{times.shape[0]}, 3] poses, got {poses.shape}")
        object.__setattr__(self, "time_s", times)
        object.__setattr__(self, "poses", poses)


def retimed_candidate(plan: DrivenPlan, now_s: float, offsets_s: np.ndarray, ego_pose: np.ndarray) -> np.ndarray:
    """``plan`` at the times ``now_s + offsets_s`` (``[T]``, > 0), in the frame of ``ego_pose [3]`` -> ``[T, 3]``.

    Inside the plan's time span poses are interpolated linearly (heading unwrapped); past its end they continue
    along the last segment at its speed and heading; before its start the first pose is held.
    """
    times = now_s + np.asarray(offsets_s, dtype=np.float64)
    heading = np.unwrap(plan.poses[:, 2])
    x = np.interp(times, plan.time_s, plan.poses[:, 0])
    y = np.interp(times, plan.time_s, plan.poses[:, 1])
    yaw = np.interp(times, plan.time_s, heading)
    beyond = times > plan.time_s[-1]
    if np.any(beyond):
        span = plan.time_s[-1] - plan.time_s[-2]
        velocity = (plan.poses[-1, :2] - plan.poses[-2, :2]) / span  # [2] m/s of the last segment
        extra = times[beyond] - plan.time_s[-1]
        x[beyond] = plan.poses[-1, 0] + velocity[0] * extra
        y[beyond] = plan.poses[-1, 1] + velocity[1] * extra
        yaw[beyond] = heading[-1]
    poses = np.stack([x, y, wrap_angle(yaw)], axis=-1)  # [T, 3] global
    return global_to_local_poses(poses, np.asarray(ego_pose, dtype=np.float64))
