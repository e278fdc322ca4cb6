"""Fine-tuning: ``loop.init_checkpoint`` starts a run from a model file's weights (the EMA too); a checkpoint to
resume from wins; a model file of another network is refused."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import torch

from flowdrive_planner.model.checkpoint import save_checkpoint
from flowdrive_planner.model.net import FlowDriveNet
from flowdrive_planner.training.config import DataConfig, LoopConfig, TrainingConfig
from flowdrive_planner.training.trainer import Trainer
from tests.training.helpers import TINY


def _config(data: Path, output: Path, init: str) -> TrainingConfig:
    loop = LoopConfig(output_dir=str(output), max_steps=2, batch_size=4, progress=False, init_checkpoint=init)
    return TrainingConfig(data=DataConfig(path=str(data), balance="none"), model=TINY, loop=loop)


def _model_file(path: Path, seed: int) -> FlowDriveNet:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = FlowDriveNet(TINY)
    save_checkpoint(path, net)
    return net


def test_a_run_starts_from_the_model_files_weights(exported_dataset: Path, tmp_path: Path) -> None:
    source = _model_file(tmp_path / "start.pt", seed=7)
    fresh = Trainer(_config(exported_dataset, tmp_path / "fresh", ""))
    tuned = Trainer(_config(exported_dataset, tmp_path / "tuned", str(tmp_path / "start.pt")))
    for name, value in source.state_dict().items():
        assert torch.equal(tuned.net.state_dict()[name], value), name
    shadow = tuned.ema.state_dict()["shadow"]
    assert shadow and all(torch.equal(value, source.state_dict()[name]) for name, value in shadow.items())
    differs = [n for n, v in source.state_dict().items() if not torch.equal(fresh.net.state_dict()[n], v)]
    assert differs, "the fresh run must not start from the model file"
    tuned.fit()
    assert (tmp_path / "tuned" / "model.pt").is_file()
    # A resumed run continues from its own checkpoint, not from the model file.
    again = Trainer(_config(exported_dataset, tmp_path / "tuned", str(tmp_path / "start.pt")))
    assert again.step == 2
    assert any(not torch.equal(again.net.state_dict()[n], v) for n, v in source.state_dict().items())


def test_a_model_file_of_another_network_is_refused(exported_dataset: Path, tmp_path: Path) -> None:
    save_checkpoint(tmp_path / "other.pt", FlowDriveNet(replace(TINY, hidden_dim=16)))
    with pytest.raises(ValueError, match=r"init_checkpoint: .*other\.pt has model config"):
        Trainer(_config(exported_dataset, tmp_path / "run", str(tmp_path / "other.pt")))
    with pytest.raises(FileNotFoundError, match="init_checkpoint"):
        Trainer(_config(exported_dataset, tmp_path / "run", str(tmp_path / "missing.pt")))
