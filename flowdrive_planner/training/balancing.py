"""Data balancing (reference §6): per-sample sampling weights by ego-trajectory cluster, by scenario type, or none.

**Cluster-based** (the paper's; default): each sample's logged ego future, normalized with the ``state`` statistics
(x: (x - 10) / 20, y: y / 20) and flattened to ``[x1, y1, x2, y2, ...]`` (80 values for 40 poses), is assigned to
the nearest of K = 20 k-means centres (Euclidean). Unlike the official code the assignment uses the *raw* future,
never an augmented one, so the weights are deterministic. The k-means model is fitted with scikit-learn (k-means++,
``n_init`` restarts, fixed seed) and stored as ``.npz`` or ``.json`` (never a pickle).

**Scenario-based**: the classes are the scenario types.

**Weights**: class frequency ``f_c = n_c / N``, ``w_c = 1 / (f_c + 1e-4)``, normalized to mean 1 over the classes
that occur (an empty class would only change the scale); a sample's weight is its class's. Drawing N samples with
replacement proportionally to the weights gives every class about the same share.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Dict, Literal, Optional, Sequence, Tuple, Union

import numpy as np

from flowdrive_planner.atomic_files import atomic_write
from flowdrive_planner.features.normalize import NormalizationStats

__all__ = [
    "BALANCE_STRATEGIES",
    "BalanceStrategy",
    "ClusterModel",
    "class_labels",
    "expected_class_counts",
    "fit_clusters",
    "future_descriptors",
    "inverse_frequency_weights",
    "sample_weights",
]

LOG = logging.getLogger(__name__)
BalanceStrategy = Literal["none", "scenario", "cluster"]
BALANCE_STRATEGIES: Tuple[str, ...] = ("none", "scenario", "cluster")
FORMAT = "flowdrive-clusters-v1"
PathLike = Union[str, "os.PathLike[str]"]


def future_descriptors(future: Any, stats: Optional[NormalizationStats] = None) -> np.ndarray:
    """Normalized, flattened ego-future xy: ``[N, T, >= 2]`` (x, y [m], ...) -> ``[N, 2 T]`` float64."""
    array = np.asarray(future, dtype=np.float64)
    if array.ndim != 3 or array.shape[-1] < 2:
        raise ValueError(f"future: expected shape [N, T, >= 2] (x, y, ...), got {list(array.shape)}")
    mean, std = (stats or NormalizationStats()).values["state"]
    xy = (array[..., :2] - np.asarray(mean[:2])) / np.asarray(std[:2])
    return xy.reshape(array.shape[0], -1)


@dataclass(frozen=True, eq=False)
class ClusterModel:
    """K-means centres of normalized ego futures.

    Attributes:
        centers: ``[K, 2 T]`` float64, in :func:`future_descriptors` units.
        counts: ``[K]`` int64, fitted samples per cluster.
        seed: k-means seed.
        extra: metadata (JSON-serialisable).
    """

    centers: np.ndarray
    counts: np.ndarray
    seed: int = 42
    extra: Dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        centers = np.asarray(self.centers, dtype=np.float64)
        counts = np.asarray(self.counts, dtype=np.int64)
        if centers.ndim != 2 or centers.shape[0] < 1 or centers.shape[1] % 2:
            raise ValueError(f"ClusterModel.centers: expected shape [K, 2 T], got {list(centers.shape)}")
        if counts.shape != (centers.shape[0],):
            raise ValueError(f"ClusterModel.counts: expected shape [{centers.shape[0]}], got {list(counts.shape)}")
        if not np.all(np.isfinite(centers)):
            raise ValueError("ClusterModel.centers: expected finite values")
        object.__setattr__(self, "centers", centers)
        object.__setattr__(self, "counts", counts)

    @property
    def num_clusters(self) -> int:
        """K."""
        return int(self.centers.shape[0])

    def centers_m(self, stats: Optional[NormalizationStats] = None) -> np.ndarray:
        """Centres as trajectories ``[K, T, 2]`` in metres (ego frame)."""
        mean, std = (stats or NormalizationStats()).values["state"]
        xy = self.centers.reshape(self.num_clusters, -1, 2)
        return xy * np.asarray(std[:2]) + np.asarray(mean[:2])

    def assign(self, descriptors: np.ndarray, chunk: int = 4096) -> np.ndarray:
        """Nearest-centre labels ``[N]`` int64 of ``descriptors [N, 2 T]`` (ties: the lowest index)."""
        x = np.asarray(descriptors, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.centers.shape[1]:
            raise ValueError(f"descriptors: expected shape [N, {self.centers.shape[1]}], got {list(x.shape)}")
        labels = np.empty(x.shape[0], dtype=np.int64)
        for start in range(0, x.shape[0], chunk):
            block = x[start : start + chunk]
            distances = ((block[:, None, :] - self.centers[None]) ** 2).sum(-1)
            labels[start : start + chunk] = distances.argmin(1)
        return labels

    # ----------------------------------------------------------------------------------------------------------------
    def to_dict(self) -> Dict[str, Any]:
        """JSON-ready mapping."""
        return {
            "format": FORMAT,
            "num_clusters": self.num_clusters,
            "seed": self.seed,
            "centers": self.centers.tolist(),
            "counts": self.counts.tolist(),
            "extra": self.extra,
        }

    @classmethod
    def from_dict(cls, mapping: Dict[str, Any]) -> ClusterModel:
        """Inverse of :meth:`to_dict`."""
        if mapping.get("format") != FORMAT:
            raise ValueError(f"ClusterModel: expected format {FORMAT!r}, got {mapping.get('format')!r}")
        return cls(
            np.asarray(mapping["centers"]),
            np.asarray(mapping["counts"]),
            int(mapping["seed"]),
            dict(mapping.get("extra") or {}),
        )

    def save(self, path: PathLike) -> Path:
        """Write ``.json`` or ``.npz`` (chosen by the suffix) atomically; returns the path."""
        target = Path(path)
        if target.suffix == ".json":
            data = (json.dumps(self.to_dict()) + "\n").encode()

            def write(stream: BinaryIO) -> None:
                stream.write(data)

        elif target.suffix == ".npz":
            meta = json.dumps({"format": FORMAT, "seed": self.seed, "extra": self.extra})

            def write(stream: BinaryIO) -> None:
                np.savez(stream, centers=self.centers, counts=self.counts, meta=np.array(meta))

        else:
            raise ValueError(f"ClusterModel.save: expected a .json or .npz path, got {target}")
        return atomic_write(target, write)

    @classmethod
    def load(cls, path: PathLike) -> ClusterModel:
        """Read a file written by :meth:`save` (``.npz`` is read with ``allow_pickle=False``)."""
        source = Path(path)
        if not source.is_file():
            raise FileNotFoundError(f"cluster model {source}: no such file")
        if source.suffix == ".json":
            return cls.from_dict(json.loads(source.read_text()))
        if source.suffix != ".npz":
            raise ValueError(f"ClusterModel.load: expected a .json or .npz path, got {source}")
        with np.load(source, allow_pickle=False) as archive:
            meta = json.loads(str(archive["meta"]))
            return cls.from_dict({**meta, "centers": archive["centers"], "counts": archive["counts"]})


def fit_clusters(descriptors: np.ndarray, num_clusters: int = 20, seed: int = 42, n_init: int = 10) -> ClusterModel:
    """K-means (scikit-learn, k-means++ init, ``n_init`` restarts) on ``descriptors [N, 2 T]``; deterministic."""
    from sklearn.cluster import KMeans  # heavy import, only when fitting

    x = np.asarray(descriptors, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"descriptors: expected shape [N, 2 T], got {list(x.shape)}")
    if not 1 <= num_clusters <= x.shape[0]:
        raise ValueError(f"num_clusters: expected 1 <= K <= N = {x.shape[0]}, got {num_clusters}")
    kmeans = KMeans(n_clusters=num_clusters, random_state=seed, n_init=n_init).fit(x)
    model = ClusterModel(
        kmeans.cluster_centers_,
        np.zeros(num_clusters, dtype=np.int64),
        seed,
        {"num_samples": int(x.shape[0]), "inertia": float(kmeans.inertia_)},
    )
    counts = np.bincount(model.assign(x), minlength=num_clusters)
    return ClusterModel(model.centers, counts, seed, model.extra)


def inverse_frequency_weights(labels: np.ndarray, num_classes: int, epsilon: float = 1e-4) -> np.ndarray:
    """Class weights ``[num_classes]``: ``1 / (f_c + epsilon)`` normalized to mean 1 over the occurring classes
    (absent classes get 0)."""
    labels = np.asarray(labels)
    if labels.ndim != 1 or labels.size == 0 or labels.dtype.kind not in "iu":
        raise ValueError(f"labels: expected a non-empty integer array [N], got {labels.dtype} {list(labels.shape)}")
    if labels.min() < 0 or labels.max() >= num_classes:
        raise ValueError(f"labels: expected values in [0, {num_classes}), got [{labels.min()}, {labels.max()}]")
    frequency = np.bincount(labels, minlength=num_classes) / labels.size
    weights = np.where(frequency > 0, 1.0 / (frequency + epsilon), 0.0)
    return weights / weights[frequency > 0].mean()


def class_labels(names: Sequence[str]) -> Tuple[np.ndarray, Tuple[str, ...]]:
    """Integer labels ``[N]`` of string classes and the sorted class names."""
    classes, labels = np.unique(np.asarray(list(names), dtype=str), return_inverse=True)
    return labels.astype(np.int64).reshape(-1), tuple(classes.tolist())


def sample_weights(
    strategy: BalanceStrategy,
    future: Optional[np.ndarray] = None,
    scenario_types: Optional[Sequence[str]] = None,
    clusters: Optional[ClusterModel] = None,
) -> Optional[np.ndarray]:
    """Per-sample weights ``[N]`` (mean over classes 1) for ``strategy``; ``None`` for ``"none"`` (uniform).

    Args:
        strategy: ``"none"``, ``"scenario"`` (needs ``scenario_types``) or ``"cluster"`` (needs ``future [N, T, 3]``,
            the raw logged futures, and ``clusters``).
    """
    if strategy == "none":
        return None
    if strategy == "scenario":
        if scenario_types is None:
            raise ValueError("sample_weights: strategy 'scenario' needs scenario_types")
        labels, classes = class_labels(scenario_types)
        return inverse_frequency_weights(labels, len(classes))[labels]
    if strategy == "cluster":
        if future is None or clusters is None:
            raise ValueError("sample_weights: strategy 'cluster' needs future and clusters")
        labels = clusters.assign(future_descriptors(future))
        return inverse_frequency_weights(labels, clusters.num_clusters)[labels]
    raise ValueError(f"sample_weights: strategy expected one of {BALANCE_STRATEGIES}, got {strategy!r}")


def expected_class_counts(
    labels: np.ndarray, weights: Optional[np.ndarray], num_classes: int, num_draws: Optional[int] = None
) -> np.ndarray:
    """Expected draws per class ``[num_classes]`` when ``num_draws`` (default N) samples are drawn proportionally
    to ``weights`` (``None``: uniformly)."""
    labels = np.asarray(labels, dtype=np.int64)
    w = np.ones(labels.size) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != labels.shape:
        raise ValueError(f"weights: expected shape {list(labels.shape)}, got {list(w.shape)}")
    draws = labels.size if num_draws is None else int(num_draws)
    return draws * np.bincount(labels, weights=w, minlength=num_classes) / w.sum()
