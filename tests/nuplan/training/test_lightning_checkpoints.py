"""Lightning checkpoints of the run_training wrapper for the planner: state dicts through the planner's loader, the
EMA callback during a Lightning fit, checkpoints written during EMA validation."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List

import pytest

pytest.importorskip("nuplan")

import pytorch_lightning as pl
import torch
from flowdrive_planner.feature_builders.network_input import assemble_features
from nuplan.planning.training.modeling.lightning_module_wrapper import LightningModuleWrapper
from omegaconf import OmegaConf
from torch.utils.data import DataLoader

from flowdrive_planner.model import CheckpointError
from flowdrive_planner.model.ema import EMA
from flowdrive_planner.model.loading import clear_network_cache
from flowdrive_planner.nuplan.simulation.lightning_checkpoint import (
    convert_lightning_checkpoint,
    sanitize_lightning_checkpoint,
)
from flowdrive_planner.nuplan.simulation.planner import load_planner_network
from flowdrive_planner.nuplan.training.ema_callback import FlowDriveEMACallback
from flowdrive_planner.nuplan.training.flow_objective import FlowMatchingObjective
from flowdrive_planner.nuplan.training.model_wrapper import FlowDriveModel
from flowdrive_planner.nuplan.training.safe_checkpoint_callback import SafeCheckpointCallback
from tests.nuplan.training.wrapper_helpers import PL2, SMALL, Batch, small_model


def _lightning_module(model: FlowDriveModel) -> LightningModuleWrapper:
    optimizer = OmegaConf.create({"_target_": "torch.optim.Adam", "_convert_": "all", "lr": 1e-3})
    return LightningModuleWrapper(
        model=model, objectives=[FlowMatchingObjective({})], metrics=[], batch_size=3, optimizer=optimizer
    )


def _outputs(net: Any, batch: Batch) -> torch.Tensor:
    features = assemble_features(batch[0])
    x_t = torch.randn(3, 40, 4, generator=torch.Generator().manual_seed(5))
    with torch.no_grad():
        return net(features, x_t, torch.tensor([0.1, 0.5, 0.9]))


def test_a_lightning_state_dict_loads_through_load_planner_network(batch: Batch, tmp_path: Path) -> None:
    model = small_model()
    module = _lightning_module(model)
    ema = EMA(model.net)
    model.attach_ema(ema)
    ema.update(model.net)
    with torch.no_grad():  # the trained weights move on; the EMA keeps the old ones
        for parameter in model.net.parameters():
            parameter.add_(0.05)
    raw = _outputs(model.net, batch)
    with ema.averaged(model.net):
        averaged = _outputs(model.net, batch)
    assert not torch.allclose(raw, averaged)
    checkpoint: Dict[str, Any] = {
        "epoch": 1,
        "global_step": 3,
        "pytorch-lightning_version": pl.__version__,
        "state_dict": module.state_dict(),
        "hyper_parameters": dict(module.hparams),
    }
    unsafe = tmp_path / "unsafe.ckpt"
    torch.save(checkpoint, unsafe)
    clear_network_cache()
    with pytest.raises(CheckpointError, match="weights_only=True"):
        load_planner_network(str(unsafe), "lightning", torch.device("cpu"), None)
    dropped = sanitize_lightning_checkpoint(checkpoint)
    assert dropped == [
        "hyper_parameters['objectives'][0] (flowdrive_planner.nuplan.training.flow_objective.FlowMatchingObjective)"
    ]
    assert checkpoint["hyper_parameters"]["optimizer"] == {
        "_target_": "torch.optim.Adam",
        "_convert_": "all",
        "lr": 1e-3,
    }
    path = tmp_path / "epoch=1.ckpt"
    torch.save(checkpoint, path)
    net = load_planner_network(str(path), "lightning", torch.device("cpu"), None)
    assert net.config == model.net.config and not net.training
    torch.testing.assert_close(_outputs(net, batch), averaged, rtol=0, atol=0)  # the EMA weights by default
    converted = convert_lightning_checkpoint(path, tmp_path / "raw.pt", use_ema=False)
    torch.testing.assert_close(
        _outputs(load_planner_network(str(converted), "flowdrive", torch.device("cpu"), None), batch),
        raw,
        rtol=0,
        atol=0,
    )
    # the devkit's own loader path (ml_planner) accepts the sanitized file and restores the model
    restored = LightningModuleWrapper.load_from_checkpoint(str(path), model=small_model(seed=1)).model
    torch.testing.assert_close(_outputs(restored.net, batch), raw, rtol=0, atol=0)
    # a foreign Lightning checkpoint is named as such
    other = tmp_path / "other.ckpt"
    torch.save({"state_dict": {"model.weight": torch.zeros(2)}}, other)
    with pytest.raises(CheckpointError, match="model=flow_drive_model"):
        load_planner_network(str(other), "lightning", torch.device("cpu"), None)
    clear_network_cache()


def test_extra_state_of_another_network_config_is_rejected_naming_the_field() -> None:
    state = small_model().state_dict()
    other = FlowDriveModel(network={**SMALL, "hidden_dim": 16})
    with pytest.raises(ValueError, match="hidden_dim"):
        other.load_state_dict({**other.state_dict(), "_extra_state": state["_extra_state"]})


def _identity(item: Any) -> Any:
    return item


def _trainer(max_steps: int, callbacks: List[pl.Callback]) -> pl.Trainer:
    if PL2:
        options: Dict[str, Any] = {
            "enable_checkpointing": False,
            "enable_progress_bar": False,
            "enable_model_summary": False,
            "accelerator": "cpu",
            "devices": 1,
        }
    else:
        options = {"checkpoint_callback": False, "progress_bar_refresh_rate": 0, "weights_summary": None}
    return pl.Trainer(
        max_steps=max_steps,
        max_epochs=1,
        logger=False,
        num_sanity_val_steps=0,
        limit_val_batches=1,
        callbacks=callbacks,
        **options,
    )


def test_lightning_fit_with_the_ema_callback_saves_a_checkpoint_the_planner_loads(batch: Batch, tmp_path: Path) -> None:
    model = small_model()
    module = _lightning_module(model)
    callback = FlowDriveEMACallback(max_decay=0.9999)
    loader = DataLoader([batch] * 3, batch_size=None, collate_fn=_identity)
    trainer = _trainer(3, [callback, SafeCheckpointCallback()])
    trainer.fit(module, loader, DataLoader([batch], batch_size=None, collate_fn=_identity))  # positional: PL 1.x / 2.x
    ema = model.ema
    assert ema is not None and ema.num_updates == 3  # one update per optimizer step
    raw = _outputs(model.net, batch)
    with ema.averaged(model.net):
        averaged = _outputs(model.net, batch)
        model.eval()
        with torch.no_grad():
            expected_val = FlowMatchingObjective({}).compute(model(batch[0]), batch[1], batch[2])
    assert not torch.allclose(raw, averaged)
    # validation ran on the EMA weights, and the trained weights came back afterwards
    torch.testing.assert_close(trainer.callback_metrics["loss/val_loss"], expected_val)
    path = tmp_path / "fit.ckpt"
    trainer.save_checkpoint(str(path))
    clear_network_cache()
    if PL2:  # the callback made the file loadable with weights_only=True
        net = load_planner_network(str(path), "lightning", torch.device("cpu"), None)
    else:  # Lightning 1.x checkpoints need the trusted conversion
        with pytest.raises(CheckpointError, match="convert_lightning_checkpoint"):
            load_planner_network(str(path), "lightning", torch.device("cpu"), None)
        net = load_planner_network(
            str(convert_lightning_checkpoint(path, tmp_path / "fit.pt", trusted=True)),
            "flowdrive",
            torch.device("cpu"),
            None,
        )
    torch.testing.assert_close(_outputs(net, batch), averaged, rtol=0, atol=0)
    clear_network_cache()
    # resume: a fresh module restores the EMA from the model's extra state when the callback attaches it
    fresh = _lightning_module(small_model(seed=2))
    fresh.load_state_dict(torch.load(path, weights_only=False)["state_dict"])
    restored = FlowDriveEMACallback().ema(fresh)
    assert restored.num_updates == 3
    for name, value in ema.shadow.items():
        torch.testing.assert_close(restored.shadow[name], value, rtol=0, atol=0)


def test_a_checkpoint_written_during_ema_validation_keeps_the_trained_weights(batch: Batch) -> None:
    model = small_model()
    module = _lightning_module(model)
    callback = FlowDriveEMACallback()
    ema = callback.ema(module)
    with torch.no_grad():
        for parameter in model.net.parameters():
            parameter.add_(0.05)
    trained = {name: p.detach().clone() for name, p in model.net.named_parameters()}
    callback.on_validation_start(None, module)  # type: ignore[arg-type]  # the EMA weights are swapped in
    for name, p in model.net.named_parameters():
        torch.testing.assert_close(p, ema.shadow[name], rtol=0, atol=0)
    checkpoint = {"state_dict": module.state_dict()}  # what Lightning 1.x saves during validation
    callback.on_save_checkpoint(None, module, checkpoint)  # type: ignore[arg-type]
    callback.on_validation_end(None, module)  # type: ignore[arg-type]
    for name, value in trained.items():
        torch.testing.assert_close(checkpoint["state_dict"][f"model.net.{name}"], value, rtol=0, atol=0)
        torch.testing.assert_close(dict(model.net.named_parameters())[name], value, rtol=0, atol=0)
    shadow = checkpoint["state_dict"]["model._extra_state"]["ema"]["shadow"]
    assert all(torch.equal(shadow[name], ema.shadow[name]) for name in trained)
