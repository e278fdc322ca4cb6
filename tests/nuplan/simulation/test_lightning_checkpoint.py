"""run_training checkpoints in the planner: a trusted checkpoint that names our classes at the modules they had before
the adapters were split by concern still converts (the rest: tests/nuplan/training/test_model_wrapper.py)."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import pytest

pytest.importorskip("nuplan")

import torch

from flowdrive_planner.model import CheckpointError, load_checkpoint
from flowdrive_planner.nuplan.simulation.lightning_checkpoint import convert_lightning_checkpoint
from flowdrive_planner.nuplan.training.ema_callback import FlowDriveEMACallback
from flowdrive_planner.nuplan.training.flow_objective import FlowMatchingObjective
from flowdrive_planner.nuplan.training.model_wrapper import FlowDriveModel

SMALL = {"hidden_dim": 32, "num_heads": 2, "encoder_depth": 1, "decoder_depth": 1, "dropout": 0.0, "drop_path": 0.0}
OLD_MODULES = {
    FlowMatchingObjective: "flowdrive_planner.nuplan.flow_objective",
    FlowDriveEMACallback: "flowdrive_planner.nuplan.ema_callback",
}


def test_a_trusted_checkpoint_naming_the_modules_before_the_split_converts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        model = FlowDriveModel(network=SMALL)
    checkpoint = {
        "state_dict": {f"model.{key}": value for key, value in model.state_dict().items()},
        "hyper_parameters": {"objectives": [FlowMatchingObjective({})]},  # Lightning 1.x pickles these
        "callbacks": {FlowDriveEMACallback: {}},  # and keys callback states by class
    }
    path = tmp_path / "old.ckpt"
    with monkeypatch.context() as patch:  # pickle the classes under their old module names
        for cls, old in OLD_MODULES.items():
            patch.setattr(cls, "__module__", old)
            patch.setitem(sys.modules, old, types.SimpleNamespace(**{cls.__name__: cls}))
        torch.save(checkpoint, path)
    assert all(old not in sys.modules for old in OLD_MODULES.values())
    with pytest.raises(CheckpointError, match="convert_lightning_checkpoint"):
        convert_lightning_checkpoint(path, tmp_path / "refused.pt")  # untrusted: refused as before
    converted = convert_lightning_checkpoint(path, tmp_path / "model.pt", trusted=True)
    net = load_checkpoint(converted)
    for name, value in model.net.state_dict().items():
        torch.testing.assert_close(net.state_dict()[name], value, rtol=0, atol=0)


def _plain_checkpoint(model: FlowDriveModel, path: Path) -> Path:
    torch.save({"state_dict": {f"model.{key}": value for key, value in model.state_dict().items()}}, path)
    return path


def test_non_finite_weights_are_refused_unless_allowed(tmp_path: Path) -> None:
    from flowdrive_planner.nuplan.simulation.lightning_checkpoint import (
        network_from_lightning_state,
        read_lightning_checkpoint,
    )

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        model = FlowDriveModel(network=SMALL)
    with torch.no_grad():
        next(model.net.parameters()).view(-1)[0] = float("nan")
    path = _plain_checkpoint(model, tmp_path / "nan.ckpt")
    with pytest.raises(CheckpointError, match="non-finite"):
        read_lightning_checkpoint(path)
    state = torch.load(path, weights_only=True)["state_dict"]
    net = network_from_lightning_state(state, "test", allow_non_finite=True)
    assert not torch.isfinite(next(net.parameters())).all()


def test_a_huge_config_is_refused_before_the_network_is_built(tmp_path: Path) -> None:
    from flowdrive_planner.nuplan.simulation.lightning_checkpoint import read_lightning_checkpoint

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        model = FlowDriveModel(network=SMALL)
    state = {f"model.{key}": value for key, value in model.state_dict().items()}
    key = next(name for name in state if name.endswith("_extra_state"))
    extra = dict(state[key])
    extra["config"] = {**extra["config"], "hidden_dim": 65536, "num_heads": 2}
    state[key] = extra
    path = tmp_path / "huge.ckpt"
    torch.save({"state_dict": state}, path)
    with pytest.raises(CheckpointError, match="expected"):
        read_lightning_checkpoint(path)  # a real 65536-wide network would need tens of GB
