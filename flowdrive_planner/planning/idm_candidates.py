"""PDM-Closed's IDM proposals offered to FlowDrive*'s scorer beside the sampled candidates (the hybrid set).

With ``CoreConfig.idm_candidates.enabled`` the step also builds the proposals PDM-Closed would score
(:class:`~flowdrive_planner.planning.idm_proposals.IDMProposals`: speed-limit fractions x lateral offsets of the
route centreline, following the forecast obstacles and the red on-route connectors) over the core's horizon, and
appends them, in the ego frame, to the candidates the scorer ranks. The scorer, its forecast and the emergency
brake are FlowDrive*'s own; a sampled candidate still wins a tie (the proposals come after it).

Differences from :class:`~flowdrive_planner.planning.pdm_closed.PdmClosedCore`: the centreline is the core's route
centreline of this step (not the one of the first step), the leaders come from the core's forecast settings, the
speed limit is that of the core's current lane, and a red connector is ignored while ego's box lies inside it at
this step (PDM-Closed remembers every connector ego has been inside). Off by default; ``config/core/official.yaml``
pins it off.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import FrozenSet, Optional

import numpy as np
from shapely.geometry import Polygon

from flowdrive_planner.config_mapping import check_types
from flowdrive_planner.geometry import global_to_local_poses
from flowdrive_planner.planning.idm_proposals import IDMProposalConfig, IDMProposals, leader_obstacles
from flowdrive_planner.planning.proposal_path import ProposalPath
from flowdrive_planner.scene import Lane, Scene
from flowdrive_planner.scoring import ForecastConfig, RouteCenterline, build_scoring_context, ego_box_coords
from flowdrive_planner.state_index import StateIndex

__all__ = ["IDMCandidateConfig", "idm_candidates"]


def _core_proposals() -> IDMProposalConfig:
    return IDMProposalConfig(proposal_steps=40, trajectory_steps=40)


@dataclass(frozen=True)
class IDMCandidateConfig:
    """The IDM proposals as extra FlowDrive* candidates (one YAML node).

    ``proposals.proposal_steps`` and ``proposals.dt_s`` must equal the core's ``horizon_steps`` and ``dt_s``
    (:class:`~flowdrive_planner.planning.core.CoreConfig` checks); ``trajectory_steps`` is not used.
    """

    enabled: bool = False  # append the IDM proposals to the scored candidates
    proposals: IDMProposalConfig = field(default_factory=_core_proposals)  # PDM-Closed's 15 (5 speeds x 3 offsets)

    def __post_init__(self) -> None:
        check_types(self)


def idm_candidates(
    scene: Scene,
    route: Optional[RouteCenterline],
    lane: Optional[Lane],
    config: IDMCandidateConfig,
    forecast: ForecastConfig,
    collided: FrozenSet[str] = frozenset(),
) -> np.ndarray:
    """The IDM proposals of ``scene`` as ego-frame candidates ``[L * V, T, 3]`` (``T = proposals.proposal_steps``,
    rear-axle poses ``dt_s`` apart, the current pose excluded); ``[0, T, 3]`` without a usable route centreline.

    ``collided``: obstacle tokens ego has overlapped before (not followed, as in the scorer).
    """
    steps = config.proposals.proposal_steps
    if route is None or len(route.points) < 2:
        return np.zeros((0, steps, 3))
    try:
        path = ProposalPath.from_points(np.asarray(route.points, dtype=np.float64))
    except ValueError:  # a centreline of one distinct point
        return np.zeros((0, steps, 3))
    context, _ = build_scoring_context(scene, forecast, path.points, collided)
    ego_state = context.ego_state
    footprint = Polygon(ego_box_coords(ego_state, context.vehicle)[:4])
    red = context.red_lights
    inside = {lane_id for lane_id, area in zip(red.lane_ids, red.polygons) if area.contains(footprint)}
    generator = IDMProposals(
        path,
        leader_obstacles(scene, context, inside),
        ego_state[[StateIndex.X, StateIndex.Y, StateIndex.HEADING]],
        float(ego_state[StateIndex.VELOCITY_X]),
        None if lane is None else lane.speed_limit_mps,
        context.vehicle,
        config.proposals,
    )
    poses = generator.proposals()  # [K, T + 1, 3] global, row 0 on the path
    return global_to_local_poses(poses[:, 1:], np.asarray(scene.ego.pose, dtype=np.float64))
