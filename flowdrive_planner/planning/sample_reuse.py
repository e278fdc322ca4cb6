"""Sample reuse (``CoreConfig.network_interval_steps``): the network's samples of an earlier step as this step's.

With an interval N > 1 the core runs features, encoder and sampler at every N-th step only. It keeps that step's
decoded samples, before post-processing, as global poses with absolute times (a :class:`DrivenPlan` of ``K``
plans). At the steps in between, each sample is re-timed to now and **re-anchored**: its motion from its own pose
at now onwards (``[K, T, 3]`` relative to that pose) is placed at ego's current pose, as a new sample would be.
The post-processor then runs on them with ego's current velocity, so that they start at ego's speed as fresh
samples do.

Why re-anchor: ego follows whichever candidate the scorer picks (often a route copy or an IDM proposal), so it is
not where a kept sample says it would be by now. Re-timed in the world frame alone, a kept sample asks the tracker to
close that gap at once; such a reference changes ego's acceleration at every network step, and in the first
measurements it gave jerk failures at the end of two runs (``docs/results.md``).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from flowdrive_planner.geometry import local_to_global_poses, wrap_angle
from flowdrive_planner.planning.previous_plan import DrivenPlan, retimed_candidate

__all__ = ["SampleReuse", "reanchored_samples"]


def reanchored_samples(samples: DrivenPlan, now_s: float, offsets_s: np.ndarray) -> np.ndarray:
    """Each of the ``K`` plans of ``samples`` (``poses [K, T+1, 3]``) at ``now_s + offsets_s`` (``[T]``, > 0),
    relative to its own pose at ``now_s`` -> ``[K, T, 3]`` (x, y [m] and heading [rad] in that pose's frame).

    Re-timing follows :func:`~flowdrive_planner.planning.previous_plan.retimed_candidate` (linear inside the plans'
    span, extended along the last segment past it).
    """
    offsets = np.asarray(offsets_s, dtype=np.float64)
    poses = retimed_candidate(samples, now_s, np.concatenate([[0.0], offsets]), np.zeros(3))  # [K, T+1, 3] global
    poses = poses.reshape(-1, *poses.shape[-2:])
    anchor = poses[:, :1]  # [K, 1, 3] each plan's pose now
    delta = poses[:, 1:, :2] - anchor[..., :2]  # [K, T, 2]
    cos, sin = np.cos(anchor[..., 2]), np.sin(anchor[..., 2])  # [K, 1]
    x = cos * delta[..., 0] + sin * delta[..., 1]
    y = -sin * delta[..., 0] + cos * delta[..., 1]
    return np.stack([x, y, wrap_angle(poses[:, 1:, 2] - anchor[..., 2])], axis=-1)  # [K, T, 3]


class SampleReuse:
    """The kept samples of the last network step and the rule for using them (one per core; reset per run).

    Args:
        interval_steps: ``network_interval_steps`` (1: nothing is kept, the network runs every step).
        times_s: ``[T+1]`` plan times [s] from 0, ``dt_s`` apart.
    """

    def __init__(self, interval_steps: int, times_s: np.ndarray) -> None:
        self.interval_steps = int(interval_steps)
        self.times_s = np.asarray(times_s, dtype=np.float64)
        self.samples: Optional[DrivenPlan] = None  # global poses [K, T+1, 3] (ego's pose first), absolute times

    def reset(self) -> None:
        """Forget the kept samples (a new run)."""
        self.samples = None

    def keep(self, now_s: float, ego_pose: np.ndarray, local: np.ndarray) -> None:
        """Keep the decoded samples ``local [K, T, 3]`` (ego frame at ``ego_pose [3]``, time ``now_s``)."""
        if self.interval_steps == 1:
            return
        ego_pose = np.asarray(ego_pose, dtype=np.float64)
        start = np.broadcast_to(ego_pose, (local.shape[0], 1, 3))
        poses = np.concatenate([start, local_to_global_poses(local, ego_pose)], axis=1)  # [K, T+1, 3]
        self.samples = DrivenPlan(now_s + self.times_s, poses)

    def reused(self, now_s: float) -> Optional[np.ndarray]:
        """The kept samples re-timed to ``now_s`` and re-anchored at ego -> ``[K, T, 3]``, or None when this step
        runs the network: interval 1, nothing kept, or the kept ones ``interval_steps`` steps old or from the
        future."""
        kept = self.samples
        if self.interval_steps == 1 or kept is None:
            return None
        dt_s = float(self.times_s[1] - self.times_s[0])
        age_s = now_s - float(kept.time_s[0])
        if not 0.0 < age_s < (self.interval_steps - 0.5) * dt_s:
            return None
        return reanchored_samples(kept, now_s, self.times_s[1:])
