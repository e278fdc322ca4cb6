"""Rule-based candidates scored beside the sampled ones: route-following copies and the brake plan.

Both are off by default (``CoreConfig.route_copies``, ``CoreConfig.brake_candidate``). Order: the sampled
candidates, then the copies (``planning/route_copies.py``), then the brake plan of the fallback
(``fallback.deceleration_mps2`` along the route centreline / current lane, ``planning/fallback.py``), so a sampled
candidate wins a tie (the scorer takes the first maximum).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from flowdrive_planner.geometry import global_to_local_poses
from flowdrive_planner.planning.fallback import FallbackConfig, brake_plan
from flowdrive_planner.planning.lanes import brake_path
from flowdrive_planner.planning.route_copies import RouteCopyConfig, route_copies
from flowdrive_planner.scene import Lane, Scene
from flowdrive_planner.scoring import RouteCenterline

__all__ = ["with_rule_candidates"]


def with_rule_candidates(
    candidates: np.ndarray,
    scene: Scene,
    route: Optional[RouteCenterline],
    lane: Optional[Lane],
    copies: RouteCopyConfig,
    brake: Optional[FallbackConfig],
    times_s: np.ndarray,
) -> np.ndarray:
    """Ego-frame ``candidates [K, T, 3]`` followed by ``copies.num_copies`` route-following copies (when made) and,
    with ``brake`` given, the brake plan at ``times_s [T + 1]`` (``times_s[0] = 0``) -> ``[K + N (+ 1), T, 3]``."""
    ego_pose = np.asarray(scene.ego.pose, dtype=np.float64)
    parts = [candidates]
    if copies.enabled:
        centerline = None if route is None else route.points
        parts.append(route_copies(candidates, centerline, ego_pose, scene.ego.speed, copies))
    if brake is not None:
        poses = brake_plan(brake, times_s, ego_pose, scene.ego.speed, brake_path(route, lane))  # [T + 1, 3] global
        parts.append(global_to_local_poses(poses[1:], ego_pose)[None])
    return parts[0] if len(parts) == 1 else np.concatenate(parts)
