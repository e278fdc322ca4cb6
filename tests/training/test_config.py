"""Training config files, overrides and errors; the loss CSV rewind; checkpoint pruning."""

from __future__ import annotations

from pathlib import Path

import pytest

from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.training.checkpoints import checkpoint_path, latest_checkpoint, prune_checkpoints
from flowdrive_planner.training.config import TrainingConfig, load_training_config
from flowdrive_planner.training.loss_log import COLUMNS, LossLog, read_loss_log
from tests.conftest import REPO_ROOT

CONFIGS = REPO_ROOT / "config" / "training"


def test_paper_config_is_the_published_setup() -> None:
    config = load_training_config(CONFIGS / "paper.yaml")
    assert config.model == ModelConfig()
    assert (config.loop.batch_size, config.loop.grad_accum_steps, config.loop.seed) == (350, 1, 33)
    assert (config.optim.lr, config.optim.weight_decay, config.optim.grad_clip_norm) == (5e-4, 1e-5, 5.0)
    assert (config.optim.warmup_steps, config.optim.ema_max_decay) == (1500, 0.9999)
    assert (config.data.balance, config.data.num_clusters, config.augmentation.probability) == ("cluster", 20, 0.8)
    assert config.augmentation.high[1:3] == (0.75, 0.35)


def test_files_list_every_field_and_overrides_apply() -> None:
    defaults = TrainingConfig().to_dict()
    for name in ("paper.yaml", "small_cpu.yaml"):
        from omegaconf import OmegaConf

        written = OmegaConf.to_container(OmegaConf.load(CONFIGS / name))
        assert isinstance(written, dict)
        for section, values in defaults.items():
            if section != "model":
                assert set(written[section]) == set(values), (name, section)
    config = load_training_config(
        CONFIGS / "small_cpu.yaml", ["loop.max_steps=7", "data.path=/data", "model.dropout=0.1"]
    )
    assert (config.loop.max_steps, config.data.path, config.model.dropout) == (7, "/data", 0.1)
    assert TrainingConfig.from_dict(config.to_dict()) == config


def test_bad_configs_raise_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"TrainingConfig.loop: unknown keys \['max_stepz'\]"):
        load_training_config(None, ["loop.max_stepz=3"])
    with pytest.raises(ValueError, match=r"TrainingConfig\.data\.balance: expected one of \['none', 'scenario'"):
        load_training_config(None, ["data.balance=cluster_based"])
    with pytest.raises(ValueError, match="expected key=value"):
        load_training_config(None, ["loop.max_steps"])
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_training_config(tmp_path / "missing.yaml")


def test_loss_log_rewind_drops_later_and_torn_rows(tmp_path: Path) -> None:
    log = LossLog(tmp_path / "losses.csv")
    for step in (1, 2, 3):
        log.append({name: float(step) for name in COLUMNS} | {"loss": 0.1 * step})
    with open(tmp_path / "losses.csv", "a") as stream:
        stream.write("4,0,0.4")  # a row torn by a kill
    log.rewind(2)
    assert [row["step"] for row in read_loss_log(tmp_path / "losses.csv")] == [1.0, 2.0]
    assert read_loss_log(tmp_path / "losses.csv")[1]["loss"] == 0.2
    LossLog(tmp_path / "other.csv", enabled=False).append({})  # rank != 0: nothing written, nothing checked
    assert not (tmp_path / "other.csv").exists()


def test_prune_keeps_the_newest_checkpoints(tmp_path: Path) -> None:
    for step in (5, 10, 15, 20):
        checkpoint_path(tmp_path, step).write_bytes(b"x")
    (tmp_path / ".step_00000025.pt.123.tmp").write_bytes(b"partial")
    removed = prune_checkpoints(tmp_path, keep=2)
    assert [p.name for p in removed] == ["step_00000005.pt", "step_00000010.pt"]
    assert latest_checkpoint(tmp_path) == checkpoint_path(tmp_path, 20)
