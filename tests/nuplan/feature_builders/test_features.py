"""The three FlowDrive features: each survives the devkit's feature cache, collates, unpacks and moves; together they
assemble into the network input."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Type

import numpy as np
import pytest

pytest.importorskip("nuplan")

import torch
from flowdrive_planner.feature_builders.array_feature import ArrayFeature
from flowdrive_planner.feature_builders.lanes import LanesFeature
from flowdrive_planner.feature_builders.neighbor_agents import NeighborAgentsFeature
from flowdrive_planner.feature_builders.network_input import (
    FEATURE_BUILDER_TYPES,
    FEATURE_NAMES,
    assemble_features,
    flow_drive_feature_builders,
)
from flowdrive_planner.feature_builders.static_objects import StaticObjectsFeature
from nuplan.planning.training.preprocessing.utils.feature_cache import FeatureCachePickle

from flowdrive_planner.features import FlowDriveFeatures
from tests.nuplan.devkit_world import RoadScenario

BATCH_SHAPES = {
    "flow_drive_neighbor_agents": (2, 10),
    "flow_drive_static_objects": (2, 5, 10),
    "flow_drive_lanes": (2, 70, 20, 12),
}


def _assert_equal(first: ArrayFeature, second: ArrayFeature) -> None:
    assert type(first) is type(second) and list(first.data) == list(second.data)
    for key in first.KEYS:
        torch.testing.assert_close(torch.as_tensor(first.data[key]), torch.as_tensor(second.data[key]), rtol=0, atol=0)


@pytest.fixture(scope="module")
def features() -> Dict[str, ArrayFeature]:
    scenario = RoadScenario()
    return {b.get_feature_unique_name(): b.get_features_from_scenario(scenario) for b in flow_drive_feature_builders()}


@pytest.mark.parametrize("name", FEATURE_NAMES)
def test_each_feature_survives_the_devkit_cache_and_collates(
    features: Dict[str, ArrayFeature], name: str, tmp_path: Path
) -> None:
    feature = features[name]
    assert all(isinstance(value, np.ndarray) for value in feature.data.values())  # the cacheable form
    assert not feature.is_batched and feature.batch_size == 1
    cache = FeatureCachePickle()  # the devkit's run_training cache: serialize(), gzip-pickled
    assert cache.store_computed_feature_to_folder(tmp_path / name, feature)
    assert (tmp_path / f"{name}.gz").is_file()
    builder = next(b for b in FEATURE_BUILDER_TYPES if b.get_feature_unique_name() == name)
    restored = cache.load_computed_feature_from_folder(tmp_path / name, builder.get_feature_type())
    _assert_equal(feature, restored)
    batch = type(feature).collate([feature.to_feature_tensor(), restored])
    assert batch.is_batched and batch.batch_size == 2
    assert tuple(batch.data[feature.KEYS[0]].shape) == BATCH_SHAPES[name]
    assert all(isinstance(value, torch.Tensor) for value in batch.data.values())
    again = type(feature).collate([batch, feature])  # a batch and a sample concatenate
    assert again.batch_size == 3
    samples = batch.unpack()
    assert len(samples) == 2 and not samples[1].is_batched
    _assert_equal(samples[1], feature)  # type: ignore[arg-type]
    assert feature.unpack() == [feature]
    assert batch.to_device(torch.device("cpu")).data[feature.KEYS[0]].device.type == "cpu"
    assert type(feature).__name__ in repr(feature)


def test_the_three_features_assemble_into_the_network_input(features: Dict[str, ArrayFeature]) -> None:
    sample = assemble_features(features)
    assert isinstance(sample, FlowDriveFeatures) and not sample.is_batched
    for name, feature in features.items():
        for key, value in feature.data.items():
            assert getattr(sample, key).numpy().tobytes() == value.tobytes(), (name, key)
    batch = assemble_features({name: type(f).collate([f, f]) for name, f in features.items()})
    assert batch.is_batched and batch.batch_size == 2
    torch.testing.assert_close(batch[1].lanes, sample.lanes, rtol=0, atol=0)


def test_a_missing_or_mixed_feature_is_rejected_with_its_name(features: Dict[str, ArrayFeature]) -> None:
    with pytest.raises(ValueError, match="flow_drive_static_objects"):
        assemble_features({k: v for k, v in features.items() if k != "flow_drive_static_objects"})
    swapped = {**features, "flow_drive_lanes": features["flow_drive_static_objects"]}
    with pytest.raises(ValueError, match="expected a LanesFeature under 'flow_drive_lanes'"):
        assemble_features(swapped)
    batched = {**features, "flow_drive_lanes": LanesFeature.collate([features["flow_drive_lanes"]] * 2)}
    with pytest.raises(ValueError, match=r"FlowDriveFeatures\.lanes: expected shape"):
        assemble_features(batched)  # a batch of 2 next to samples


@pytest.mark.parametrize(
    ("feature_type", "missing"),
    [
        (NeighborAgentsFeature, "ego_current_state"),
        (StaticObjectsFeature, "static_objects"),
        (LanesFeature, "lanes_is_route"),
    ],
)
def test_a_feature_with_missing_keys_is_rejected_with_their_names(
    feature_type: Type[ArrayFeature], missing: str
) -> None:
    with pytest.raises(ValueError, match=missing):
        feature_type.deserialize({key: np.zeros(1) for key in feature_type.KEYS if key != missing})
    with pytest.raises(ValueError, match="at least one"):
        feature_type.collate([])


def test_collate_refuses_another_feature_type(features: Dict[str, Any]) -> None:
    with pytest.raises(ValueError, match="LanesFeature samples only"):
        LanesFeature.collate([features["flow_drive_lanes"], features["flow_drive_static_objects"]])
