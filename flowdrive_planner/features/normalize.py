"""Feature and trajectory normalization with the official FlowDrive statistics.

``normalized = (raw - mean) / std`` per channel. A vector whose last-axis entries are all zero (a padding row or
point) stays exactly zero in both directions, which keeps the padding masks intact. Boolean and integer fields
(``*_has_speed_limit``, ``lanes_is_route``) are never touched.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Mapping, Sequence, Tuple

import torch

from flowdrive_planner.features.layout import FlowDriveFeatures

__all__ = ["FeatureNormalizer", "NormalizationStats", "StateNormalizer", "official_stats"]

Stats = Tuple[Tuple[float, ...], Tuple[float, ...]]


def official_stats() -> Dict[str, Stats]:
    """The official ``normalization.json`` (identical to Diffusion Planner's): field -> (mean, std)."""
    lane = ((10.0,) + (0.0,) * 11, (20.0,) * 8 + (1.0,) * 4)
    return {
        "state": ((10.0, 0.0, 0.0, 0.0), (20.0, 20.0, 1.0, 1.0)),
        "ego_current_state": ((10.0,) + (0.0,) * 9, (20.0, 20.0, 1.0, 1.0, 20.0, 20.0, 20.0, 20.0, 1.0, 1.0)),
        "neighbor_agents_past": ((10.0,) + (0.0,) * 10, (20.0, 20.0, 1.0, 1.0) + (20.0,) * 4 + (1.0,) * 3),
        "static_objects": ((10.0,) + (0.0,) * 9, (20.0, 20.0, 1.0, 1.0, 20.0, 20.0, 1.0, 1.0, 1.0, 1.0)),
        "lanes": lane,
        "lanes_speed_limit": ((0.0,), (20.0,)),
        "route_lanes": lane,
        "route_lanes_speed_limit": ((0.0,), (20.0,)),
    }


@dataclass(frozen=True)
class NormalizationStats:
    """Per-field channel means and standard deviations; ``state`` is the ego future (x, y, cos, sin)."""

    values: Mapping[str, Stats] = field(default_factory=official_stats)

    def __post_init__(self) -> None:
        for name, (mean, std) in self.values.items():
            if len(mean) != len(std):
                raise ValueError(
                    f"NormalizationStats[{name}]: expected mean and std of equal length, got {len(mean)} and {len(std)}"
                )
            if any(s <= 0 for s in std):
                raise ValueError(f"NormalizationStats[{name}]: expected std > 0, got {list(std)}")

    def tensors(self, name: str, like: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of ``name`` as tensors on the device/dtype of ``like``."""
        mean, std = self.values[name]
        if like.shape[-1] != len(mean):
            raise ValueError(f"{name}: expected {len(mean)} channels for normalization, got {like.shape[-1]}")
        return (
            torch.tensor(mean, dtype=like.dtype, device=like.device),
            torch.tensor(std, dtype=like.dtype, device=like.device),
        )

    def to_dict(self) -> Dict[str, Dict[str, Sequence[float]]]:
        """Plain mapping ``{field: {"mean": [...], "std": [...]}}`` (for checkpoints and YAML)."""
        return {name: {"mean": list(mean), "std": list(std)} for name, (mean, std) in self.values.items()}

    @classmethod
    def from_dict(cls, mapping: Mapping[str, Mapping[str, Sequence[float]]]) -> NormalizationStats:
        """Inverse of :meth:`to_dict`; also reads the official ``normalization.json`` layout."""
        return cls({name: (tuple(map(float, v["mean"])), tuple(map(float, v["std"]))) for name, v in mapping.items()})


def _affine(tensor: torch.Tensor, mean: torch.Tensor, std: torch.Tensor, inverse: bool) -> torch.Tensor:
    padding = (tensor == 0).all(dim=-1, keepdim=True)
    result = tensor * std + mean if inverse else (tensor - mean) / std
    return result.masked_fill(padding, 0.0)


@dataclass(frozen=True)
class FeatureNormalizer:
    """Maps raw :class:`FlowDriveFeatures` to network units and back; padding stays exactly zero."""

    stats: NormalizationStats = field(default_factory=NormalizationStats)

    def _apply(self, features: FlowDriveFeatures, inverse: bool) -> FlowDriveFeatures:
        values = features.as_dict()
        for name, tensor in values.items():
            if tensor.dtype.is_floating_point and name in self.stats.values:
                mean, std = self.stats.tensors(name, tensor)
                values[name] = _affine(tensor, mean, std, inverse)
        return FlowDriveFeatures(**values)

    def normalize(self, features: FlowDriveFeatures) -> FlowDriveFeatures:
        """Raw -> normalized."""
        return self._apply(features, inverse=False)

    def denormalize(self, features: FlowDriveFeatures) -> FlowDriveFeatures:
        """Normalized -> raw."""
        return self._apply(features, inverse=True)


@dataclass(frozen=True)
class StateNormalizer:
    """Normalizes ego trajectories ``[..., 4]`` = (x, y, cos, sin) with the ``state`` statistics (no zero rule)."""

    stats: NormalizationStats = field(default_factory=NormalizationStats)

    def normalize(self, state: torch.Tensor) -> torch.Tensor:
        """Raw ``[..., 4]`` -> normalized."""
        mean, std = self.stats.tensors("state", state)
        return (state - mean) / std

    def denormalize(self, state: torch.Tensor) -> torch.Tensor:
        """Normalized ``[..., 4]`` -> raw (m, m, -, -)."""
        mean, std = self.stats.tensors("state", state)
        return state * std + mean
