"""The devkit feature builder: one feature path for scenarios and simulation, and a cacheable feature type."""

from __future__ import annotations

import gzip
import pickle

import pytest

pytest.importorskip("nuplan")

import torch
from flowdrive_planner.feature_builders.flow_drive_feature import FEATURE_KEYS, FlowDriveModelFeature
from flowdrive_planner.feature_builders.flow_drive_feature_builder import FlowDriveFeatureBuilder

from flowdrive_planner.features import FlowDriveFeatures
from tests.nuplan.devkit_world import RoadScenario, simulation_input


def _assert_equal(first: FlowDriveModelFeature, second: FlowDriveModelFeature) -> None:
    for key in FEATURE_KEYS:
        torch.testing.assert_close(torch.as_tensor(first.data[key]), torch.as_tensor(second.data[key]), rtol=0, atol=0)


def test_scenario_and_simulation_features_of_one_frame_are_equal() -> None:
    scenario = RoadScenario(route=("rb2",))  # the route needs repair on both paths
    builder = FlowDriveFeatureBuilder()
    from_scenario = builder.get_features_from_scenario(scenario)
    current_input, initialization = simulation_input(scenario)
    from_simulation = builder.get_features_from_simulation(current_input, initialization)
    _assert_equal(from_scenario, from_simulation)
    features = from_scenario.to_features()
    assert int(features.lanes_is_route.sum()) == 6  # the repaired route covers every lane of the road
    assert int((features.neighbor_agents_past.abs().sum((-1, -2)) > 0).sum()) == 2
    red = features.lanes[:, 0, 10] == 1  # traffic-light one-hot: red channel
    assert int(red.sum()) == 1


def test_the_feature_survives_the_devkit_cache_format_and_collates() -> None:
    feature = FlowDriveFeatureBuilder().get_features_from_scenario(RoadScenario())
    restored = FlowDriveModelFeature.deserialize(
        pickle.loads(gzip.decompress(gzip.compress(pickle.dumps(feature.serialize()))))
    )
    _assert_equal(feature, restored)
    batch = FlowDriveModelFeature.collate([feature.to_feature_tensor(), restored])
    assert batch.is_batched and batch.batch_size == 2
    assert tuple(batch.data["lanes"].shape) == (2, 70, 20, 12)
    FlowDriveFeatures(**batch.data)  # type: ignore[arg-type]  # validates shapes and dtypes
    samples = batch.unpack()
    assert len(samples) == 2
    _assert_equal(samples[1], feature)  # type: ignore[arg-type]
    assert batch.to_device(torch.device("cpu")).data["lanes"].device.type == "cpu"


def test_a_feature_with_missing_keys_is_rejected_with_their_names() -> None:
    with pytest.raises(ValueError, match="lanes_is_route"):
        FlowDriveModelFeature.deserialize({key: 0 for key in FEATURE_KEYS if key != "lanes_is_route"})


def test_builder_pickles_without_its_caches_and_names_its_feature() -> None:
    builder = FlowDriveFeatureBuilder(features={"num_agents": 8}, conversion={"map_radius_m": 60.0})
    current_input, initialization = simulation_input(RoadScenario())
    builder.get_features_from_simulation(current_input, initialization)
    clone = pickle.loads(pickle.dumps(builder))
    assert clone._converter is None
    assert clone.feature_config.num_agents == 8 and clone.conversion_config.map_radius_m == 60.0
    assert FlowDriveFeatureBuilder.get_feature_unique_name() == "flow_drive_features"
    assert FlowDriveFeatureBuilder.get_feature_type() is FlowDriveModelFeature
    feature = clone.get_features_from_simulation(current_input, initialization)
    assert tuple(feature.data["neighbor_agents_past"].shape) == (8, 21, 11)
