"""Shared pieces of the run_training wrapper tests (imported after ``pytest.importorskip("nuplan")``): a tiny network
config, the model and the devkit training dataset (the fixtures are in conftest.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Tuple

import pytorch_lightning as pl
import torch
from nuplan.planning.training.data_loader.scenario_dataset import ScenarioDataset
from nuplan.planning.training.preprocessing.feature_preprocessor import FeaturePreprocessor

from flowdrive_planner.nuplan.training.model_wrapper import FlowDriveModel

__all__ = ["PL2", "SMALL", "Batch", "scenario_dataset", "small_model"]

SMALL = {
    "hidden_dim": 32,
    "num_heads": 2,
    "encoder_depth": 1,
    "decoder_depth": 1,
    "mixer_token_dim": 16,
    "mixer_channel_dim": 32,
    "time_frequency_dim": 64,
    "dropout": 0.0,
    "drop_path": 0.0,
}
PL2 = int(pl.__version__.split(".")[0]) >= 2
Batch = Tuple[Dict[str, Any], Dict[str, Any], List[Any]]


def small_model(seed: int = 0, **kwargs: Any) -> FlowDriveModel:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return FlowDriveModel(network=SMALL, **kwargs)


def scenario_dataset(model: FlowDriveModel, scenarios: List[Any], cache: Path) -> ScenarioDataset:
    """The devkit's training dataset over ``scenarios`` with the model's builders and a feature cache at ``cache``
    (what ``run_training`` builds: ``py_func=cache`` fills the cache, ``py_func=train`` reads it)."""
    preprocessor = FeaturePreprocessor(
        cache_path=str(cache),
        force_feature_computation=False,
        feature_builders=model.get_list_of_required_feature(),
        target_builders=model.get_list_of_computed_target(),
    )
    return ScenarioDataset(scenarios, preprocessor)
