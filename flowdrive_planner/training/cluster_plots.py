"""Figures of the trajectory clusters (the paper's Fig. 3 and 4), drawn with matplotlib's object API (no pyplot,
no global backend change).

* :func:`plot_cluster_centers`: one panel per cluster, its centre (thick) over sample trajectories (thin), in metres.
* :func:`plot_strategy_counts`: per-cluster sample counts of one epoch under each balancing strategy (bars).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Mapping, Union

import numpy as np

from flowdrive_planner.training.balancing import ClusterModel

__all__ = ["plot_cluster_centers", "plot_strategy_counts"]

PathLike = Union[str, "os.PathLike[str]"]


def _save(figure: object, path: PathLike) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(figure)  # type: ignore[arg-type]
    figure.savefig(target, dpi=120)  # type: ignore[attr-defined]
    return target


def plot_cluster_centers(
    path: PathLike,
    clusters: ClusterModel,
    futures: np.ndarray,
    labels: np.ndarray,
    samples_per_cluster: int = 30,
    seed: int = 0,
) -> Path:
    """Write the centres figure to ``path`` (PNG).

    Args:
        clusters: the k-means model.
        futures: ``[N, T, >= 2]`` raw logged futures (x, y [m]).
        labels: ``[N]`` cluster of each future.
        samples_per_cluster: trajectories drawn per panel (chosen at random with ``seed``).
    """
    from matplotlib.figure import Figure

    k = clusters.num_clusters
    columns = min(5, k)
    rows = math.ceil(k / columns)
    figure = Figure(figsize=(3.0 * columns, 2.6 * rows), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False)
    centers = clusters.centers_m()
    rng = np.random.default_rng(seed)
    order = np.argsort(-np.bincount(labels, minlength=k), kind="stable")
    chosen = {
        c: rng.choice(
            np.flatnonzero(labels == c), size=min(samples_per_cluster, int((labels == c).sum())), replace=False
        )
        for c in range(k)
    }
    shown = np.concatenate([centers.reshape(-1, 2)] + [futures[i, :, :2].reshape(-1, 2) for i in chosen.values()])
    forward = (min(-5.0, float(shown[:, 0].min()) - 2.0), float(shown[:, 0].max()) + 5.0)
    lateral = max(float(np.abs(shown[:, 1]).max()) + 3.0, (forward[1] - forward[0]) / 3.0)
    for panel, axis in enumerate(axes.flat):
        if panel >= k:
            axis.set_visible(False)
            continue
        cluster = int(order[panel])
        members = np.flatnonzero(labels == cluster)
        for index in chosen[cluster]:
            axis.plot(futures[index, :, 1], futures[index, :, 0], color="0.65", linewidth=0.6)
        axis.plot(centers[cluster, :, 1], centers[cluster, :, 0], color="tab:red", linewidth=2.0)
        axis.set_title(f"cluster {cluster}: {members.size} ({100.0 * members.size / labels.size:.1f} %)", fontsize=9)
        axis.set_xlim(lateral, -lateral)  # +y (left) drawn on the left, as seen from the driver
        axis.set_ylim(*forward)
        axis.set_aspect("equal")
        axis.tick_params(labelsize=7)
    figure.suptitle("ego-future clusters (centre red, samples grey; x forward up, y left) [m]")
    return _save(figure, path)


def plot_strategy_counts(path: PathLike, counts: Mapping[str, np.ndarray]) -> Path:
    """Write grouped bars of per-cluster counts, one bar series per strategy (``name -> [K]``), to ``path``;
    clusters ordered by decreasing count under the first strategy."""
    from matplotlib.figure import Figure

    names = list(counts)
    if not names:
        raise ValueError("plot_strategy_counts: expected at least one strategy, got none")
    k = len(counts[names[0]])
    order = np.argsort(-np.asarray(counts[names[0]]), kind="stable")  # by the first strategy's count
    figure = Figure(figsize=(max(6.0, 0.55 * k), 3.6), layout="constrained")
    axis = figure.add_subplot()  # one Axes (typed as such by every matplotlib, unlike subplots())
    width = 0.8 / len(names)
    positions = np.arange(k)
    for i, name in enumerate(names):
        axis.bar(positions + (i - (len(names) - 1) / 2) * width, np.asarray(counts[name])[order], width, label=name)
    axis.set_xticks(positions, [str(c) for c in order])
    axis.set_xlabel(f"cluster (by {names[0]} count)")
    axis.set_ylabel("samples per epoch")
    axis.legend()
    axis.set_title("per-cluster samples under each balancing strategy")
    return _save(figure, path)
