"""The network a config implies, without its memory: :func:`shape_only_network` builds :class:`FlowDriveNet` with
``meta`` tensors (shapes and dtypes, no storage) and skips the weight initialisation, so any config costs the same
few megabytes and a fraction of a second. Checkpoint loading compares a file's tensors with it before it builds the
real network (a 4 MB file whose config claims ``hidden_dim`` 65536 would otherwise allocate ~20 GB first).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Optional, Sequence

import torch
from torch.overrides import TorchFunctionMode

from flowdrive_planner.features.normalize import NormalizationStats
from flowdrive_planner.model.config import ModelConfig
from flowdrive_planner.model.net import FlowDriveNet

__all__ = ["shape_only_network"]


class _SkipInPlaceOnMeta(TorchFunctionMode):
    """Turns in-place calls on meta tensors (``normal_``, ``uniform_``, ``zero_``, ``copy_``, ...) into no-ops.

    They cannot change a shape, and some (``normal_``) would import ``torch._dynamo`` (seconds) on meta tensors.
    Torch function modes are per thread, so other threads are not affected.
    """

    def __torch_function__(
        self,
        func: Callable[..., Any],
        types: Sequence[type],
        args: Sequence[Any] = (),
        kwargs: Optional[Dict[str, Any]] = None,
    ) -> Any:
        kwargs = kwargs or {}
        name = getattr(func, "__name__", "")
        if name.endswith("_") and not name.endswith("__"):
            first = next((a for a in (*args, *kwargs.values()) if isinstance(a, torch.Tensor)), None)
            if first is not None and first.is_meta:
                return first
        return func(*args, **kwargs)


def shape_only_network(config: ModelConfig, stats: Optional[NormalizationStats] = None) -> FlowDriveNet:
    """A :class:`FlowDriveNet` of ``config`` whose parameters and buffers are ``meta`` tensors: the names, shapes and
    dtypes of ``FlowDriveNet(config, stats).state_dict()`` without allocating or initialising them (not callable)."""
    with torch.device("meta"), _SkipInPlaceOnMeta():
        return FlowDriveNet(config, stats)
