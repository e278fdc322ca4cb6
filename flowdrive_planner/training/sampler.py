""":class:`BalancedSampler`: weighted (with replacement) or shuffled index sampling, DDP-aware and resumable.

Each epoch every rank draws the *same* ``num_samples`` indices (padded to a multiple of ``world_size``) from a
generator seeded by ``(seed, epoch)`` only, and takes the disjoint slice ``draws[rank::world_size]``; the slices of
all ranks cover the epoch's draws exactly. Call :meth:`set_epoch` before every epoch (the official trainer never
did, so its order repeated). :meth:`set_start` skips the first indices of this rank's slice (resume mid-epoch).

With weights the draws are i.i.d. with probability proportional to the weights (the official
``WeightedRandomSampler(replacement=True)``); without weights they are a random permutation (``DistributedSampler``),
or uniform draws with replacement if ``replacement=True``.
"""

from __future__ import annotations

from typing import Iterator, Optional, Sequence, Union

import numpy as np
from torch.utils.data import Sampler

__all__ = ["BalancedSampler"]


class BalancedSampler(Sampler[int]):
    """Indices for one rank; see the module docstring.

    Args:
        num_items: dataset size N.
        weights: ``[N]`` non-negative sampling weights, or ``None`` (uniform).
        num_samples: draws per epoch over all ranks (default N; the official "one epoch = N weighted draws").
        seed: shared by all ranks.
        rank, world_size: this process and the number of processes.
        replacement: draw with replacement (default: True with weights, False without).
    """

    def __init__(
        self,
        num_items: int,
        weights: Optional[Union[Sequence[float], np.ndarray]] = None,
        num_samples: Optional[int] = None,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
        replacement: Optional[bool] = None,
    ) -> None:
        if num_items < 1:
            raise ValueError(f"BalancedSampler.num_items: expected >= 1, got {num_items}")
        if world_size < 1 or not 0 <= rank < world_size:
            raise ValueError(f"BalancedSampler: expected 0 <= rank < world_size, got rank {rank}, world {world_size}")
        self.num_items = int(num_items)
        self.num_samples = self.num_items if num_samples is None else int(num_samples)
        if self.num_samples < 1:
            raise ValueError(f"BalancedSampler.num_samples: expected >= 1, got {self.num_samples}")
        self.probabilities: Optional[np.ndarray] = None
        if weights is not None:
            w = np.asarray(weights, dtype=np.float64)
            if w.shape != (self.num_items,) or not np.all(np.isfinite(w)) or (w < 0).any() or w.sum() <= 0:
                raise ValueError(
                    f"BalancedSampler.weights: expected {self.num_items} finite non-negative values "
                    f"with a positive sum, got shape {list(w.shape)}"
                )
            self.probabilities = w / w.sum()
        self.replacement = (weights is not None) if replacement is None else bool(replacement)
        if weights is not None and not self.replacement:
            raise ValueError("BalancedSampler.replacement: weighted sampling is always with replacement")
        if not self.replacement and self.num_samples > self.num_items:
            raise ValueError(
                f"BalancedSampler.num_samples: without replacement expected <= {self.num_items}, got {self.num_samples}"
            )
        self.seed, self.rank, self.world_size = int(seed), int(rank), int(world_size)
        self.epoch = 0
        self.start = 0

    @property
    def per_rank(self) -> int:
        """Indices per rank and epoch: ``ceil(num_samples / world_size)``."""
        return -(-self.num_samples // self.world_size)

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch's draws (also resets :meth:`set_start` to 0)."""
        if epoch < 0:
            raise ValueError(f"BalancedSampler.set_epoch: expected epoch >= 0, got {epoch}")
        self.epoch, self.start = int(epoch), 0

    def set_start(self, start: int) -> None:
        """Skip the first ``start`` indices of this rank's slice in the current epoch."""
        if not 0 <= start <= self.per_rank:
            raise ValueError(f"BalancedSampler.set_start: expected 0 <= start <= {self.per_rank}, got {start}")
        self.start = int(start)

    def epoch_draws(self, epoch: Optional[int] = None) -> np.ndarray:
        """All ranks' draws of ``epoch`` (default: the current one), ``[per_rank * world_size]`` int64."""
        rng = np.random.default_rng([self.seed, self.epoch if epoch is None else int(epoch)])
        total = self.per_rank * self.world_size
        if self.probabilities is not None:
            draws = rng.choice(self.num_items, size=self.num_samples, replace=True, p=self.probabilities)
        elif self.replacement:
            draws = rng.integers(0, self.num_items, size=self.num_samples)
        else:
            draws = rng.permutation(self.num_items)[: self.num_samples]
        padded = np.resize(draws, total)  # repeats the first draws to make the slices equal
        return padded.astype(np.int64)

    def rank_indices(self, epoch: Optional[int] = None) -> np.ndarray:
        """This rank's full slice of ``epoch``, ``[per_rank]``."""
        return self.epoch_draws(epoch)[self.rank :: self.world_size]

    def __iter__(self) -> Iterator[int]:
        return iter(self.rank_indices()[self.start :].tolist())

    def __len__(self) -> int:
        return self.per_rank - self.start
