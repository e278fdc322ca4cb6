"""The lanes feature: the nearest lanes with their lights, speed limits and route flags, and the route lanes.

:class:`LanesFeature` holds ``lanes [Nl, P, 12]`` (:class:`~flowdrive_planner.features.LaneChannel`) with
``lanes_speed_limit [Nl, 1]`` (float32, m/s), ``lanes_has_speed_limit [Nl, 1]`` (bool) and ``lanes_is_route
[Nl, 1]`` (int64), and ``route_lanes [Nr, P, 12]`` with ``route_lanes_speed_limit`` / ``route_lanes_has_speed_limit
[Nr, 1]``, in the ego frame; :class:`LanesFeatureBuilder` builds it with
:func:`~flowdrive_planner.features.build.lane_arrays` (name ``flow_drive_lanes``).
"""

from __future__ import annotations

from typing import Dict

import numpy as np

from flowdrive_planner.features import LANE_KEYS, lane_arrays
from flowdrive_planner.scene import Scene

from .array_feature import ArrayFeature
from .scene_feature_builder import SceneFeatureBuilder

__all__ = ["LanesFeature", "LanesFeatureBuilder"]


class LanesFeature(ArrayFeature):
    """The seven lane arrays of a sample (leading ``B`` in a batch), see the module docstring."""

    KEYS = LANE_KEYS
    SAMPLE_RANK = 3  # lanes [Nl, P, 12]


class LanesFeatureBuilder(SceneFeatureBuilder):
    """Devkit inputs -> :class:`LanesFeature` (see :class:`SceneFeatureBuilder` for the arguments)."""

    FEATURE = LanesFeature
    NAME = "flow_drive_lanes"

    def arrays(self, scene: Scene) -> Dict[str, np.ndarray]:
        """:func:`~flowdrive_planner.features.build.lane_arrays` of ``scene``."""
        return lane_arrays(scene, self.feature_config)
