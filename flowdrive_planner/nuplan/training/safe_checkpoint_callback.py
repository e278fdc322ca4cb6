""":class:`SafeCheckpointCallback`: Lightning checkpoints that ``torch.load(weights_only=True)`` accepts.

The devkit's ``LightningModuleWrapper`` saves its constructor arguments as hyper-parameters, so a Lightning 2.x
checkpoint pickles the objective and metric instances and OmegaConf nodes. ``torch.load(weights_only=True)`` (the
default of torch >= 2.6, and what ``planner=flow_drive`` uses) refuses such a file. This callback runs
:func:`~flowdrive_planner.nuplan.simulation.lightning_checkpoint.sanitize_lightning_checkpoint` on every checkpoint as
it is written: OmegaConf nodes become plain containers and the objects are dropped (listed under
``flowdrive_sanitized``). Weights, optimizer, schedulers, loops and callback states are untouched, so training
resumes as before; the devkit's ``ml_planner`` loads the file too (without objectives and metrics, which inference
does not use).

With Lightning 1.x it has no effect: 1.x calls callbacks before it adds the hyper-parameters (and keys callback
states by class). Convert such a file with
:func:`~flowdrive_planner.nuplan.simulation.lightning_checkpoint.convert_lightning_checkpoint` instead.
"""

from __future__ import annotations

import logging
from typing import Any, Dict

import pytorch_lightning as pl

from flowdrive_planner.nuplan.simulation.lightning_checkpoint import sanitize_lightning_checkpoint

__all__ = ["SafeCheckpointCallback"]

LOG = logging.getLogger(__name__)


class SafeCheckpointCallback(pl.Callback):
    """Rewrites each checkpoint so that it loads with ``weights_only=True`` (module docstring)."""

    def on_save_checkpoint(
        self, trainer: pl.Trainer, pl_module: pl.LightningModule, checkpoint: Dict[str, Any]
    ) -> None:
        """Sanitize ``checkpoint`` in place."""
        dropped = sanitize_lightning_checkpoint(checkpoint)
        if dropped:
            LOG.debug("SafeCheckpointCallback: dropped %d pickled objects: %s", len(dropped), dropped)
        return None
