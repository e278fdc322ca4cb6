"""The shipped run_training launcher (``python -m flowdrive_planner.nuplan.train``): one epoch of the devkit's
training on the synthetic builder with the installed Lightning, and its version logic and 2.x argument mapping."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Dict

import pytest

pytest.importorskip("nuplan")

import pytorch_lightning as pl
import torch

from flowdrive_planner.nuplan.simulation.lightning_checkpoint import read_lightning_checkpoint
from flowdrive_planner.nuplan.train import (
    DEVKIT_TRAINING_SEARCHPATH,
    devkit_training_patches,
    needs_enum_format_fix,
    uses_lightning2_trainer,
    version_tuple,
    with_search_path,
)
from flowdrive_planner.nuplan.training.lightning2_trainer import (
    LegacyHookForwarding,
    TerminateOnNonFiniteLoss,
    lightning2_trainer_arguments,
)

PL2 = version_tuple(pl.__version__) >= (2,)
REPO = Path(__file__).resolve().parents[3]
TYPES = (
    "[stationary_in_traffic,changing_lane,starting_left_turn,high_magnitude_speed,starting_right_turn,"
    "starting_straight_traffic_light_intersection_traversal]"
)
TINY = [
    "model.network.hidden_dim=32",
    "model.network.num_heads=2",
    "model.network.encoder_depth=1",
    "model.network.decoder_depth=1",
    "model.network.mixer_token_dim=16",
    "model.network.mixer_channel_dim=32",
    "model.network.time_frequency_dim=64",
]


def test_one_epoch_through_the_launcher_writes_the_cache_and_loadable_checkpoints(tmp_path: Path) -> None:
    env = dict(os.environ)
    for name in ("data", "maps", "exp"):
        (tmp_path / name).mkdir()
        env[f"NUPLAN_{name.upper()}_ROOT"] = str(tmp_path / name)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["OMP_NUM_THREADS"] = "1"
    cache = tmp_path / "cache"
    command = [
        sys.executable,
        "-m",
        "flowdrive_planner.nuplan.train",
        "py_func=train",
        "+training=training_flow_drive_model",
        "scenario_builder=synthetic",
        "scenario_filter=synthetic",
        "scenario_builder.per_type=1",
        f"scenario_builder.types={TYPES}",
        "splitter=synthetic",
        "splitter.val_fraction=0.34",  # 6 logs: 4 train, 2 validation
        f"cache.cache_path={cache}",
        "worker=sequential",
        "gpu=false",
        "lightning.trainer.params.max_epochs=1",
        "lightning.trainer.params.limit_train_batches=2",
        "lightning.trainer.params.limit_val_batches=1",
        "data_loader.params.batch_size=2",
        "data_loader.params.num_workers=0",
        "experiment_uid=launcher",
        *TINY,
    ]
    done = subprocess.run(command, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    run = tmp_path / "exp" / "exp" / "training" / "flow_drive_model" / "launcher"
    # the devkit's feature preprocessor cached three features and the target of each of the 6 scenarios
    assert len(list(cache.rglob("*.gz"))) == 6 * 4
    assert len(list(cache.rglob("trajectory.gz"))) == 6
    # the devkit's ModelCheckpointAtEpochEnd (its 1.x on_epoch_end hook) and its top-1 checkpoint on loss/val_loss
    epoch_checkpoint = run / "checkpoints" / "epoch=0.ckpt"
    assert epoch_checkpoint.is_file()
    (best,) = list((run / "best_model").glob("*.ckpt"))
    assert list(run.glob("events.out.tfevents.*"))
    payload = torch.load(best, map_location="cpu", weights_only=PL2)  # 2.x: SafeCheckpointCallback's plain values
    assert payload["global_step"] == 2  # limit_train_batches
    if PL2:
        assert payload["epoch"] == 0  # (1.x stores the next epoch)
        assert payload["callbacks"]  # the checkpoint callbacks' states
        net = read_lightning_checkpoint(best)  # the planner's loader (weights_only=True)
        assert net.config.hidden_dim == 32  # the command-line network reached the checkpoint


@pytest.mark.parametrize(
    ("text", "expected"),
    [("2.6.6", (2, 6, 6)), ("1.3.8", (1, 3, 8)), ("1.3.8.post1", (1, 3, 8)), ("2.1.0rc1", (2, 1, 0)), ("3", (3,))],
)
def test_version_tuple_reads_the_release_numbers(text: str, expected: Any) -> None:
    assert version_tuple(text) == expected


def test_a_version_without_a_number_is_refused() -> None:
    with pytest.raises(ValueError, match="not a version: 'dev'"):
        version_tuple("dev")


def test_the_enum_fix_is_for_old_lightning_on_new_python_only() -> None:
    assert needs_enum_format_fix((1, 3, 8), (3, 11))
    assert needs_enum_format_fix((1, 5, 10), (3, 12))
    assert not needs_enum_format_fix((1, 3, 8), (3, 9))
    assert not needs_enum_format_fix((1, 6, 0), (3, 11))
    assert not needs_enum_format_fix((2, 6, 6), (3, 11))


def test_the_trainer_builder_choice_by_lightning_version() -> None:
    assert uses_lightning2_trainer((2, 0, 0))
    assert uses_lightning2_trainer((2, 6, 6))
    assert not uses_lightning2_trainer((1, 3, 8))
    assert not uses_lightning2_trainer((1, 5, 10))
    with pytest.raises(RuntimeError, match=r"pytorch-lightning 1\.9\.5 cannot run"):
        uses_lightning2_trainer((1, 9, 5))


def test_the_search_path_is_added_unless_given() -> None:
    assert with_search_path(["py_func=train"]) == ["py_func=train", DEVKIT_TRAINING_SEARCHPATH]
    own = "hydra.searchpath=[pkg://mine]"
    assert with_search_path(["py_func=train", own]) == ["py_func=train", own]
    assert DEVKIT_TRAINING_SEARCHPATH.startswith("hydra.searchpath=[pkg://flowdrive_planner.config, ")


def test_the_patches_replace_the_devkit_builder_and_are_undone() -> None:
    import nuplan.planning.training.experiments.training as devkit_training
    from nuplan.planning.training.data_loader.datamodule import DataModule

    from flowdrive_planner.nuplan.training.lightning2_trainer import build_lightning2_trainer

    builder, transfer = devkit_training.build_trainer, DataModule.transfer_batch_to_device
    with devkit_training_patches((2, 6, 6), (3, 11)) as applied:
        assert applied == ["build_trainer", "DataModule.transfer_batch_to_device"]
        assert devkit_training.build_trainer is build_lightning2_trainer
        # 2.x passes dataloader_idx; the devkit's hook takes (batch, device) and moves the features
        features = {"trajectory": _Movable()}
        moved = DataModule.transfer_batch_to_device(None, (features, {}, ["s"]), torch.device("cpu"), 0)  # type: ignore[arg-type]
        assert moved[0]["trajectory"].device_seen == torch.device("cpu") and moved[2] == ["s"]
    assert devkit_training.build_trainer is builder
    assert DataModule.transfer_batch_to_device is transfer
    with devkit_training_patches((1, 3, 8), (3, 9)) as applied:  # the devkit's own setup: nothing to patch
        assert applied == []
        assert devkit_training.build_trainer is builder


class _Movable:
    """A stand-in feature that records the device it was moved to."""

    device_seen: Any = None

    def to_device(self, device: torch.device) -> _Movable:
        self.device_seen = device
        return self


def _devkit_params(**changes: Any) -> Dict[str, Any]:
    """The devkit's default_lightning trainer params after update_config_for_training on CPU, and ``changes``."""
    params: Dict[str, Any] = {
        "max_time": "00:16:00:00",
        "max_epochs": 20,
        "check_val_every_n_epoch": 1,
        "val_check_interval": 1.0,
        "limit_train_batches": 1.0,
        "limit_val_batches": 1.0,
        "limit_test_batches": 1.0,
        "gpus": None,
        "accelerator": None,
        "precision": 32,
        "amp_level": None,
        "num_nodes": 1,
        "auto_scale_batch_size": False,
        "auto_lr_find": False,
        "terminate_on_nan": True,
        "num_sanity_val_steps": 0,
        "fast_dev_run": False,
        "accumulate_grad_batches": 1,
        "track_grad_norm": -1,
        "gradient_clip_val": 5.0,
        "gradient_clip_algorithm": "norm",
        "checkpoint_callback": True,
    }
    params.update(changes)
    return params


def test_the_devkit_cpu_params_map_to_lightning2_and_build_a_trainer() -> None:
    arguments = lightning2_trainer_arguments(_devkit_params())
    assert arguments.terminate_on_nan and arguments.ckpt_path is None
    assert arguments.params == {
        "max_time": "00:16:00:00",
        "max_epochs": 20,
        "check_val_every_n_epoch": 1,
        "val_check_interval": 1.0,
        "limit_train_batches": 1.0,
        "limit_val_batches": 1.0,
        "limit_test_batches": 1.0,
        "precision": "32-true",
        "num_nodes": 1,
        "num_sanity_val_steps": 0,
        "fast_dev_run": False,
        "accumulate_grad_batches": 1,
        "gradient_clip_val": 5.0,
        "gradient_clip_algorithm": "norm",
        "enable_checkpointing": True,
        "accelerator": "cpu",
        "devices": 1,
        "strategy": "auto",
    }
    if PL2:
        trainer = pl.Trainer(logger=False, enable_progress_bar=False, **arguments.params)
        assert trainer.max_epochs == 20 and trainer.gradient_clip_val == 5.0


def test_the_devkit_gpu_params_map_to_ddp_and_mixed_precision() -> None:
    arguments = lightning2_trainer_arguments(
        _devkit_params(gpus=-1, accelerator="ddp", precision=16, amp_level="O2", resume_from_checkpoint="/r/e.ckpt")
    )
    assert (arguments.params["accelerator"], arguments.params["devices"], arguments.params["strategy"]) == (
        "gpu",
        -1,
        "ddp",
    )
    assert arguments.params["precision"] == "16-mixed"
    assert "amp_level" not in arguments.params and "gpus" not in arguments.params
    assert arguments.ckpt_path == "/r/e.ckpt" and "resume_from_checkpoint" not in arguments.params


@pytest.mark.parametrize(
    ("field", "value"), [("auto_lr_find", True), ("auto_scale_batch_size", "power"), ("track_grad_norm", 2)]
)
def test_a_removed_trainer_feature_switched_on_names_the_field(field: str, value: Any) -> None:
    with pytest.raises(ValueError, match=rf"lightning\.trainer\.params\.{field}="):
        lightning2_trainer_arguments(_devkit_params(**{field: value}))


class _OldStyleCallback(pl.Callback):
    """Records the 1.x hooks it receives."""

    def __init__(self) -> None:
        self.calls: list = []

    def on_epoch_start(self, trainer: Any, pl_module: Any) -> None:
        self.calls.append("on_epoch_start")

    def on_epoch_end(self, trainer: Any, pl_module: Any) -> None:
        self.calls.append("on_epoch_end")

    def on_batch_end(self, trainer: Any, pl_module: Any) -> None:
        self.calls.append("on_batch_end")


class _Trainer:
    """A stand-in trainer with a callback list and a step counter."""

    def __init__(self, *callbacks: Any) -> None:
        self.callbacks = list(callbacks)
        self.global_step = 7


def test_the_legacy_hooks_are_forwarded_to_the_other_callbacks() -> None:
    old = _OldStyleCallback()
    forwarding = LegacyHookForwarding()
    trainer = _Trainer(old, forwarding, pl.Callback())
    forwarding.on_train_epoch_start(trainer, None)  # type: ignore[arg-type]
    forwarding.on_train_batch_end(trainer, None, {"loss": torch.tensor(1.0)}, None, 0)  # type: ignore[arg-type]
    forwarding.on_train_batch_end(trainer, None, {"loss": torch.tensor(1.0)}, None, 1)  # type: ignore[arg-type]
    forwarding.on_train_epoch_end(trainer, None)  # type: ignore[arg-type]
    assert old.calls == ["on_epoch_start", "on_batch_end", "on_batch_end", "on_epoch_end"]


def test_a_non_finite_training_loss_stops_with_the_step() -> None:
    callback = TerminateOnNonFiniteLoss()
    trainer = _Trainer()
    callback.on_train_batch_end(trainer, None, {"loss": torch.tensor(0.5)}, None, 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"training loss is nan at global step 7"):
        callback.on_train_batch_end(trainer, None, {"loss": torch.tensor(float("nan"))}, None, 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"training loss is inf"):
        callback.on_train_batch_end(trainer, None, torch.tensor(float("inf")), None, 0)  # type: ignore[arg-type]
