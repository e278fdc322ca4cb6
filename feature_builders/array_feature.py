""":class:`ArrayFeature`: a devkit ``AbstractModelFeature`` holding a fixed set of FlowDrive input arrays.

The base of the three FlowDrive features (:mod:`.neighbor_agents`, :mod:`.static_objects`, :mod:`.lanes`). A
subclass names its keys (:attr:`ArrayFeature.KEYS`, official FlowDrive names, a subset of
:class:`~flowdrive_planner.features.layout.FlowDriveFeatures`) and the unbatched rank of the first key. A sample is
unbatched (e.g. ``lanes [70, 20, 12]``), a collated batch has a leading ``B`` on every array. The arrays keep the
dtypes of the feature path (raw SI units, ego frame, unnormalized). The devkit cache stores :meth:`serialize` (a
plain dict of numpy arrays) gzip-pickled.
"""

from __future__ import annotations

from typing import Any, ClassVar, Dict, List, Mapping, Tuple, Type, TypeVar

import torch
from nuplan.planning.training.preprocessing.features.abstract_model_feature import (
    AbstractModelFeature,
    FeatureDataType,
    to_tensor,
)

__all__ = ["ArrayFeature"]

FeatureT = TypeVar("FeatureT", bound="ArrayFeature")


class ArrayFeature(AbstractModelFeature):
    """Arrays of one FlowDrive key group (numpy arrays or torch tensors) for one sample or a batch.

    Args:
        data: key -> array for every key of :attr:`KEYS` (extra keys are dropped, the order is that of ``KEYS``).

    Raises:
        ValueError: a key of :attr:`KEYS` is missing (the message names it).
    """

    KEYS: ClassVar[Tuple[str, ...]] = ()
    SAMPLE_RANK: ClassVar[int] = 1  # rank of ``data[KEYS[0]]`` in an unbatched sample

    def __init__(self, data: Mapping[str, FeatureDataType]) -> None:
        missing = [key for key in self.KEYS if key not in data]
        if missing:
            raise ValueError(f"{type(self).__name__}.data: missing keys {missing}")
        self.data: Dict[str, FeatureDataType] = {key: data[key] for key in self.KEYS}

    def __repr__(self) -> str:
        shapes = {key: tuple(value.shape) for key, value in self.data.items()}
        return f"{type(self).__name__}({shapes})"

    @property
    def is_batched(self) -> bool:
        """True when the arrays carry a leading batch dimension."""
        return len(self.data[self.KEYS[0]].shape) == self.SAMPLE_RANK + 1

    @property
    def batch_size(self) -> int:
        """``B`` (1 for a sample)."""
        return int(self.data[self.KEYS[0]].shape[0]) if self.is_batched else 1

    def tensors(self) -> Dict[str, torch.Tensor]:
        """The arrays as torch tensors (numpy arrays are shared, not copied)."""
        return {key: to_tensor(value) for key, value in self.data.items()}

    def serialize(self) -> Dict[str, Any]:
        """Inherited: the plain dict of arrays written to the feature cache."""
        return dict(self.data)

    @classmethod
    def deserialize(cls: Type[FeatureT], data: Dict[str, Any]) -> FeatureT:
        """Inherited: from :meth:`serialize` output (numpy arrays or tensors)."""
        return cls(data)

    def to_feature_tensor(self: FeatureT) -> FeatureT:
        """Inherited: every array as a torch tensor."""
        return type(self)(self.tensors())

    def to_device(self: FeatureT, device: torch.device) -> FeatureT:
        """Inherited: every tensor on ``device``."""
        return type(self)({key: value.to(device) for key, value in self.tensors().items()})

    @classmethod
    def collate(cls: Type[FeatureT], batch: List[AbstractModelFeature]) -> FeatureT:
        """Inherited: stack unbatched samples (concatenate batches) into one batched feature of tensors.

        Raises:
            ValueError: an empty batch, or a sample of another feature type.
        """
        if not batch:
            raise ValueError(f"{cls.__name__}.collate: expected at least one sample, got none")
        samples = [sample for sample in batch if isinstance(sample, cls)]
        if len(samples) != len(batch):
            raise ValueError(f"{cls.__name__}.collate: expected {cls.__name__} samples only")
        stacked = {}
        for key in cls.KEYS:
            tensors = [to_tensor(sample.data[key]) for sample in samples]
            stacked[key] = torch.cat([t if s.is_batched else t.unsqueeze(0) for t, s in zip(tensors, samples)])
        return cls(stacked)

    def unpack(self) -> List[AbstractModelFeature]:
        """Inherited: the samples of a batch (a sample unpacks to itself)."""
        if not self.is_batched:
            return [self]
        return [type(self)({key: value[index] for key, value in self.data.items()}) for index in range(self.batch_size)]
