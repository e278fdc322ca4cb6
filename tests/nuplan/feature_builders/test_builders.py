"""The three devkit feature builders: together exactly the one feature path (devkit objects -> Scene ->
build_features) from a scenario and along a simulation, one scene conversion per scenario or step, each usable alone."""

from __future__ import annotations

import pickle
from typing import Any, ClassVar, Dict, List, Mapping

import numpy as np
import pytest

pytest.importorskip("nuplan")

from flowdrive_planner.feature_builders.lanes import LanesFeature, LanesFeatureBuilder
from flowdrive_planner.feature_builders.neighbor_agents import NeighborAgentsFeature, NeighborAgentsFeatureBuilder
from flowdrive_planner.feature_builders.network_input import (
    FEATURE_NAMES,
    assemble_features,
    flow_drive_feature_builders,
)
from flowdrive_planner.feature_builders.static_objects import StaticObjectsFeature, StaticObjectsFeatureBuilder

from flowdrive_planner.features import LANE_KEYS, NEIGHBOR_KEYS, STATIC_KEYS, FeatureConfig, build_features
from flowdrive_planner.nuplan.simulation.convert import ConversionConfig, SceneConverter
from flowdrive_planner.nuplan.synthetic.scenario import SyntheticScenario
from tests.nuplan.devkit_world import RoadScenario, simulation_input, simulation_steps

SYNTHETIC = [
    (1_000_010_000, "starting_left_turn"),
    (1_000_010_001, "changing_lane"),
    (7, "waiting_for_pedestrian_to_cross"),
    (8, "nudging_around_parked_vehicle"),
]


def _arrays(features: Mapping[str, Any]) -> Dict[str, np.ndarray]:
    """Every array of the three features by official key."""
    arrays: Dict[str, np.ndarray] = {}
    for name in FEATURE_NAMES:
        arrays.update({key: np.asarray(value) for key, value in features[name].data.items()})
    return arrays


def _assert_identical(arrays: Mapping[str, np.ndarray], reference: Mapping[str, Any]) -> None:
    """Same keys, dtypes, shapes and bytes."""
    assert sorted(arrays) == sorted(reference)
    for key, value in reference.items():
        expected = np.asarray(value)
        assert arrays[key].dtype == expected.dtype and arrays[key].shape == expected.shape, key
        assert arrays[key].tobytes() == expected.tobytes(), key


def _from_scenario(builders: List[Any], scenario: Any) -> Dict[str, Any]:
    return {b.get_feature_unique_name(): b.get_features_from_scenario(scenario) for b in builders}


def _from_simulation(builders: List[Any], current_input: Any, initialization: Any) -> Dict[str, Any]:
    return {
        b.get_feature_unique_name(): b.get_features_from_simulation(current_input, initialization) for b in builders
    }


class _CountingConverter(SceneConverter):
    """A SceneConverter that counts its conversions (in a class-level list, shared by every instance)."""

    calls: ClassVar[List[str]] = []

    def from_scenario(self, scenario: Any, iteration: int = 0) -> Any:
        self.calls.append("scenario")
        return super().from_scenario(scenario, iteration)

    def from_planner_input(self, current_input: Any, initialization: Any) -> Any:
        self.calls.append("step")
        return super().from_planner_input(current_input, initialization)


@pytest.fixture
def counted(monkeypatch: pytest.MonkeyPatch) -> List[str]:
    import flowdrive_planner.feature_builders.scene_source as scene_source

    calls: List[str] = []
    monkeypatch.setattr(_CountingConverter, "calls", calls)
    monkeypatch.setattr(scene_source, "SceneConverter", _CountingConverter)
    return calls


# --------------------------------------------------------------------------------------------------------------------
def test_the_builders_are_the_three_groups_in_order_over_one_scene_source() -> None:
    builders = flow_drive_feature_builders(features={"num_agents": 8}, conversion={"map_radius_m": 60.0})
    assert [type(b) for b in builders] == [
        NeighborAgentsFeatureBuilder,
        StaticObjectsFeatureBuilder,
        LanesFeatureBuilder,
    ]
    assert [b.get_feature_type() for b in builders] == [NeighborAgentsFeature, StaticObjectsFeature, LanesFeature]
    assert FEATURE_NAMES == ("flow_drive_neighbor_agents", "flow_drive_static_objects", "flow_drive_lanes")
    assert [b.get_feature_unique_name() for b in builders] == list(FEATURE_NAMES)
    assert (NeighborAgentsFeature.KEYS, StaticObjectsFeature.KEYS, LanesFeature.KEYS) == (
        NEIGHBOR_KEYS,
        STATIC_KEYS,
        LANE_KEYS,
    )
    assert all(b.scenes is builders[0].scenes for b in builders)
    assert all(b.feature_config.num_agents == 8 and b.conversion_config.map_radius_m == 60.0 for b in builders)


def test_scenario_and_simulation_features_of_one_frame_equal_the_scene_path(counted: List[str]) -> None:
    scenario = RoadScenario(route=("rb2",))  # the route needs repair on both paths
    builders = flow_drive_feature_builders()
    from_scenario = _from_scenario(builders, scenario)
    assert counted == ["scenario"]  # one conversion for the three builders
    current_input, initialization = simulation_input(scenario)
    from_simulation = _from_simulation(builders, current_input, initialization)
    assert counted == ["scenario", "step"]
    reference = build_features(SceneConverter(ConversionConfig()).from_scenario(scenario, 0)).to_official_dict()
    _assert_identical(_arrays(from_scenario), reference)
    _assert_identical(_arrays(from_simulation), reference)
    features = assemble_features(from_scenario)
    assert int(features.lanes_is_route.sum()) == 6  # the repaired route covers every lane of the road
    assert int((features.neighbor_agents_past.abs().sum((-1, -2)) > 0).sum()) == 2
    assert int((features.static_objects.abs().sum(-1) > 0).sum()) == 1  # the cone
    red = features.lanes[:, 0, 10] == 1  # traffic-light one-hot: red channel
    assert int(red.sum()) == 1


@pytest.mark.parametrize(("seed", "scenario_type"), SYNTHETIC)
def test_on_synthetic_scenarios_the_three_builders_give_exactly_the_single_path(
    seed: int, scenario_type: str, counted: List[str]
) -> None:
    """Bit-identical to devkit objects -> SceneConverter -> build_features (what the single builder did), from the
    scenario and at every step of a simulation whose converter persists across steps (map caches, repaired route)."""
    scenario = SyntheticScenario(seed, scenario_type)
    config = ConversionConfig()
    builders = flow_drive_feature_builders()
    _assert_identical(
        _arrays(_from_scenario(builders, scenario)),
        build_features(SceneConverter(config).from_scenario(scenario, 0)).to_official_dict(),
    )
    reference_converter = SceneConverter(config)
    steps = 8
    for current_input, initialization in simulation_steps(scenario, steps):
        expected = build_features(reference_converter.from_planner_input(current_input, initialization))
        _assert_identical(
            _arrays(_from_simulation(builders, current_input, initialization)), expected.to_official_dict()
        )
    assert counted == ["scenario"] + ["step"] * steps  # once each for the three builders (the reference not counted)
    features = assemble_features(_from_scenario(builders, scenario))
    assert int(features.lanes_is_route.sum()) > 0
    assert int((features.neighbor_agents_past.abs().sum((-1, -2)) > 0).sum()) > 0


def test_each_builder_alone_gives_its_keys_of_the_shared_builders() -> None:
    scenario = SyntheticScenario(*SYNTHETIC[0])
    shared = _arrays(_from_scenario(flow_drive_feature_builders(), scenario))
    steps = list(simulation_steps(scenario, 3))
    shared_steps = []
    builders = flow_drive_feature_builders()
    for current_input, initialization in steps:
        shared_steps.append(_arrays(_from_simulation(builders, current_input, initialization)))
    for builder_type in (NeighborAgentsFeatureBuilder, StaticObjectsFeatureBuilder, LanesFeatureBuilder):
        alone = builder_type()
        assert alone.scenes is not builder_type().scenes  # a source of its own
        keys = builder_type.FEATURE.KEYS
        _assert_identical(
            {k: np.asarray(v) for k, v in alone.get_features_from_scenario(scenario).data.items()},
            {k: shared[k] for k in keys},
        )
        for (current_input, initialization), expected in zip(steps, shared_steps):
            feature = alone.get_features_from_simulation(current_input, initialization)
            _assert_identical({k: np.asarray(v) for k, v in feature.data.items()}, {k: expected[k] for k in keys})


def test_the_scene_source_remembers_only_the_same_input_objects(counted: List[str]) -> None:
    builders = flow_drive_feature_builders()
    first, second = RoadScenario(), RoadScenario(start_x=10.0)
    _from_scenario(builders, first)
    _from_scenario(builders, second)
    _from_scenario(builders, first)  # another scenario came in between: converted again
    assert counted == ["scenario"] * 3
    (input_a, initialization), (input_b, _) = simulation_steps(first, 2)
    _from_simulation(builders, input_a, initialization)
    _from_simulation(builders, input_b, initialization)
    assert counted == ["scenario"] * 3 + ["step"] * 2
    other = simulation_input(first)[1]  # a new initialization (a new scenario): converted, not remembered
    _from_simulation(builders, input_b, other)
    assert counted == ["scenario"] * 3 + ["step"] * 3


def test_builders_pickle_without_their_caches_and_keep_sharing_one_source() -> None:
    builders = flow_drive_feature_builders(features={"num_agents": 8}, conversion={"map_radius_m": 60.0})
    current_input, initialization = simulation_input(RoadScenario())
    before = _from_simulation(builders, current_input, initialization)
    clones = pickle.loads(pickle.dumps(builders))
    source = clones[0].scenes
    assert all(clone.scenes is source for clone in clones)  # one pickle keeps the sharing
    assert source._converter is None and source._last_step is None and source._last_scenario is None
    assert clones[0].feature_config == FeatureConfig(num_agents=8) and source.config.map_radius_m == 60.0
    after = _from_simulation(clones, current_input, initialization)
    assert tuple(after["flow_drive_neighbor_agents"].data["neighbor_agents_past"].shape) == (8, 21, 11)
    _assert_identical(_arrays(after), _arrays(before))
