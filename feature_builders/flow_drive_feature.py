""":class:`FlowDriveModelFeature`: the FlowDrive network inputs as a devkit ``AbstractModelFeature``.

The tensors keep the official key names and dtypes of
:class:`~flowdrive_planner.features.layout.FlowDriveFeatures` (raw SI units, ego frame, unnormalized). A sample is
unbatched (``lanes [70, 20, 12]``), a collated batch has a leading ``B``. The devkit cache stores
:meth:`FlowDriveModelFeature.serialize` (a plain dict of numpy arrays) gzip-pickled.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Mapping

import torch
from nuplan.planning.training.preprocessing.features.abstract_model_feature import (
    AbstractModelFeature,
    FeatureDataType,
    to_tensor,
)

from flowdrive_planner.features import FlowDriveFeatures

__all__ = ["FEATURE_KEYS", "FlowDriveModelFeature"]

FEATURE_KEYS = tuple(FlowDriveFeatures.__dataclass_fields__)


@dataclass
class FlowDriveModelFeature(AbstractModelFeature):
    """The FlowDrive inputs of one sample or a batch (numpy arrays or torch tensors).

    Attributes:
        data: official key name -> array (every key of :data:`FEATURE_KEYS`).
    """

    data: Dict[str, FeatureDataType]

    def __post_init__(self) -> None:
        missing = [key for key in FEATURE_KEYS if key not in self.data]
        if missing:
            raise ValueError(f"FlowDriveModelFeature.data: missing keys {missing}")
        self.data = {key: self.data[key] for key in FEATURE_KEYS}

    @classmethod
    def from_features(cls, features: FlowDriveFeatures) -> FlowDriveModelFeature:
        """Wrap core features (stored as numpy arrays, the cacheable form)."""
        return cls(dict(features.to_official_dict()))

    def to_features(self) -> FlowDriveFeatures:
        """The core :class:`FlowDriveFeatures` (torch tensors; validates shapes and dtypes)."""
        return FlowDriveFeatures(**{key: to_tensor(value) for key, value in self.data.items()})

    @property
    def is_batched(self) -> bool:
        """True when the arrays carry a leading batch dimension."""
        return len(self.data["ego_current_state"].shape) == 2

    @property
    def batch_size(self) -> int:
        """``B`` (1 for a sample)."""
        return int(self.data["ego_current_state"].shape[0]) if self.is_batched else 1

    def serialize(self) -> Dict[str, Any]:
        """Inherited: the plain dict of arrays written to the feature cache."""
        return {key: value for key, value in self.data.items()}

    @classmethod
    def deserialize(cls, data: Mapping[str, Any]) -> FlowDriveModelFeature:
        """Inherited: from :meth:`serialize` output (numpy arrays or tensors)."""
        return cls({key: data[key] for key in FEATURE_KEYS if key in data})

    def to_feature_tensor(self) -> FlowDriveModelFeature:
        """Inherited: every array as a torch tensor."""
        return FlowDriveModelFeature({key: to_tensor(value) for key, value in self.data.items()})

    def to_device(self, device: torch.device) -> FlowDriveModelFeature:
        """Inherited: every tensor on ``device``."""
        return FlowDriveModelFeature({key: to_tensor(value).to(device) for key, value in self.data.items()})

    @classmethod
    def collate(cls, batch: List[AbstractModelFeature]) -> FlowDriveModelFeature:
        """Inherited: stack unbatched samples (concatenate batches) into one batched feature of tensors."""
        if not batch:
            raise ValueError("FlowDriveModelFeature.collate: expected at least one sample, got none")
        samples = [sample for sample in batch if isinstance(sample, FlowDriveModelFeature)]
        if len(samples) != len(batch):
            raise ValueError("FlowDriveModelFeature.collate: expected FlowDriveModelFeature samples only")
        stacked = {}
        for key in FEATURE_KEYS:
            tensors = [to_tensor(sample.data[key]) for sample in samples]
            stacked[key] = torch.cat([t if s.is_batched else t.unsqueeze(0) for t, s in zip(tensors, samples)])
        return cls(stacked)

    def unpack(self) -> List[AbstractModelFeature]:
        """Inherited: the samples of a batch (a sample unpacks to itself)."""
        if not self.is_batched:
            return [self]
        return [
            FlowDriveModelFeature({key: value[index] for key, value in self.data.items()})
            for index in range(self.batch_size)
        ]
