""":class:`FlowDriveFeatureBuilder`: the devkit feature builder of the FlowDrive inputs.

Both devkit entry points go through the same path, devkit objects -> :class:`~flowdrive_planner.scene.Scene`
(:class:`~flowdrive_planner.nuplan.simulation.convert.SceneConverter`) ->
:func:`~flowdrive_planner.features.build_features`, so training features (``get_features_from_scenario``, cached
with ``run_training py_func=cache``) equal the ones the planner sees in simulation (``get_features_from_simulation``).
The one builder yields all inputs: neighbour agents, static objects, lanes and route lanes (a split into three
builders would only repeat the conversion).
"""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Type

from flowdrive_planner.feature_builders.flow_drive_feature import FlowDriveModelFeature
from nuplan.planning.scenario_builder.abstract_scenario import AbstractScenario
from nuplan.planning.simulation.planner.abstract_planner import PlannerInitialization, PlannerInput
from nuplan.planning.training.preprocessing.feature_builders.abstract_feature_builder import AbstractFeatureBuilder
from nuplan.planning.training.preprocessing.features.abstract_model_feature import AbstractModelFeature

from flowdrive_planner.features import FeatureConfig, build_features
from flowdrive_planner.nuplan.simulation.convert import ConversionConfig, SceneConverter
from flowdrive_planner.scene import Scene

__all__ = ["FlowDriveFeatureBuilder"]


class FlowDriveFeatureBuilder(AbstractFeatureBuilder):
    """Devkit inputs -> :class:`FlowDriveModelFeature` (unbatched, raw units).

    Args:
        features: :class:`FeatureConfig` fields (None: the released layout).
        conversion: :class:`ConversionConfig` fields (None: defaults).
    """

    def __init__(
        self, features: Optional[Mapping[str, Any]] = None, conversion: Optional[Mapping[str, Any]] = None
    ) -> None:
        self.feature_config = FeatureConfig(**dict(features or {}))
        self.conversion_config = ConversionConfig.from_dict(conversion)
        self._converter: Optional[SceneConverter] = None

    def __getstate__(self) -> Dict[str, Any]:
        """Settings only (the converter's map caches stay in the process)."""
        state = dict(self.__dict__)
        state["_converter"] = None
        return state

    @classmethod
    def get_feature_type(cls) -> Type[AbstractModelFeature]:
        """Inherited."""
        return FlowDriveModelFeature

    @classmethod
    def get_feature_unique_name(cls) -> str:
        """Inherited: the key of the feature in the model's feature dict and its cache file name."""
        return "flow_drive_features"

    def scene_from_scenario(self, scenario: AbstractScenario, iteration: int = 0) -> Scene:
        """The scene of ``scenario`` at ``iteration`` (a fresh converter: scenarios do not share a route)."""
        return SceneConverter(self.conversion_config).from_scenario(scenario, iteration)

    def scene_from_simulation(self, current_input: PlannerInput, initialization: PlannerInitialization) -> Scene:
        """The scene of a simulation step (the converter's caches persist across steps)."""
        if self._converter is None:
            self._converter = SceneConverter(self.conversion_config)
        return self._converter.from_planner_input(current_input, initialization)

    def get_features_from_scenario(self, scenario: AbstractScenario) -> FlowDriveModelFeature:
        """Inherited: the features of the scenario's initial frame."""
        return FlowDriveModelFeature.from_features(
            build_features(self.scene_from_scenario(scenario), self.feature_config)
        )

    def get_features_from_simulation(
        self, current_input: PlannerInput, initialization: PlannerInitialization
    ) -> FlowDriveModelFeature:
        """Inherited: the features of the current simulation step."""
        scene = self.scene_from_simulation(current_input, initialization)
        return FlowDriveModelFeature.from_features(build_features(scene, self.feature_config))
