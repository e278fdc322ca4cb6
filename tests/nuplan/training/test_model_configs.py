"""The run_training configs (model, objective, splitter, callbacks, metrics) compose in the devkit's training
config and build through the devkit's own builders."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

pytest.importorskip("nuplan")

from omegaconf import OmegaConf

from flowdrive_planner.nuplan.training.ema_callback import FlowDriveEMACallback
from flowdrive_planner.nuplan.training.flow_objective import FlowMatchingObjective
from flowdrive_planner.nuplan.training.model_wrapper import FlowDriveModel
from flowdrive_planner.nuplan.training.safe_checkpoint_callback import SafeCheckpointCallback
from flowdrive_planner.training.augmentation import AugmentationConfig


def test_the_configs_compose_in_the_devkit_training_config_and_build() -> None:
    import nuplan.planning.script as devkit_script
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate
    from nuplan.planning.script.builders.model_builder import build_torch_module_wrapper
    from nuplan.planning.script.builders.objectives_builder import build_objectives
    from nuplan.planning.script.builders.splitter_builder import build_splitter
    from nuplan.planning.script.builders.training_metrics_builder import build_training_metrics

    from flowdrive_planner.nuplan.training.splitter import FractionSplitter

    config_dir = str(Path(devkit_script.__file__).parent / "config" / "training")
    searchpath = (
        "hydra.searchpath=[pkg://flowdrive_planner.config, pkg://nuplan.planning.script.config.common, "
        "pkg://nuplan.planning.script.experiments]"
    )
    overrides = [
        "+training=training_flow_drive_model",
        searchpath,
        "splitter=synthetic",
        "model.network.hidden_dim=32",
        "model.network.num_heads=2",
        "model.network.num_agents=8",
    ]
    with initialize_config_dir(config_dir=config_dir, version_base=None):
        cfg = compose("default_training", overrides=overrides)
    assert cfg.py_func == "train" and cfg.objective_aggregate_mode == "mean"
    model = build_torch_module_wrapper(cfg.model)
    assert isinstance(model, FlowDriveModel)
    assert model.net.config.hidden_dim == 32 and model.net.config.num_agents == 8
    builders = model.get_list_of_required_feature()
    assert len(builders) == 3 and all(b.feature_config.num_agents == 8 for b in builders)  # linked by interpolation
    assert model.future_trajectory_sampling.num_poses == 40
    assert math.isclose(model.future_trajectory_sampling.time_horizon, 4.0)
    objectives = build_objectives(cfg)
    assert len(objectives) == 1 and isinstance(objectives[0], FlowMatchingObjective)
    assert objectives[0].augmentation == AugmentationConfig()  # the YAML lists the defaults
    assert build_training_metrics(cfg) == []
    assert isinstance(build_splitter(cfg.splitter), FractionSplitter)
    callbacks = [instantiate(cfg.callbacks[name]) for name in ("flow_drive_ema_callback", "safe_checkpoint_callback")]
    assert isinstance(callbacks[0], FlowDriveEMACallback) and isinstance(callbacks[1], SafeCheckpointCallback)
    assert "data_augmentation" not in cfg  # the objective augments
    # the model YAML lists every ModelConfig field with its default
    node = OmegaConf.load(Path(__file__).resolve().parents[3] / "config" / "model" / "flow_drive_model.yaml")
    assert FlowDriveModel(network=OmegaConf.to_container(node.network)).net.num_parameters() == 5_533_316
