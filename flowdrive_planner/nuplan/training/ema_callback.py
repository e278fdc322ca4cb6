""":class:`FlowDriveEMACallback`: an EMA of the FlowDrive weights during the devkit's ``run_training``.

It reuses :class:`~flowdrive_planner.model.ema.EMA` (default: the official effective decay
``min((1 + u) / (10 + u), 0.9999)``) on ``pl_module.model.net`` of a ``LightningModuleWrapper`` around
:class:`~flowdrive_planner.nuplan.training.model_wrapper.FlowDriveModel`:

- **Update** after every real optimizer step, through a torch optimizer step hook registered at train start (the
  same in Lightning 1.x and 2.x, whose batch-end hooks disagree about when ``global_step`` moves; steps that AMP
  skips are not counted).
- **Validation** runs with the EMA weights (``evaluate_with_ema``), so ``loss/val_loss`` and the best-model
  checkpoint track the weights the planner uses; the trained weights are put back at validation end.
- **Checkpoints and resume.** The EMA is attached to the model, whose extra state (``model._extra_state``) carries
  it, so every Lightning checkpoint holds it and a resumed run restores it, with no callback state (which Lightning
  1.x and 2.x store differently). A checkpoint written while the EMA weights are swapped in (Lightning 1.x saves
  during validation) gets the trained weights written back into its ``state_dict``.

Only standard hooks with the same signature in Lightning 1.3 and 2.x are used.
"""

from __future__ import annotations

import logging
from typing import Any, Dict, Optional

import pytorch_lightning as pl
import torch

from flowdrive_planner.model.ema import EMA, EMASchedule
from flowdrive_planner.nuplan.simulation.lightning_checkpoint import NET_PREFIX
from flowdrive_planner.nuplan.training.model_wrapper import FlowDriveModel

__all__ = ["FlowDriveEMACallback"]

LOG = logging.getLogger(__name__)


def _flow_drive_model(pl_module: pl.LightningModule) -> FlowDriveModel:
    model = getattr(pl_module, "model", None)
    if not isinstance(model, FlowDriveModel):
        raise ValueError(
            f"FlowDriveEMACallback: expected a LightningModule whose .model is a FlowDriveModel "
            f"(model=flow_drive_model), got {type(model).__name__}"
        )
    return model


def _net_prefix(pl_module: pl.LightningModule, model: FlowDriveModel) -> str:
    for name, module in pl_module.named_modules():
        if module is model:
            return f"{name}.{NET_PREFIX}" if name else NET_PREFIX
    raise ValueError("FlowDriveEMACallback: the FlowDriveModel is not a submodule of the LightningModule")


class FlowDriveEMACallback(pl.Callback):
    """EMA of the FlowDrive network's parameters (module docstring).

    Args:
        max_decay: upper bound of the decay (``constant``: the decay), in [0, 1].
        min_decay: lower bound of the warm-up decay.
        schedule: ``warmup`` (official effective rule) or ``constant``.
        evaluate_with_ema: run validation with the EMA weights.
    """

    def __init__(
        self,
        max_decay: float = 0.9999,
        min_decay: float = 0.0,
        schedule: EMASchedule = "warmup",
        evaluate_with_ema: bool = True,
    ) -> None:
        super().__init__()
        if schedule not in ("warmup", "constant"):
            raise ValueError(f"FlowDriveEMACallback.schedule: expected 'warmup' or 'constant', got {schedule!r}")
        if not 0.0 <= float(min_decay) <= float(max_decay) <= 1.0:
            raise ValueError(
                f"FlowDriveEMACallback: expected 0 <= min_decay <= max_decay <= 1, got min_decay="
                f"{min_decay!r}, max_decay={max_decay!r}"
            )
        self.max_decay = float(max_decay)
        self.min_decay = float(min_decay)
        self.schedule: EMASchedule = schedule
        self.evaluate_with_ema = bool(evaluate_with_ema)
        self._hooks: list = []
        self._swapped: Optional[Dict[str, torch.Tensor]] = None  # trained weights while the EMA is swapped in

    def __getstate__(self) -> Dict[str, Any]:
        """Settings only (the hook handles and swapped weights stay in the process)."""
        state = dict(self.__dict__)
        state["_hooks"], state["_swapped"] = [], None
        return state

    def ema(self, pl_module: pl.LightningModule) -> EMA:
        """The model's EMA, attached on first use (a restored EMA state is applied by ``attach_ema``)."""
        model = _flow_drive_model(pl_module)
        if model.ema is None:
            # Defensive: an EMA first built under inference mode (validation in some Lightning versions) would hold
            # inference tensors that can never be updated in place. (Lightning 2.6's sanity check does not hit it.)
            with torch.inference_mode(False):
                model.attach_ema(
                    EMA(model.net, max_decay=self.max_decay, min_decay=self.min_decay, schedule=self.schedule)
                )
        assert model.ema is not None
        return model.ema

    # ----------------------------------------------------------------------------------------------------------------
    def on_train_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Attach the EMA and hook it to every optimizer's step."""
        ema = self.ema(pl_module)
        net = _flow_drive_model(pl_module).net
        self._remove_hooks()

        def update(optimizer: torch.optim.Optimizer, args: Any, kwargs: Any) -> None:
            ema.update(net)

        for optimizer in trainer.optimizers:
            self._hooks.append(optimizer.register_step_post_hook(update))
        LOG.info(
            "FlowDriveEMACallback: EMA (%s, max decay %g) after %d updates",
            self.schedule,
            self.max_decay,
            ema.num_updates,
        )

    def on_train_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Unhook the optimizers."""
        self._remove_hooks()

    def _remove_hooks(self) -> None:
        for handle in self._hooks:
            handle.remove()
        self._hooks = []

    def on_validation_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Swap the EMA weights in (``evaluate_with_ema``)."""
        if not self.evaluate_with_ema or self._swapped is not None:
            return
        ema = self.ema(pl_module)
        net = _flow_drive_model(pl_module).net
        self._swapped = {name: p.detach().clone() for name, p in net.named_parameters()}
        ema.copy_to(net)

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Put the trained weights back."""
        if self._swapped is None:
            return
        net = _flow_drive_model(pl_module).net
        with torch.no_grad():
            for name, p in net.named_parameters():
                p.copy_(self._swapped[name])
        self._swapped = None

    def on_save_checkpoint(
        self, trainer: pl.Trainer, pl_module: pl.LightningModule, checkpoint: Dict[str, Any]
    ) -> None:
        """A checkpoint written during validation stores the trained weights, not the swapped-in EMA ones."""
        if self._swapped is None or not isinstance(checkpoint.get("state_dict"), dict):
            return None
        prefix = _net_prefix(pl_module, _flow_drive_model(pl_module))
        state = checkpoint["state_dict"]
        for name, value in self._swapped.items():
            key = prefix + name
            if key in state:
                state[key] = value.detach().clone().to(state[key].device)
        return None
