"""The one scene -> features path: :func:`build_features` (raw SI units, ego frame, unbatched).

Both worlds (nuPlan adapters and the synthetic generator) produce a :class:`~flowdrive_planner.scene.Scene`; this
function turns it into the network inputs. The frame is anchored at the current ego rear axle
(``scene.ego.pose``). Normalization is a separate step
(:class:`~flowdrive_planner.features.normalize.FeatureNormalizer`). ``docs/features.md`` has the channel tables
and every difference from the official preprocessing.

The inputs fall into three independent groups, each computed by its own function from the scene alone:
:func:`neighbor_arrays` (:data:`NEIGHBOR_KEYS`: the ego current state and the neighbour history),
:func:`static_arrays` (:data:`STATIC_KEYS`) and :func:`lane_arrays` (:data:`LANE_KEYS`: lanes, route lanes and
their side arrays). :func:`build_features` is their union; the devkit feature builders
(:mod:`flowdrive_planner.feature_builders`) compute one group each.
"""

from __future__ import annotations

from typing import Dict

import numpy as np
import torch

from flowdrive_planner.features.agents import neighbor_agents_past, static_objects_features
from flowdrive_planner.features.config import FeatureConfig
from flowdrive_planner.features.ego import ego_current_state
from flowdrive_planner.features.lanes import lane_features
from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.scene import Scene

__all__ = [
    "LANE_KEYS",
    "NEIGHBOR_KEYS",
    "STATIC_KEYS",
    "build_features",
    "lane_arrays",
    "neighbor_arrays",
    "static_arrays",
]

NEIGHBOR_KEYS = ("ego_current_state", "neighbor_agents_past")
STATIC_KEYS = ("static_objects",)
LANE_KEYS = (
    "lanes",
    "lanes_speed_limit",
    "lanes_has_speed_limit",
    "lanes_is_route",
    "route_lanes",
    "route_lanes_speed_limit",
    "route_lanes_has_speed_limit",
)

_DEFAULT_CONFIG = FeatureConfig()


def _anchor(scene: Scene, config: FeatureConfig, caller: str) -> np.ndarray:
    """``[3]`` float64 global ego rear-axle pose of ``scene``, after checking both argument types."""
    if not isinstance(scene, Scene):
        raise ValueError(f"{caller}: scene: expected a Scene, got {type(scene).__name__}")
    if not isinstance(config, FeatureConfig):
        raise ValueError(f"{caller}: config: expected a FeatureConfig, got {type(config).__name__}")
    return np.asarray(scene.ego.pose, dtype=np.float64)


def neighbor_arrays(scene: Scene, config: FeatureConfig = _DEFAULT_CONFIG) -> Dict[str, np.ndarray]:
    """:data:`NEIGHBOR_KEYS` of ``scene``: ego_current_state ``[10]`` and neighbor_agents_past ``[Na, H, 11]``
    (float32, ego frame; see :class:`~flowdrive_planner.features.layout.EgoChannel` / ``AgentChannel``).

    Raises:
        ValueError: if ``scene`` or ``config`` has the wrong type.
    """
    anchor = _anchor(scene, config, "neighbor_arrays")
    agents, _ = neighbor_agents_past(scene.agents, anchor, config)
    return {"ego_current_state": ego_current_state(scene.ego, config), "neighbor_agents_past": agents}


def static_arrays(scene: Scene, config: FeatureConfig = _DEFAULT_CONFIG) -> Dict[str, np.ndarray]:
    """:data:`STATIC_KEYS` of ``scene``: static_objects ``[Ns, 10]`` (float32, ego frame, ``StaticChannel``).

    Raises:
        ValueError: if ``scene`` or ``config`` has the wrong type.
    """
    anchor = _anchor(scene, config, "static_arrays")
    return {"static_objects": static_objects_features(scene.static_objects, anchor, config)}


def lane_arrays(scene: Scene, config: FeatureConfig = _DEFAULT_CONFIG) -> Dict[str, np.ndarray]:
    """:data:`LANE_KEYS` of ``scene``: lanes ``[Nl, P, 12]`` with lanes_speed_limit ``[Nl, 1]`` (m/s),
    lanes_has_speed_limit ``[Nl, 1]`` (bool), lanes_is_route ``[Nl, 1]`` (int64); route_lanes ``[Nr, P, 12]`` with
    its two side arrays ``[Nr, 1]`` (ego frame, ``LaneChannel``).

    Raises:
        ValueError: if ``scene`` or ``config`` has the wrong type.
    """
    anchor = _anchor(scene, config, "lane_arrays")
    lanes = lane_features(scene.map, scene.traffic_lights, scene.route_roadblock_ids, anchor, config)
    return {
        "lanes": lanes.lanes,
        "lanes_speed_limit": lanes.lanes_speed_limit,
        "lanes_has_speed_limit": lanes.lanes_has_speed_limit,
        "lanes_is_route": lanes.lanes_is_route,
        "route_lanes": lanes.route_lanes,
        "route_lanes_speed_limit": lanes.route_lanes_speed_limit,
        "route_lanes_has_speed_limit": lanes.route_lanes_has_speed_limit,
    }


def build_features(scene: Scene, config: FeatureConfig = _DEFAULT_CONFIG) -> FlowDriveFeatures:
    """Unbatched raw FlowDrive features of ``scene`` in its ego frame: the union of the three groups.

    Shapes with the default ``config``: ego_current_state [10]; neighbor_agents_past [32, 21, 11];
    static_objects [5, 10]; lanes [70, 20, 12] with lanes_speed_limit [70, 1] (m/s), lanes_has_speed_limit [70, 1]
    (bool), lanes_is_route [70, 1] (int64); route_lanes [25, 20, 12] with its two side arrays [25, 1]. Padding rows
    and points are exactly zero; a scene without agents or map gives valid all-padding tensors.

    Raises:
        ValueError: if ``scene`` or ``config`` has the wrong type.
    """
    _anchor(scene, config, "build_features")
    arrays = {**neighbor_arrays(scene, config), **static_arrays(scene, config), **lane_arrays(scene, config)}
    return FlowDriveFeatures(**{name: torch.from_numpy(value) for name, value in arrays.items()})
