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

import numpy as np

from flowdrive_planner.geometry import wrap_angle
from flowdrive_planner.planning.previous_plan import DrivenPlan, retimed_candidate

__all__ = ["reanchored_samples"]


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
