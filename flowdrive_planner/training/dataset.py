"""Training datasets: the embedded world's sharded ``.npz`` export and official per-scenario ``.npz`` files.

A sample is the raw (un-normalized) :class:`FlowDriveFeatures` of one planning instant, its logged ego future
``[40, 3]`` (x [m], y [m], heading [rad], ego frame, t = 0.1 ... 4.0 s) and its scenario type. Both sources use the
official key names (``FlowDriveFeatures.from_official_dict``) plus ``ego_agent_future`` and ``scenario_type``.

* :class:`ShardedDataset` reads ``index.json`` + ``shard_*.npz`` (``flowdrive_planner.world.synthetic.export``). Shards
  are opened lazily, memory-mapped (their members are stored uncompressed), at most ``max_open_shards`` at a time
  per process; nothing is opened before the first item is read, so DataLoader workers open their own. The first
  time a process opens a shard, the CRC-32 of every member is checked (a memory map would skip it): corrupted bytes
  are a ``ValueError`` naming the shard before any of its samples is used.
* :class:`OfficialNpzDataset` reads one ``.npz`` per sample (the official preprocessing output).

:func:`open_dataset` picks the reader from a path; :func:`collate_samples` stacks samples into a
:class:`TrainingBatch`.
"""

from __future__ import annotations

import bisect
import json
import os
import zipfile
import zlib
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Set, Tuple, Union

import numpy as np
import torch
from torch.utils.data import Dataset

from flowdrive_planner.features.layout import FlowDriveFeatures
from flowdrive_planner.training.npz import open_npz

__all__ = [
    "FUTURE_KEY",
    "OfficialNpzDataset",
    "ShardedDataset",
    "TrainingBatch",
    "TrainingDataset",
    "TrainingSample",
    "collate_samples",
    "open_dataset",
]

PathLike = Union[str, "os.PathLike[str]"]
FUTURE_KEY = "ego_agent_future"
TYPE_KEY = "scenario_type"
INDEX_NAME = "index.json"
SHARD_FORMAT = "flowdrive-synthetic-v1"
_METADATA = ("scenario_type", "token", "frame", "map_name")


@dataclass(frozen=True, eq=False)
class TrainingSample:
    """One sample: raw unbatched ``features``, ``future [T, 3]`` (x, y [m], heading [rad]), type and index."""

    features: FlowDriveFeatures
    future: torch.Tensor
    scenario_type: str
    index: int


@dataclass(frozen=True, eq=False)
class TrainingBatch:
    """A batch: ``features [B, ...]`` (raw), ``future [B, T, 3]``, ``scenario_types`` (B), ``indices [B]`` int64."""

    features: FlowDriveFeatures
    future: torch.Tensor
    scenario_types: Tuple[str, ...]
    indices: torch.Tensor

    @property
    def batch_size(self) -> int:
        """B."""
        return int(self.future.shape[0])

    def to(self, device: Union[str, torch.device]) -> TrainingBatch:
        """The batch on ``device``."""
        return TrainingBatch(
            self.features.to(device), self.future.to(device), self.scenario_types, self.indices.to(device)
        )

    def pin_memory(self) -> TrainingBatch:
        """Page-locked copy (used by ``DataLoader(pin_memory=True)``)."""
        return TrainingBatch(
            self.features.map(lambda t: t.pin_memory()),
            self.future.pin_memory(),
            self.scenario_types,
            self.indices.pin_memory(),
        )


def collate_samples(samples: Sequence[TrainingSample]) -> TrainingBatch:
    """Stack samples into a :class:`TrainingBatch` (the ``collate_fn`` of the training DataLoader)."""
    if not samples:
        raise ValueError("collate_samples: expected at least one sample, got none")
    return TrainingBatch(
        FlowDriveFeatures.collate([s.features for s in samples]),
        torch.stack([s.future for s in samples]),
        tuple(s.scenario_type for s in samples),
        torch.tensor([s.index for s in samples], dtype=torch.int64),
    )


def _future(value: Any, where: str) -> torch.Tensor:
    array = np.array(value, dtype=np.float32)  # copy out of a memory map
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{where}: {FUTURE_KEY} expected shape [T, 3] (x, y, heading), got {list(array.shape)}")
    return torch.from_numpy(array)


def _text(value: Any) -> str:
    return str(np.asarray(value).reshape(()).item()) if value is not None else "unknown"


class TrainingDataset(Dataset):
    """Common interface: ``len``, items as :class:`TrainingSample`, and cheap access to all futures and types."""

    def __len__(self) -> int:
        raise NotImplementedError

    def __getitem__(self, index: int) -> TrainingSample:
        raise NotImplementedError

    def futures(self) -> np.ndarray:
        """All logged ego futures ``[N, T, 3]`` float32 (for clustering; no features are read)."""
        raise NotImplementedError

    def scenario_types(self) -> List[str]:
        """All scenario types (N)."""
        raise NotImplementedError

    def sample_source(self, index: int) -> str:
        """Where sample ``index`` is stored, for messages (a file, or a shard and its row)."""
        return f"sample {self._check_index(index)}"

    def _check_index(self, index: int) -> int:
        size = len(self)
        if not -size <= index < size:
            raise IndexError(f"{type(self).__name__}: index {index} out of range for {size} samples")
        return index % size


def _sample(arrays: Mapping[str, Any], row: Optional[int], index: int, where: str) -> TrainingSample:
    """Build a sample from per-key arrays (``row`` selects a row of stacked arrays, ``None``: unstacked)."""
    values = {k: (v[row] if row is not None else v) for k, v in arrays.items() if k not in _METADATA}
    if FUTURE_KEY not in values:
        raise ValueError(f"{where}: missing key {FUTURE_KEY!r}")
    future = _future(values.pop(FUTURE_KEY), where)
    try:
        features = FlowDriveFeatures.from_official_dict(values)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from error
    kind = arrays.get(TYPE_KEY)
    return TrainingSample(features, future, _text(kind[row] if kind is not None and row is not None else kind), index)


class ShardedDataset(TrainingDataset):
    """The sharded export (``index.json`` + shards); see the module docstring.

    Args:
        root: the export folder or its ``index.json``.
        max_open_shards: shards kept open (memory-mapped) per process.
    """

    def __init__(self, root: PathLike, max_open_shards: int = 4) -> None:
        path = Path(root)
        index_path = path / INDEX_NAME if path.is_dir() else path
        if not index_path.is_file():
            raise FileNotFoundError(f"ShardedDataset: no {INDEX_NAME} at {path}")
        index = json.loads(index_path.read_text())
        if index.get("format") != SHARD_FORMAT:
            raise ValueError(
                f"ShardedDataset: {index_path} expected format {SHARD_FORMAT!r}, got {index.get('format')!r}"
            )
        if max_open_shards < 1:
            raise ValueError(f"ShardedDataset.max_open_shards: expected >= 1, got {max_open_shards}")
        self.root = index_path.parent
        self.index = index
        self.files = [self.root / str(s["file"]) for s in index["shards"]]
        sizes = [int(s["num_samples"]) for s in index["shards"]]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64).tolist()
        self.max_open_shards = int(max_open_shards)
        self._open: OrderedDict[int, Dict[str, np.ndarray]] = OrderedDict()
        self._verified: Set[int] = set()  # shards whose CRC-32 this process has checked

    def __getstate__(self) -> Dict[str, Any]:
        state = dict(self.__dict__)
        state["_open"] = OrderedDict()  # memory maps stay in their process
        return state

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def _shard(self, shard: int) -> Dict[str, np.ndarray]:
        if shard in self._open:
            self._open.move_to_end(shard)
            return self._open[shard]
        arrays = open_npz(self.files[shard], verify=shard not in self._verified)
        self._verified.add(shard)
        size = self.offsets[shard + 1] - self.offsets[shard]
        if FUTURE_KEY not in arrays or arrays[FUTURE_KEY].shape[0] != size:
            got = list(arrays[FUTURE_KEY].shape) if FUTURE_KEY in arrays else "no such key"
            raise ValueError(
                f"ShardedDataset: {self.files[shard]} expected {FUTURE_KEY} with {size} rows (index), got {got}"
            )
        self._open[shard] = arrays
        while len(self._open) > self.max_open_shards:
            self._open.popitem(last=False)
        return arrays

    def locate(self, index: int) -> Tuple[int, int]:
        """(shard, row) of sample ``index``."""
        index = self._check_index(index)
        shard = bisect.bisect_right(self.offsets, index) - 1
        return shard, index - self.offsets[shard]

    def __getitem__(self, index: int) -> TrainingSample:
        shard, row = self.locate(index)
        return _sample(self._shard(shard), row, self._check_index(index), f"{self.files[shard]}[{row}]")

    def sample_source(self, index: int) -> str:
        shard, row = self.locate(index)
        return f"{self.files[shard].name}[{row}]"

    def futures(self) -> np.ndarray:
        return np.concatenate(
            [np.array(open_npz(f, verify=(FUTURE_KEY,))[FUTURE_KEY], dtype=np.float32) for f in self.files]
        )

    def scenario_types(self) -> List[str]:
        types: List[str] = []
        for file in self.files:
            arrays = open_npz(file, verify=(TYPE_KEY,))
            count = arrays[FUTURE_KEY].shape[0]
            kinds = arrays.get(TYPE_KEY)
            types.extend([str(k) for k in np.asarray(kinds).tolist()] if kinds is not None else ["unknown"] * count)
        return types


class OfficialNpzDataset(TrainingDataset):
    """One official ``.npz`` per sample (keys of reference §1.2, ``ego_agent_future [40, 3]``, ``scenario_type``)."""

    def __init__(self, files: Sequence[PathLike]) -> None:
        self.files = [Path(f) for f in files]
        if not self.files:
            raise ValueError("OfficialNpzDataset: expected at least one .npz file, got none")

    def __len__(self) -> int:
        return len(self.files)

    def _load(self, index: int, keys: Optional[Sequence[str]] = None) -> Dict[str, np.ndarray]:
        path = self.files[index]
        if not path.is_file():
            raise FileNotFoundError(f"OfficialNpzDataset: {path}: no such file")
        try:
            with np.load(path, allow_pickle=False) as archive:
                return {k: archive[k] for k in (keys if keys is not None else archive.files) if k in archive.files}
        except (zipfile.BadZipFile, EOFError, zlib.error) as error:  # the zip reader checks every CRC-32
            raise ValueError(f"OfficialNpzDataset: {path}: corrupt file ({error})") from error

    def __getitem__(self, index: int) -> TrainingSample:
        index = self._check_index(index)
        return _sample(self._load(index), None, index, str(self.files[index]))

    def sample_source(self, index: int) -> str:
        return str(self.files[self._check_index(index)])

    def futures(self) -> np.ndarray:
        futures = []
        for i, path in enumerate(self.files):
            arrays = self._load(i, [FUTURE_KEY])
            if FUTURE_KEY not in arrays:
                raise ValueError(f"{path}: missing key {FUTURE_KEY!r}")
            futures.append(_future(arrays[FUTURE_KEY], str(path)).numpy())
        return np.stack(futures)

    def scenario_types(self) -> List[str]:
        return [_text(self._load(i, [TYPE_KEY]).get(TYPE_KEY)) for i in range(len(self))]


def open_dataset(path: PathLike, max_open_shards: int = 4) -> TrainingDataset:
    """The dataset at ``path``: an export folder or ``index.json`` (:class:`ShardedDataset`); a folder of official
    ``.npz`` files, or a JSON list of their names (official ``scenarios_training.json``; names relative to the list's
    folder) (:class:`OfficialNpzDataset`)."""
    source = Path(path)
    if (source.is_dir() and (source / INDEX_NAME).is_file()) or source.name == INDEX_NAME:
        return ShardedDataset(source, max_open_shards)
    if source.is_dir():
        files = sorted(source.glob("*.npz"))
        if not files:
            raise ValueError(f"open_dataset: {source} holds neither {INDEX_NAME} nor .npz files")
        return OfficialNpzDataset(files)
    if source.suffix == ".json" and source.is_file():
        names = json.loads(source.read_text())
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise ValueError(f"open_dataset: {source} expected a JSON list of .npz file names")
        return OfficialNpzDataset([source.parent / n for n in names])
    raise FileNotFoundError(f"open_dataset: {source} is not an export folder, index.json, .npz folder or JSON list")
