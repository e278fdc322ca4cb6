"""Fine-tuning: the starting weights of a training run from a model file (``loop.init_checkpoint``)."""

from __future__ import annotations

import logging
from pathlib import Path

from flowdrive_planner.model.checkpoint import read_checkpoint
from flowdrive_planner.model.net import FlowDriveNet

__all__ = ["load_initial_weights"]

LOG = logging.getLogger(__name__)


def load_initial_weights(net: FlowDriveNet, path: Path) -> None:
    """Copy the weights of the model file ``path`` into ``net`` (fine-tuning); the networks must match."""
    if not path.is_file():
        raise FileNotFoundError(f"LoopConfig.init_checkpoint: {path} does not exist or is not a file")
    source = read_checkpoint(path, map_location="cpu").net
    if source.config != net.config:
        raise ValueError(
            f"LoopConfig.init_checkpoint: {path} has model config {source.config.to_dict()}, the run has "
            f"{net.config.to_dict()}; set the model section to the checkpoint's network"
        )
    if source.stats.to_dict() != net.stats.to_dict():
        raise ValueError(f"LoopConfig.init_checkpoint: {path} has other normalization statistics than the run's")
    net.load_state_dict(source.state_dict())
    LOG.info("initial weights from %s", path)
