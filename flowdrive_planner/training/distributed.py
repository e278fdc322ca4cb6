"""Process-group helpers for torchrun / ``torch.multiprocessing`` DDP training (single process: no-ops).

torchrun sets ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR`` and ``MASTER_PORT``;
:func:`init_from_environment` starts the process group from them (``nccl`` on CUDA, ``gloo`` on CPU).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, List

import torch
import torch.distributed as dist

__all__ = ["DistInfo", "all_gather_objects", "barrier", "init_from_environment", "mean_across_ranks"]


@dataclass(frozen=True)
class DistInfo:
    """This process's place: ``rank`` in ``[0, world_size)`` and ``local_rank`` on its machine."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    def __post_init__(self) -> None:
        if self.world_size < 1 or not 0 <= self.rank < self.world_size or self.local_rank < 0:
            raise ValueError(
                f"DistInfo: expected 0 <= rank < world_size and local_rank >= 0, got rank {self.rank}, "
                f"world_size {self.world_size}, local_rank {self.local_rank}"
            )

    @property
    def is_main(self) -> bool:
        """True on rank 0 (the one that writes files)."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        """True when more than one process trains."""
        return self.world_size > 1

    @classmethod
    def current(cls) -> DistInfo:
        """From the initialised process group, else from the torchrun variables (default: single process)."""
        local = int(os.environ.get("LOCAL_RANK", "0"))
        if dist.is_available() and dist.is_initialized():
            return cls(dist.get_rank(), dist.get_world_size(), local)
        return cls(int(os.environ.get("RANK", "0")), int(os.environ.get("WORLD_SIZE", "1")), local)


def init_from_environment(use_cuda: bool) -> bool:
    """Start the process group from the torchrun variables if ``WORLD_SIZE > 1`` and none is running; returns
    whether this call started it (then the caller destroys it)."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1 or (dist.is_available() and dist.is_initialized()):
        return False
    if use_cuda:
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
    dist.init_process_group(backend="nccl" if use_cuda else "gloo", init_method="env://")
    return True


def barrier(info: DistInfo) -> None:
    """Wait for every rank (no-op in a single process)."""
    if info.distributed:
        dist.barrier()


def all_gather_objects(info: DistInfo, value: Any) -> List[Any]:
    """``[value of rank 0, ..., value of rank W-1]`` on every rank (``[value]`` in a single process)."""
    if not info.distributed:
        return [value]
    gathered: List[Any] = [None] * info.world_size
    dist.all_gather_object(gathered, value)
    return gathered


def mean_across_ranks(info: DistInfo, value: torch.Tensor) -> torch.Tensor:
    """The mean of a tensor over the ranks (a copy; the tensor itself in a single process)."""
    if not info.distributed:
        return value
    total = value.detach().clone()
    dist.all_reduce(total, op=dist.ReduceOp.SUM)
    return total / info.world_size
