""":class:`SceneSource`: devkit inputs -> :class:`~flowdrive_planner.scene.Scene`, converted once per scenario or step.

The first half of the one feature path (devkit objects -> ``Scene`` -> :mod:`flowdrive_planner.features`): the
three feature builders ask their source for the scene and compute their key group from it. Builders sharing one
source (:func:`~flowdrive_planner.feature_builders.network_input.flow_drive_feature_builders`) convert each scenario
and each simulation step once: the source remembers the last scenario object and the last ``PlannerInput`` object
(by identity, so no stale scene is ever returned for another input) with its scene.

- A scenario is converted at its iteration 0 with a fresh
  :class:`~flowdrive_planner.nuplan.simulation.convert.SceneConverter` (scenarios do not share a route).
- Simulation steps go through one converter that persists across steps (its map caches and repaired route), like
  the planner's; a new ``PlannerInitialization`` starts a new route.
"""

from __future__ import annotations

import threading
from typing import Any, Dict, Mapping, Optional, Tuple, Union

from nuplan.planning.scenario_builder.abstract_scenario import AbstractScenario
from nuplan.planning.simulation.planner.abstract_planner import PlannerInitialization, PlannerInput

from flowdrive_planner.nuplan.simulation.convert import ConversionConfig, SceneConverter
from flowdrive_planner.scene import Scene

__all__ = ["SceneSource"]


class SceneSource:
    """The scene of a devkit scenario or simulation step, remembered for the last one of each.

    Args:
        conversion: a :class:`ConversionConfig` or its fields (None: defaults).
    """

    def __init__(self, conversion: Union[ConversionConfig, Mapping[str, Any], None] = None) -> None:
        if isinstance(conversion, ConversionConfig):
            self.config = conversion
        else:
            self.config = ConversionConfig.from_dict(conversion)
        self._reset_runtime()

    def _reset_runtime(self) -> None:
        self._converter: Optional[SceneConverter] = None
        self._last_scenario: Optional[Tuple[AbstractScenario, Scene]] = None
        self._last_step: Optional[Tuple[PlannerInput, PlannerInitialization, Scene]] = None
        self._lock = threading.Lock()

    def __getstate__(self) -> Dict[str, Any]:
        """Settings only (the converter's caches and the remembered scenes stay in the process)."""
        return {"config": self.config}

    def __setstate__(self, state: Dict[str, Any]) -> None:
        self.config = state["config"]
        self._reset_runtime()

    def from_scenario(self, scenario: AbstractScenario) -> Scene:
        """The scene of ``scenario`` at its iteration 0 (converted once for consecutive calls with it)."""
        last = self._last_scenario
        if last is not None and last[0] is scenario:
            return last[1]
        scene = SceneConverter(self.config).from_scenario(scenario, 0)
        self._last_scenario = (scenario, scene)
        return scene

    def from_simulation(self, current_input: PlannerInput, initialization: PlannerInitialization) -> Scene:
        """The scene of a simulation step (converted once for consecutive calls with the same input objects)."""
        with self._lock:  # the step converter is stateful: one conversion at a time
            last = self._last_step
            if last is not None and last[0] is current_input and last[1] is initialization:
                return last[2]
            if self._converter is None:
                self._converter = SceneConverter(self.config)
            scene = self._converter.from_planner_input(current_input, initialization)
            self._last_step = (current_input, initialization, scene)
            return scene
