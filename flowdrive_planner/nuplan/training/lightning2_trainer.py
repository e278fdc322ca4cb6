"""The devkit's ``build_trainer`` for pytorch-lightning 2.x (the devkit's own one is written for 1.x).

The devkit's training builder passes ``plugins=[DDPPlugin(num_nodes=...)]`` and the 1.x ``Trainer`` arguments
(``gpus``, ``accelerator: ddp``, ``amp_level``, ``terminate_on_nan``, ``checkpoint_callback``,
``resume_from_checkpoint``, ...), all gone in 2.0. :func:`lightning2_trainer_arguments` maps the devkit's
``lightning.trainer.params`` to 2.x arguments (pure; no Lightning import), and :func:`build_lightning2_trainer`
builds the trainer the way the devkit's ``build_trainer`` does (callbacks, TensorBoard logger, the overfitting and
resume branches). The launcher (:mod:`flowdrive_planner.nuplan.train`) puts it in place of the devkit's.

The 1.x callback hooks that 2.0 removed (``on_epoch_start``, ``on_epoch_end``, ``on_batch_end``; the devkit's
``ModelCheckpointAtEpochEnd`` writes ``checkpoints/epoch=E.ckpt`` in ``on_epoch_end``) are forwarded from the
training-epoch and training-batch hooks by :class:`LegacyHookForwarding`, and ``terminate_on_nan`` becomes
:class:`TerminateOnNonFiniteLoss`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional

import pytorch_lightning as pl
import torch
from omegaconf import DictConfig, OmegaConf

logger = logging.getLogger(__name__)

# 1.x ``accelerator`` values that named a distribution method (2.x: ``strategy``)
_LEGACY_DISTRIBUTION = {"ddp", "ddp_spawn", "ddp2", "ddp_cpu", "dp", "ddp_sharded", "horovod"}
# 1.x precision values and their 2.x names
_PRECISION_NAMES = {"16": "16-mixed", "32": "32-true", "64": "64-true", "bf16": "bf16-mixed"}
# 1.x arguments that 2.x removed and that the devkit's config sets to their "off" value
_REMOVED_WHEN_OFF = {"auto_scale_batch_size": False, "auto_lr_find": False, "track_grad_norm": -1}


@dataclass(frozen=True)
class Lightning2TrainerArguments:
    """The devkit's 1.x trainer parameters, mapped to 2.x.

    Attributes:
        params: keyword arguments of ``pl.Trainer`` (2.x names).
        terminate_on_nan: the 1.x ``terminate_on_nan`` (2.x: :class:`TerminateOnNonFiniteLoss`).
        ckpt_path: the 1.x ``resume_from_checkpoint`` (2.x: ``trainer.ckpt_path``), or None.
    """

    params: Dict[str, Any]
    terminate_on_nan: bool
    ckpt_path: Optional[str]


def lightning2_trainer_arguments(params: Mapping[str, Any]) -> Lightning2TrainerArguments:
    """Map the devkit's ``lightning.trainer.params`` (1.x names) to pytorch-lightning 2.x arguments.

    - ``gpus``: None or 0 gives ``accelerator="cpu", devices=1``; otherwise ``accelerator="gpu", devices=gpus``
      (-1: all GPUs).
    - ``accelerator`` ``ddp`` (and the other 1.x distribution names) gives ``strategy="ddp"`` on GPUs (the devkit's
      ``DDPPlugin(find_unused_parameters=False)``; 2.x's DDP has that default), ``"auto"`` on CPU.
    - ``precision`` 16 / 32 / 64 / bf16 become ``16-mixed`` / ``32-true`` / ``64-true`` / ``bf16-mixed``.
    - ``checkpoint_callback`` becomes ``enable_checkpointing``; ``amp_level`` (apex only) is dropped;
      ``terminate_on_nan`` and ``resume_from_checkpoint`` are returned apart.
    - ``auto_scale_batch_size``, ``auto_lr_find`` and ``track_grad_norm`` are dropped at their "off" values.

    Raises:
        ValueError: naming the field, for a removed argument that is switched on.
    """
    remaining = dict(params)
    for name, off in _REMOVED_WHEN_OFF.items():
        value = remaining.pop(name, off)
        if value != off:
            raise ValueError(
                f"lightning.trainer.params.{name}={value!r} has no pytorch-lightning 2.x equivalent in the Trainer; "
                f"set it to {off!r}"
            )
    amp_level = remaining.pop("amp_level", None)
    if amp_level is not None:
        logger.info(
            "lightning.trainer.params.amp_level=%s dropped (apex AMP is not in pytorch-lightning 2.x)", amp_level
        )
    terminate_on_nan = bool(remaining.pop("terminate_on_nan", False))
    ckpt_path = remaining.pop("resume_from_checkpoint", None)
    if "checkpoint_callback" in remaining:
        remaining["enable_checkpointing"] = bool(remaining.pop("checkpoint_callback"))

    gpus = remaining.pop("gpus", None)
    accelerator = remaining.pop("accelerator", None)
    distributed = accelerator in _LEGACY_DISTRIBUTION
    if gpus in (None, 0):
        remaining.setdefault("accelerator", "cpu" if distributed or accelerator is None else accelerator)
        remaining.setdefault("devices", 1)
        remaining.setdefault("strategy", "auto")
    else:
        remaining.setdefault("accelerator", "gpu" if distributed or accelerator is None else accelerator)
        remaining.setdefault("devices", gpus)
        remaining.setdefault("strategy", "ddp" if distributed else "auto")

    precision = remaining.get("precision")
    if precision is not None:
        remaining["precision"] = _PRECISION_NAMES.get(str(precision), precision)
    return Lightning2TrainerArguments(
        params=remaining, terminate_on_nan=terminate_on_nan, ckpt_path=None if ckpt_path is None else str(ckpt_path)
    )


class LegacyHookForwarding(pl.Callback):
    """Calls the 1.x hooks ``on_epoch_start`` / ``on_epoch_end`` / ``on_batch_end`` of the other callbacks, which
    pytorch-lightning 2.x no longer calls, from ``on_train_epoch_start`` / ``on_train_epoch_end`` /
    ``on_train_batch_end`` (1.x also called the epoch hooks around evaluation epochs; the devkit's callbacks only
    need the training ones)."""

    @staticmethod
    def _forward(trainer: pl.Trainer, hook: str, *args: Any) -> None:
        for callback in trainer.callbacks:
            method = getattr(callback, hook, None)
            if callable(method) and not isinstance(callback, LegacyHookForwarding):
                method(*args)

    def on_train_epoch_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Forward ``on_epoch_start(trainer, pl_module)``."""
        self._forward(trainer, "on_epoch_start", trainer, pl_module)

    def on_train_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Forward ``on_epoch_end(trainer, pl_module)``."""
        self._forward(trainer, "on_epoch_end", trainer, pl_module)

    def on_train_batch_end(
        self, trainer: pl.Trainer, pl_module: pl.LightningModule, outputs: Any, batch: Any, batch_idx: int
    ) -> None:
        """Forward ``on_batch_end(trainer, pl_module)``."""
        self._forward(trainer, "on_batch_end", trainer, pl_module)


class TerminateOnNonFiniteLoss(pl.Callback):
    """The 1.x ``terminate_on_nan``: stop with an error when a training step's loss is NaN or infinite."""

    def on_train_batch_end(
        self, trainer: pl.Trainer, pl_module: pl.LightningModule, outputs: Any, batch: Any, batch_idx: int
    ) -> None:
        """Raise ``ValueError`` naming the step when the loss in ``outputs`` is not finite."""
        loss = outputs.get("loss") if isinstance(outputs, Mapping) else outputs
        if isinstance(loss, torch.Tensor) and not bool(torch.isfinite(loss).all()):
            raise ValueError(
                f"the training loss is {loss.detach().cpu().tolist()} at global step {trainer.global_step} "
                "(terminate_on_nan)"
            )


def build_lightning2_trainer(cfg: DictConfig) -> pl.Trainer:
    """The devkit's ``build_trainer(cfg)`` for pytorch-lightning 2.x: the same callbacks, TensorBoard logger,
    overfitting and resume branches, with the parameters of :func:`lightning2_trainer_arguments`."""
    from nuplan.planning.script.builders.training_callback_builder import build_callbacks
    from nuplan.planning.script.builders.utils.utils_checkpoint import extract_last_checkpoint_from_experiment

    params = cfg.lightning.trainer.params
    if cfg.lightning.trainer.overfitting.enable:
        merged = OmegaConf.merge(params, cfg.lightning.trainer.overfitting.params)
        merged.check_val_every_n_epoch = merged.max_epochs + 1
        overfitting = lightning2_trainer_arguments(OmegaConf.to_container(merged, resolve=True))  # type: ignore[arg-type]
        return pl.Trainer(**overfitting.params)

    arguments = lightning2_trainer_arguments(OmegaConf.to_container(params, resolve=True))  # type: ignore[arg-type]
    trainer_params = dict(arguments.params)
    ckpt_path = arguments.ckpt_path
    if cfg.lightning.trainer.checkpoint.resume_training:
        last_checkpoint = extract_last_checkpoint_from_experiment(Path(cfg.output_dir), cfg.date_format)
        if not last_checkpoint:
            raise ValueError("Resume Training is enabled but no checkpoint was found!")
        ckpt_path = str(last_checkpoint)
        latest_epoch = torch.load(last_checkpoint, map_location="cpu", weights_only=False)["epoch"]
        trainer_params["max_epochs"] = trainer_params["max_epochs"] + latest_epoch
        logger.info("Resuming at epoch %s from checkpoint %s", latest_epoch, last_checkpoint)

    callbacks: List[pl.Callback] = list(build_callbacks(cfg))
    callbacks.append(LegacyHookForwarding())
    if arguments.terminate_on_nan:
        callbacks.append(TerminateOnNonFiniteLoss())
    loggers = [
        pl.loggers.TensorBoardLogger(save_dir=cfg.group, name=cfg.experiment, log_graph=False, version="", prefix="")
    ]
    trainer = pl.Trainer(callbacks=callbacks, logger=loggers, **trainer_params)
    if ckpt_path is not None:
        trainer.ckpt_path = ckpt_path  # fit() resumes from it (the 1.x resume_from_checkpoint)
    return trainer
