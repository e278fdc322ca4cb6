"""The stop on a non-finite loss or gradient: :class:`NonFiniteTrainingError` and its message.

The trainer checks the step's loss (mean over micro-batches and ranks) and the global gradient norm before the
optimizer step, so the weights, the EMA, the checkpoints and ``model.pt`` never see the bad step. The message names
the step and where the batch's samples are stored (shard and row, or file): first the samples whose features or
future hold NaN / inf, else those of the micro-batches whose loss is non-finite, else every sample of the step on
this rank.
"""

from __future__ import annotations

import math
from typing import Callable, List, Sequence

import torch

from flowdrive_planner.training.dataset import TrainingBatch

__all__ = ["NonFiniteTrainingError", "non_finite_message", "non_finite_rows"]

_SHOWN = 10  # sample names listed in a message


class NonFiniteTrainingError(ValueError):
    """Training met a non-finite loss or gradient norm; the message names the step and the batch's samples."""


def non_finite_rows(batch: TrainingBatch) -> List[int]:
    """Positions ``b`` in the batch whose features or future hold NaN or inf."""
    bad = ~torch.isfinite(batch.future.reshape(batch.batch_size, -1)).all(dim=1)
    for value in batch.features.as_dict().values():
        if value.is_floating_point():
            bad |= ~torch.isfinite(value.reshape(batch.batch_size, -1)).all(dim=1).to(bad.device)
    return [int(b) for b in torch.nonzero(bad).flatten().tolist()]


def _listed(names: Sequence[str]) -> str:
    shown = ", ".join(names[:_SHOWN])
    return shown + (f", ... and {len(names) - _SHOWN} more" if len(names) > _SHOWN else "")


def non_finite_message(
    step: int,
    loss: float,
    grad_norm: float,
    batches: Sequence[TrainingBatch],
    local_losses: Sequence[float],
    source: Callable[[int], str],
    rank: int = 0,
) -> str:
    """The one-line message of a stopped step.

    Args:
        step: the optimizer step that failed (1-based, as in ``losses.csv``).
        loss / grad_norm: the step's loss (mean over micro-batches and ranks) and global gradient norm.
        batches / local_losses: this rank's micro-batches of the step and their losses.
        source: dataset index -> where the sample is stored (``TrainingDataset.sample_source``).
        rank: this process's rank.
    """
    inputs = [int(batch.indices[b]) for batch in batches for b in non_finite_rows(batch)]
    bad_loss = [batch for batch, value in zip(batches, local_losses) if not math.isfinite(value)]
    if inputs:
        what, indices = "samples with non-finite features or future", inputs
    elif bad_loss:
        what = "samples of the micro-batches with a non-finite loss"
        indices = [int(i) for batch in bad_loss for i in batch.indices.tolist()]
    else:
        what, indices = "samples of the step", [int(i) for batch in batches for i in batch.indices.tolist()]
    names = [f"{source(i)} (sample {i})" for i in indices]
    losses = ", ".join(f"{value:.6g}" for value in local_losses)
    return (
        f"training stopped at step {step}: loss {loss:.6g}, gradient norm {grad_norm:.6g} (the weights, "
        f"checkpoints and model.pt are as before this step); rank {rank} micro-batch losses [{losses}], {what}: "
        f"{_listed(names)}"
    )
