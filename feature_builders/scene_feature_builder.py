""":class:`SceneFeatureBuilder`: the devkit feature builder of one FlowDrive key group.

Both devkit entry points go through the same path: devkit objects -> :class:`~flowdrive_planner.scene.Scene`
(:class:`~flowdrive_planner.feature_builders.scene_source.SceneSource`) -> the group's function of
:mod:`flowdrive_planner.features.build`. So the training features (``get_features_from_scenario``, cached with
``run_training py_func=cache``) equal the ones the planner sees in simulation (``get_features_from_simulation``),
and the three groups together equal :func:`~flowdrive_planner.features.build_features` of the scene.
"""

from __future__ import annotations

from typing import Any, ClassVar, Dict, Mapping, Optional, Type

import numpy as np
from nuplan.planning.scenario_builder.abstract_scenario import AbstractScenario
from nuplan.planning.simulation.planner.abstract_planner import PlannerInitialization, PlannerInput
from nuplan.planning.training.preprocessing.feature_builders.abstract_feature_builder import AbstractFeatureBuilder
from nuplan.planning.training.preprocessing.features.abstract_model_feature import AbstractModelFeature

from flowdrive_planner.features import FeatureConfig
from flowdrive_planner.nuplan.simulation.convert import ConversionConfig
from flowdrive_planner.scene import Scene

from .array_feature import ArrayFeature
from .scene_source import SceneSource

__all__ = ["SceneFeatureBuilder"]


class SceneFeatureBuilder(AbstractFeatureBuilder):
    """Devkit inputs -> one :class:`ArrayFeature` (unbatched, raw units, numpy arrays: the cacheable form).

    A subclass names its feature type (:attr:`FEATURE`), its unique name (:attr:`NAME`, the key in the model's
    feature dict and the cache file name) and its group function (:meth:`arrays`).

    Args:
        features: :class:`FeatureConfig` fields (None: the released layout).
        conversion: :class:`~flowdrive_planner.nuplan.simulation.convert.ConversionConfig` fields (None: defaults);
            ignored when ``scenes`` is given.
        scenes: the scene source to share with other builders (None: a source of this builder's own).
    """

    FEATURE: ClassVar[Type[ArrayFeature]] = ArrayFeature
    NAME: ClassVar[str] = ""

    def __init__(
        self,
        features: Optional[Mapping[str, Any]] = None,
        conversion: Optional[Mapping[str, Any]] = None,
        scenes: Optional[SceneSource] = None,
    ) -> None:
        self.feature_config = FeatureConfig(**dict(features or {}))
        self.scenes = scenes if scenes is not None else SceneSource(conversion)

    @property
    def conversion_config(self) -> ConversionConfig:
        """The conversion settings of the scene source."""
        return self.scenes.config

    def arrays(self, scene: Scene) -> Dict[str, np.ndarray]:
        """The group's arrays of ``scene`` (overridden by each builder)."""
        raise NotImplementedError(f"{type(self).__name__}.arrays")

    @classmethod
    def get_feature_type(cls) -> Type[AbstractModelFeature]:
        """Inherited."""
        return cls.FEATURE

    @classmethod
    def get_feature_unique_name(cls) -> str:
        """Inherited: the key of the feature in the model's feature dict and its cache file name."""
        return cls.NAME

    def get_features_from_scenario(self, scenario: AbstractScenario) -> ArrayFeature:
        """Inherited: the features of the scenario's initial frame."""
        return self.FEATURE(self.arrays(self.scenes.from_scenario(scenario)))

    def get_features_from_simulation(
        self, current_input: PlannerInput, initialization: PlannerInitialization
    ) -> ArrayFeature:
        """Inherited: the features of the current simulation step."""
        return self.FEATURE(self.arrays(self.scenes.from_simulation(current_input, initialization)))
