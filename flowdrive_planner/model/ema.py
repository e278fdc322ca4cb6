"""Exponential moving average (EMA) of a module's parameters, for evaluation and checkpoints.

Update ``u = 0, 1, 2, ...`` (``u`` = number of earlier updates = optimizer steps so far minus 1) applies::

    shadow <- decay_u * shadow + (1 - decay_u) * param

``schedule="warmup"`` (default; the official training's effective rule, diffusers' EMA with its power warm-up
off): ``decay_0 = 0`` (the first update copies the parameters) and ``decay_u = clamp((1 + u) / (10 + u),
min_decay, max_decay)`` for ``u >= 1``, with ``max_decay = 0.9999``. ``schedule="constant"``: ``decay_u = max_decay``
for every update (the shadow starts as a copy of the parameters at construction).

Only parameters are averaged (buffers are not; the FlowDrive network has none that matter). Shadows are float32
(float64 for float64 parameters) copies on the parameters' device, keyed by parameter name.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Dict, Iterator, Literal, Mapping, Optional, Union

import torch
from torch import nn

__all__ = ["EMA", "EMASchedule"]

EMASchedule = Literal["warmup", "constant"]


def _float_parameters(module: nn.Module) -> Dict[str, nn.Parameter]:
    return {name: p for name, p in module.named_parameters() if p.dtype.is_floating_point}


def _shadow_dtype(dtype: torch.dtype) -> torch.dtype:
    """float64 stays float64; every other floating type is averaged in float32."""
    return torch.float64 if dtype == torch.float64 else torch.float32


class EMA:
    """EMA shadow of ``module``'s floating-point parameters.

    Args:
        module: the trained module (its current parameters initialise the shadow).
        max_decay: upper bound of the decay (``"constant"``: the decay), in [0, 1].
        min_decay: lower bound of the warm-up decay for ``u >= 1``, in [0, max_decay].
        schedule: ``"warmup"`` or ``"constant"`` (module docstring).
    """

    def __init__(
        self, module: nn.Module, max_decay: float = 0.9999, min_decay: float = 0.0, schedule: EMASchedule = "warmup"
    ) -> None:
        if not 0.0 <= max_decay <= 1.0:
            raise ValueError(f"EMA.max_decay: expected a value in [0, 1], got {max_decay}")
        if not 0.0 <= min_decay <= max_decay:
            raise ValueError(f"EMA.min_decay: expected a value in [0, max_decay={max_decay}], got {min_decay}")
        if schedule not in ("warmup", "constant"):
            raise ValueError(f"EMA.schedule: expected 'warmup' or 'constant', got {schedule!r}")
        self.max_decay = float(max_decay)
        self.min_decay = float(min_decay)
        self.schedule: EMASchedule = schedule
        self.num_updates = 0
        self.shadow: Dict[str, torch.Tensor] = {
            name: p.detach().to(_shadow_dtype(p.dtype)).clone() for name, p in _float_parameters(module).items()
        }
        self._stored: Optional[Dict[str, torch.Tensor]] = None

    # ----------------------------------------------------------------------------------------------------------------
    def decay(self, num_updates: Optional[int] = None) -> float:
        """The decay the update after ``num_updates`` earlier updates uses (default: the next update's)."""
        u = self.num_updates if num_updates is None else int(num_updates)
        if u < 0:
            raise ValueError(f"num_updates: expected >= 0, got {u}")
        if self.schedule == "constant":
            return self.max_decay
        if u == 0:
            return 0.0
        return min(max((1.0 + u) / (10.0 + u), self.min_decay), self.max_decay)

    def _matching(self, module: nn.Module) -> Dict[str, nn.Parameter]:
        params = _float_parameters(module)
        if params.keys() != self.shadow.keys():
            missing = sorted(self.shadow.keys() - params.keys())
            unexpected = sorted(params.keys() - self.shadow.keys())
            raise ValueError(
                f"EMA: module parameters do not match the shadow: missing {missing}, unexpected {unexpected}"
            )
        for name, p in params.items():
            if p.shape != self.shadow[name].shape:
                raise ValueError(
                    f"EMA: parameter {name}: expected shape {list(self.shadow[name].shape)}, got {list(p.shape)}"
                )
        return params

    @torch.no_grad()
    def update(self, module: nn.Module) -> float:
        """Blend ``module``'s current parameters into the shadow (call after each optimizer step); returns the decay."""
        params = self._matching(module)
        decay = self.decay()
        for name, p in params.items():
            shadow = self.shadow[name]
            if shadow.device != p.device:
                shadow = shadow.to(p.device)
            self.shadow[name] = shadow.mul_(decay).add_(p.detach().to(shadow.dtype), alpha=1.0 - decay)
        self.num_updates += 1
        return decay

    @torch.no_grad()
    def copy_to(self, module: nn.Module) -> None:
        """Overwrite ``module``'s parameters with the shadow (cast to each parameter's dtype and device)."""
        for name, p in self._matching(module).items():
            p.copy_(self.shadow[name].to(device=p.device, dtype=p.dtype))

    @torch.no_grad()
    def store(self, module: nn.Module) -> None:
        """Keep a copy of ``module``'s current parameters, to be put back by :meth:`restore`."""
        self._stored = {name: p.detach().clone() for name, p in self._matching(module).items()}

    @torch.no_grad()
    def restore(self, module: nn.Module) -> None:
        """Put back the parameters saved by :meth:`store`."""
        if self._stored is None:
            raise ValueError("EMA.restore: nothing stored; call store(module) first")
        for name, p in self._matching(module).items():
            p.copy_(self._stored[name])
        self._stored = None

    @contextmanager
    def averaged(self, module: nn.Module) -> Iterator[nn.Module]:
        """``with ema.averaged(net): ...`` evaluates with the EMA weights and restores the trained ones after."""
        self.store(module)
        self.copy_to(module)
        try:
            yield module
        finally:
            self.restore(module)

    def to(self, device: Union[torch.device, str]) -> EMA:
        """Move the shadow to ``device`` (in place); returns ``self``."""
        self.shadow = {name: value.to(device) for name, value in self.shadow.items()}
        return self

    # ----------------------------------------------------------------------------------------------------------------
    def state_dict(self) -> Dict[str, Any]:
        """``{"shadow": {name: tensor}, "num_updates", "max_decay", "min_decay", "schedule"}`` (weights_only-safe)."""
        return {
            "shadow": {name: value.clone() for name, value in self.shadow.items()},
            "num_updates": self.num_updates,
            "max_decay": self.max_decay,
            "min_decay": self.min_decay,
            "schedule": self.schedule,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Inverse of :meth:`state_dict`; shadow names and shapes must match exactly."""
        expected = {"shadow", "num_updates", "max_decay", "min_decay", "schedule"}
        if set(state) != expected:
            raise ValueError(f"EMA.load_state_dict: expected keys {sorted(expected)}, got {sorted(state)}")
        shadow = state["shadow"]
        missing = sorted(self.shadow.keys() - shadow.keys())
        unexpected = sorted(shadow.keys() - self.shadow.keys())
        if missing or unexpected:
            raise ValueError(f"EMA.load_state_dict: shadow keys differ: missing {missing}, unexpected {unexpected}")
        for name, value in shadow.items():
            if value.shape != self.shadow[name].shape:
                raise ValueError(
                    f"EMA.load_state_dict: shadow {name}: expected shape "
                    f"{list(self.shadow[name].shape)}, got {list(value.shape)}"
                )
        if state["schedule"] not in ("warmup", "constant"):
            raise ValueError(
                f"EMA.load_state_dict: schedule: expected 'warmup' or 'constant', got {state['schedule']!r}"
            )
        if int(state["num_updates"]) < 0:
            raise ValueError(f"EMA.load_state_dict: num_updates: expected >= 0, got {state['num_updates']}")
        self.shadow = {
            name: value.detach().to(device=self.shadow[name].device, dtype=self.shadow[name].dtype).clone()
            for name, value in shadow.items()
        }
        self.num_updates = int(state["num_updates"])
        self.max_decay = float(state["max_decay"])
        self.min_decay = float(state["min_decay"])
        self.schedule = state["schedule"]
