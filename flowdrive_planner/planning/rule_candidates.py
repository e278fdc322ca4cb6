"""Rule-based candidates scored beside the sampled ones: route-following copies, IDM proposals, the brake plan.

All are off by default (``CoreConfig.route_copies``, ``CoreConfig.idm_candidates``, ``CoreConfig.brake_candidate``).
Order: the sampled candidates, then the copies (``planning/route_copies.py``), then PDM-Closed's IDM proposals
(``planning/idm_candidates.py``), then the brake plan of the fallback (``fallback.deceleration_mps2`` along the route
centreline / current lane, ``planning/fallback.py``), so a sampled candidate wins a tie (the scorer takes the first
maximum).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import FrozenSet, List, Optional, Tuple

import numpy as np

from flowdrive_planner.geometry import global_to_local_poses
from flowdrive_planner.planning.fallback import FallbackConfig, brake_plan
from flowdrive_planner.planning.idm_candidates import IDMCandidateConfig, idm_candidates
from flowdrive_planner.planning.lanes import brake_path
from flowdrive_planner.planning.route_copies import RouteCopyConfig, route_copies
from flowdrive_planner.scene import Lane, Scene
from flowdrive_planner.scoring import ForecastConfig, RouteCenterline

__all__ = ["RuleCandidates", "with_rule_candidates"]


@dataclass(frozen=True)
class RuleCandidates:
    """Which rule-based candidates the step adds (taken from :class:`~flowdrive_planner.planning.core.CoreConfig`).

    Attributes:
        copies: the route-following copies.
        idm: the IDM proposals.
        forecast: the forecast the IDM proposals follow (the scorer's).
        brake: the fallback settings of the brake candidate, or None for no brake candidate.
    """

    copies: RouteCopyConfig = field(default_factory=RouteCopyConfig)
    idm: IDMCandidateConfig = field(default_factory=IDMCandidateConfig)
    forecast: ForecastConfig = field(default_factory=ForecastConfig)
    brake: Optional[FallbackConfig] = None


def with_rule_candidates(
    candidates: np.ndarray,
    scene: Scene,
    route: Optional[RouteCenterline],
    lane: Optional[Lane],
    rules: RuleCandidates,
    times_s: np.ndarray,
    collided: FrozenSet[str] = frozenset(),
) -> Tuple[np.ndarray, Tuple[str, ...]]:
    """Ego-frame ``candidates [K, T, 3]`` followed by the rule-based candidates ``rules`` asks for (module
    docstring), the brake plan at ``times_s [T + 1]`` (``times_s[0] = 0``) -> ``[K + N, T, 3]`` and one source label
    per row (``sampled``, ``copy``, ``idm``, ``brake``; :data:`~flowdrive_planner.planning.plan.CANDIDATE_SOURCES`).
    ``collided``: the obstacle tokens ego has overlapped so far (the IDM proposals do not follow them)."""
    ego_pose = np.asarray(scene.ego.pose, dtype=np.float64)
    parts: List[Tuple[str, np.ndarray]] = [("sampled", candidates)]
    if rules.copies.enabled:
        centerline = None if route is None else route.points
        parts.append(("copy", route_copies(candidates, centerline, ego_pose, scene.ego.speed, rules.copies)))
    if rules.idm.enabled:
        parts.append(("idm", idm_candidates(scene, route, lane, rules.idm, rules.forecast, collided)))
    if rules.brake is not None:
        poses = brake_plan(rules.brake, times_s, ego_pose, scene.ego.speed, brake_path(route, lane))  # [T + 1, 3]
        parts.append(("brake", global_to_local_poses(poses[1:], ego_pose)[None]))
    sources = tuple(label for label, rows in parts for _ in range(len(rows)))
    return (candidates if len(parts) == 1 else np.concatenate([rows for _, rows in parts])), sources
