"""Fixtures of the run_training wrapper tests. The devkit is imported inside the fixtures, so that this file loads
without it (the test modules skip themselves with ``pytest.importorskip("nuplan")``)."""

from __future__ import annotations

from typing import Any

import pytest
import torch


@pytest.fixture(autouse=True, scope="module")
def one_thread() -> Any:
    """One torch thread (tiny networks; several threads only contend on the shared CI cores)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Three devkit scenarios through the model's own three feature builders and target builder, cached, read
    back from the cache and collated like the devkit's training data loader."""
    from nuplan.planning.training.preprocessing.feature_collate import FeatureCollate

    from tests.nuplan.devkit_world import RoadScenario
    from tests.nuplan.training.wrapper_helpers import scenario_dataset, small_model

    model = small_model()
    scenarios = [RoadScenario(start_x=x) for x in (-10.0, 0.0, 10.0)]
    cache = tmp_path_factory.mktemp("feature_cache")
    filled = [scenario_dataset(model, scenarios, cache)[index] for index in range(len(scenarios))]  # py_func=cache
    assert len(filled) == len(scenarios)
    dataset = scenario_dataset(model, scenarios, cache)  # py_func=train: read from the cache
    return FeatureCollate()([dataset[index] for index in range(len(scenarios))])
