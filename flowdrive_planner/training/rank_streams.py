""":class:`RankStreams`: one rank's random streams of a :class:`~flowdrive_planner.training.trainer.Trainer` run.

Two streams per rank, both seeded by (seed, rank, stream) and both checkpointed:

- the flow / augmentation ``generator`` (flow noise, time draws, augmentation);
- the dropout stream: dropout draws from the global torch RNG, so :meth:`RankStreams.dropout` swaps this rank's
  state in around a forward/backward and saves it back afterwards, leaving the caller's global state untouched
  (on CUDA the device's RNG state too).
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Dict, Iterator, Optional

import numpy as np
import torch

__all__ = ["RankStreams"]

_FLOW_STREAM, _DROPOUT_STREAM = 1, 2


def _stream_seed(seed: int, rank: int, stream: int) -> int:
    return int(np.random.SeedSequence([seed, rank, stream]).generate_state(1, np.uint64)[0])


class RankStreams:
    """The random streams of ``rank`` (module docstring), freshly seeded from ``seed``.

    Args:
        seed: the run's seed (a resume with another number of ranks adds the step to it).
        rank: this process's rank.
        device: the training device; on CUDA the dropout stream also holds the device's RNG state.
    """

    def __init__(self, seed: int, rank: int, device: torch.device) -> None:
        self.device = device
        self.generator = torch.Generator().manual_seed(_stream_seed(seed, rank, _FLOW_STREAM))
        dropout_seed = _stream_seed(seed, rank, _DROPOUT_STREAM)
        self.dropout_state = torch.Generator().manual_seed(dropout_seed).get_state()
        self.cuda_dropout_state: Optional[torch.Tensor] = None
        if device.type == "cuda":
            with torch.random.fork_rng(devices=[device]):
                torch.cuda.manual_seed(dropout_seed)
                self.cuda_dropout_state = torch.cuda.get_rng_state(device)

    @contextmanager
    def dropout(self) -> Iterator[None]:
        """Run the block with this rank's dropout state as the global torch RNG (saved back on exit)."""
        devices = [self.device] if self.device.type == "cuda" else []
        with torch.random.fork_rng(devices=devices):
            torch.set_rng_state(self.dropout_state)
            if self.cuda_dropout_state is not None:
                torch.cuda.set_rng_state(self.cuda_dropout_state, self.device)
            yield
            self.dropout_state = torch.get_rng_state()
            if self.cuda_dropout_state is not None:
                self.cuda_dropout_state = torch.cuda.get_rng_state(self.device)

    def state(self) -> Dict[str, Any]:
        """The streams' states for a checkpoint (CPU tensors; ``cuda_dropout`` None off CUDA)."""
        return {
            "generator": self.generator.get_state(),
            "dropout": self.dropout_state.clone(),
            "cuda_dropout": None if self.cuda_dropout_state is None else self.cuda_dropout_state.cpu(),
        }

    def load(self, state: Dict[str, Any]) -> None:
        """Restore a :meth:`state` (the CUDA dropout state only where both this run and ``state`` have one)."""
        self.generator.set_state(state["generator"])
        self.dropout_state = state["dropout"]
        if self.cuda_dropout_state is not None and state.get("cuda_dropout") is not None:
            self.cuda_dropout_state = state["cuda_dropout"]
