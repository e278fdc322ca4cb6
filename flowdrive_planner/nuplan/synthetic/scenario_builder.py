"""The embedded world's scenario builder and map factory for the devkit (``scenario_builder=synthetic``)."""

from __future__ import annotations

import logging
from typing import Any, Dict, Iterable, List, Optional, Sequence, Set, Type

from nuplan.common.maps.abstract_map import AbstractMap
from nuplan.common.maps.abstract_map_factory import AbstractMapFactory
from nuplan.planning.scenario_builder.abstract_scenario import AbstractScenario
from nuplan.planning.scenario_builder.abstract_scenario_builder import AbstractScenarioBuilder, RepartitionStrategy
from nuplan.planning.scenario_builder.scenario_filter import ScenarioFilter
from nuplan.planning.utils.multithreading.worker_pool import WorkerPool

from flowdrive_planner.nuplan.synthetic.scenario import MAP_PREFIX, SyntheticScenario, synthetic_world
from flowdrive_planner.world.simulation.suite import load_suite
from flowdrive_planner.world.synthetic.map_styles import DEFAULT_MAP_STYLE

__all__ = ["SyntheticMapFactory", "SyntheticScenarioBuilder"]

LOG = logging.getLogger(__name__)


class SyntheticMapFactory(AbstractMapFactory):
    """Builds the map of a synthetic scenario from its name (``synthetic-<seed>-<type>``)."""

    def build_map_from_name(self, map_name: str) -> AbstractMap:
        if not map_name.startswith(MAP_PREFIX) or "-" not in map_name[len(MAP_PREFIX) :]:
            raise ValueError(f"SyntheticMapFactory.map_name: expected '{MAP_PREFIX}<seed>-<type>', got {map_name!r}")
        seed, scenario_type = map_name[len(MAP_PREFIX) :].split("-", 1)
        return synthetic_world(int(seed), scenario_type)[1]


class SyntheticScenarioBuilder(AbstractScenarioBuilder):
    """The scenarios of an embedded-world suite (``config/suite/<suite>.yaml``) for the devkit.

    The devkit's ``ScenarioFilter`` narrows them: ``scenario_types``, ``scenario_tokens``,
    ``num_scenarios_per_type`` and ``limit_total_scenarios`` (an int count or a fraction) apply; ``log_names`` and
    ``map_names`` apply only when one of them is synthetic (``synthetic_<seed>`` / ``synthetic-...``), so the
    devkit's default filter (a nuPlan log name) leaves the suite whole. Other fields are ignored.

    Args:
        suite: the suite name ("synthetic-val").
        per_type: only the first ``per_type`` cases of each type (null: all).
        types: only these types (null: all of the suite).
        vehicle_parameters: the devkit's ego vehicle node (kept for the devkit configs that read it; the synthetic
            logs always use the Pacifica geometry, which the scenarios report).
    """

    def __init__(
        self,
        suite: str = "synthetic-val",
        per_type: Optional[int] = None,
        types: Optional[Sequence[str]] = None,
        vehicle_parameters: Optional[Any] = None,
    ) -> None:
        if per_type is not None and int(per_type) < 1:
            raise ValueError(f"SyntheticScenarioBuilder.per_type: expected >= 1 or None, got {per_type!r}")
        self.suite = str(suite)
        self.per_type = None if per_type is None else int(per_type)
        self.types = None if types is None else tuple(str(t) for t in types)
        self.vehicle_parameters = vehicle_parameters

    @classmethod
    def get_scenario_type(cls) -> Type[AbstractScenario]:
        return SyntheticScenario

    def get_map_factory(self) -> AbstractMapFactory:
        return SyntheticMapFactory()

    @property
    def repartition_strategy(self) -> RepartitionStrategy:
        return RepartitionStrategy.INLINE

    def all_scenarios(self) -> List[SyntheticScenario]:
        """The suite's scenarios after ``per_type`` and ``types`` (nothing is generated yet).

        Raises:
            ValueError: a suite of another map style than ``standard`` (the devkit scenarios are standard-style
                only; run such a suite with ``flowdrive simulate``).
        """
        cases, _ = load_suite(self.suite, per_type=self.per_type, only_types=self.types)
        styles = sorted({case.map_style for case in cases} - {DEFAULT_MAP_STYLE})
        if styles:
            raise ValueError(
                f"SyntheticScenarioBuilder.suite: {self.suite!r} uses the {styles} map style; the devkit adapter "
                f"builds {DEFAULT_MAP_STYLE} scenarios only (run that suite with flowdrive simulate --suite "
                f"{self.suite})"
            )
        return [SyntheticScenario(case.seed, case.scenario_type) for case in cases]

    def get_scenarios(self, scenario_filter: ScenarioFilter, worker: WorkerPool) -> List[AbstractScenario]:
        scenarios = self.all_scenarios()
        scenarios = _apply_filter(scenarios, scenario_filter)
        LOG.info("synthetic scenario builder: %d scenarios of suite %s", len(scenarios), self.suite)
        return list(scenarios)


def _synthetic_names(names: Optional[Iterable[str]], prefix: str) -> Optional[Set[str]]:
    wanted = set(names or ())
    return wanted if any(name.startswith(prefix) for name in wanted) else None


def _apply_filter(scenarios: List[SyntheticScenario], scenario_filter: ScenarioFilter) -> List[SyntheticScenario]:
    """``scenarios`` narrowed by the filter fields the builder honours (see :class:`SyntheticScenarioBuilder`)."""
    if scenario_filter.scenario_types:
        types = set(scenario_filter.scenario_types)
        scenarios = [s for s in scenarios if s.scenario_type in types]
    if scenario_filter.scenario_tokens:
        tokens = set(scenario_filter.scenario_tokens)
        scenarios = [s for s in scenarios if s.token in tokens]
    logs = _synthetic_names(scenario_filter.log_names, "synthetic_")
    if logs is not None:
        scenarios = [s for s in scenarios if s.log_name in logs]
    elif scenario_filter.log_names:
        LOG.info("synthetic scenario builder: ignoring the nuPlan log_names of the scenario filter")
    maps = _synthetic_names(scenario_filter.map_names, MAP_PREFIX)
    if maps is not None:
        scenarios = [s for s in scenarios if f"{MAP_PREFIX}{s.seed}-{s.scenario_type}" in maps]
    if scenario_filter.num_scenarios_per_type is not None:
        counts: Dict[str, int] = {}
        kept = []
        for scenario in scenarios:
            counts[scenario.scenario_type] = counts.get(scenario.scenario_type, 0) + 1
            if counts[scenario.scenario_type] <= int(scenario_filter.num_scenarios_per_type):
                kept.append(scenario)
        scenarios = kept
    limit = scenario_filter.limit_total_scenarios
    if limit is not None:
        if isinstance(limit, float) and 0.0 < limit <= 1.0:
            scenarios = scenarios[: max(1, round(limit * len(scenarios)))]
        else:
            scenarios = scenarios[: int(limit)]
    return scenarios
