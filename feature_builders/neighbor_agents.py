"""The neighbour-agents feature: the ego current state and the neighbour history (the agents of the scene).

:class:`NeighborAgentsFeature` holds ``ego_current_state [10]`` (:class:`~flowdrive_planner.features.EgoChannel`)
and ``neighbor_agents_past [Na, H, 11]`` (:class:`~flowdrive_planner.features.AgentChannel`), float32 in the ego
frame; :class:`NeighborAgentsFeatureBuilder` builds it with
:func:`~flowdrive_planner.features.build.neighbor_arrays` (name ``flow_drive_neighbor_agents``).
"""

from __future__ import annotations

from typing import Dict

import numpy as np

from flowdrive_planner.features import NEIGHBOR_KEYS, neighbor_arrays
from flowdrive_planner.scene import Scene

from .array_feature import ArrayFeature
from .scene_feature_builder import SceneFeatureBuilder

__all__ = ["NeighborAgentsFeature", "NeighborAgentsFeatureBuilder"]


class NeighborAgentsFeature(ArrayFeature):
    """``ego_current_state [10]`` and ``neighbor_agents_past [Na, H, 11]`` of a sample (leading ``B`` in a batch)."""

    KEYS = NEIGHBOR_KEYS
    SAMPLE_RANK = 1  # ego_current_state [10]


class NeighborAgentsFeatureBuilder(SceneFeatureBuilder):
    """Devkit inputs -> :class:`NeighborAgentsFeature` (see :class:`SceneFeatureBuilder` for the arguments)."""

    FEATURE = NeighborAgentsFeature
    NAME = "flow_drive_neighbor_agents"

    def arrays(self, scene: Scene) -> Dict[str, np.ndarray]:
        """:func:`~flowdrive_planner.features.build.neighbor_arrays` of ``scene``."""
        return neighbor_arrays(scene, self.feature_config)
