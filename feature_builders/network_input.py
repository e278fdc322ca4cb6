"""The FlowDrive network input from the three features: the builders a model lists and their assembly.

:func:`flow_drive_feature_builders` gives the three builders (neighbour agents, static objects, lanes) over one
shared :class:`~flowdrive_planner.feature_builders.scene_source.SceneSource`, so a scenario or simulation step is
converted to a scene once for all three. :func:`assemble_features` joins their features (under their unique names,
as the devkit passes them to a model) into :class:`~flowdrive_planner.features.FlowDriveFeatures`, which checks
every shape, dtype and batch size. Together they give exactly :func:`~flowdrive_planner.features.build_features`
of the scene.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Optional, Tuple, Type

import torch

from flowdrive_planner.features import FlowDriveFeatures

from .lanes import LanesFeatureBuilder
from .neighbor_agents import NeighborAgentsFeatureBuilder
from .scene_feature_builder import SceneFeatureBuilder
from .scene_source import SceneSource
from .static_objects import StaticObjectsFeatureBuilder

__all__ = ["FEATURE_BUILDER_TYPES", "FEATURE_NAMES", "assemble_features", "flow_drive_feature_builders"]

FEATURE_BUILDER_TYPES: Tuple[Type[SceneFeatureBuilder], ...] = (
    NeighborAgentsFeatureBuilder,
    StaticObjectsFeatureBuilder,
    LanesFeatureBuilder,
)
FEATURE_NAMES = tuple(builder.get_feature_unique_name() for builder in FEATURE_BUILDER_TYPES)


def flow_drive_feature_builders(
    features: Optional[Mapping[str, Any]] = None, conversion: Optional[Mapping[str, Any]] = None
) -> List[SceneFeatureBuilder]:
    """The three builders of the FlowDrive inputs, in :data:`FEATURE_BUILDER_TYPES` order, sharing one scene source.

    Args:
        features: :class:`~flowdrive_planner.features.FeatureConfig` fields (None: the released layout).
        conversion: :class:`~flowdrive_planner.nuplan.simulation.convert.ConversionConfig` fields (None: defaults).
    """
    scenes = SceneSource(conversion)
    return [builder(features, scenes=scenes) for builder in FEATURE_BUILDER_TYPES]


def assemble_features(features: Mapping[str, Any]) -> FlowDriveFeatures:
    """The network input of the three features in ``features`` (name -> feature; other entries are ignored).

    The features are all samples or all batches of one size; the result is a sample or a batch like them, with the
    arrays as tensors (numpy arrays are shared, not copied).

    Raises:
        ValueError: a feature is missing or of another type (the message names the expected and found entries), or
            the arrays do not form valid :class:`FlowDriveFeatures`.
    """
    tensors: Dict[str, torch.Tensor] = {}
    for builder in FEATURE_BUILDER_TYPES:
        name, expected = builder.get_feature_unique_name(), builder.FEATURE
        feature = features.get(name)
        if not isinstance(feature, expected):
            found = {key: type(value).__name__ for key, value in features.items()}
            raise ValueError(f"FlowDrive features: expected a {expected.__name__} under {name!r}, got {found}")
        tensors.update(feature.tensors())
    return FlowDriveFeatures(**tensors)
