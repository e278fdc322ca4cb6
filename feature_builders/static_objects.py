"""The static-objects feature: the nearest static objects of the scene.

:class:`StaticObjectsFeature` holds ``static_objects [Ns, 10]`` (:class:`~flowdrive_planner.features.StaticChannel`),
float32 in the ego frame; :class:`StaticObjectsFeatureBuilder` builds it with
:func:`~flowdrive_planner.features.build.static_arrays` (name ``flow_drive_static_objects``).
"""

from __future__ import annotations

from typing import Dict

import numpy as np

from flowdrive_planner.features import STATIC_KEYS, static_arrays
from flowdrive_planner.scene import Scene

from .array_feature import ArrayFeature
from .scene_feature_builder import SceneFeatureBuilder

__all__ = ["StaticObjectsFeature", "StaticObjectsFeatureBuilder"]


class StaticObjectsFeature(ArrayFeature):
    """``static_objects [Ns, 10]`` of a sample (leading ``B`` in a batch)."""

    KEYS = STATIC_KEYS
    SAMPLE_RANK = 2  # static_objects [Ns, 10]


class StaticObjectsFeatureBuilder(SceneFeatureBuilder):
    """Devkit inputs -> :class:`StaticObjectsFeature` (see :class:`SceneFeatureBuilder` for the arguments)."""

    FEATURE = StaticObjectsFeature
    NAME = "flow_drive_static_objects"

    def arrays(self, scene: Scene) -> Dict[str, np.ndarray]:
        """:func:`~flowdrive_planner.features.build.static_arrays` of ``scene``."""
        return static_arrays(scene, self.feature_config)
