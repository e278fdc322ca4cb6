"""``flowdrive cluster``: k-means on a dataset's ego futures, with plots of the clusters and the balancing
strategies."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flowdrive_planner.cli.numeric_options import check_positive_options

__all__ = ["register"]


def _cluster(args: argparse.Namespace) -> int:
    import numpy as np

    from flowdrive_planner.training.balancing import (
        ClusterModel,
        expected_class_counts,
        fit_clusters,
        future_descriptors,
        sample_weights,
    )
    from flowdrive_planner.training.cluster_plots import plot_cluster_centers, plot_strategy_counts
    from flowdrive_planner.training.dataset import open_dataset

    check_positive_options(args, "--num-clusters", "--samples-per-cluster")
    dataset = open_dataset(args.data)
    futures = dataset.futures()
    descriptors = future_descriptors(futures)
    output = Path(args.output)
    if args.clusters is not None:
        model = ClusterModel.load(args.clusters)
    else:
        model = fit_clusters(descriptors, min(args.num_clusters, len(descriptors)), args.seed)
        model.save(output / "clusters.npz")
    labels = model.assign(descriptors)
    types = dataset.scenario_types()
    counts = {
        "none": expected_class_counts(labels, None, model.num_clusters),
        "scenario": expected_class_counts(labels, sample_weights("scenario", scenario_types=types), model.num_clusters),
        "cluster": expected_class_counts(
            labels, sample_weights("cluster", futures, clusters=model), model.num_clusters
        ),
    }
    plot_cluster_centers(output / "cluster_centers.png", model, futures, labels, args.samples_per_cluster)
    plot_strategy_counts(output / "cluster_counts.png", counts)
    ends = model.centers_m()[:, -1]
    print(f"{len(labels)} samples, {model.num_clusters} clusters -> {output}")
    print("cluster | end x [m] | end y [m] | samples | per epoch: none  scenario  cluster")
    for c in np.argsort(-counts["none"], kind="stable"):
        print(
            f"{c:7d} | {ends[c, 0]:9.1f} | {ends[c, 1]:9.1f} | {int(counts['none'][c]):7d} | "
            f"{counts['none'][c]:14.0f} {counts['scenario'][c]:9.0f} {counts['cluster'][c]:8.0f}"
        )
    return 0


def register(subparsers: Any) -> None:
    """Add ``flowdrive cluster``."""
    parser = subparsers.add_parser(
        "cluster",
        help="cluster the ego futures of a dataset and plot the clusters and the balancing strategies",
        description="k-means on the normalized logged ego futures (no augmentation); writes clusters.npz, "
        "cluster_centers.png (centres over sample trajectories) and cluster_counts.png (per-cluster samples per "
        "epoch under no, scenario-type and cluster balancing), and prints the table.",
    )
    parser.add_argument("--data", required=True, help="export folder / index.json, official .npz folder or list")
    parser.add_argument("--output", required=True, help="folder for clusters.npz and the two PNGs")
    parser.add_argument("--num-clusters", type=int, default=20, help="K (default 20)")
    parser.add_argument("--seed", type=int, default=42, help="k-means seed (default 42)")
    parser.add_argument("--clusters", type=Path, default=None, help="use this cluster model instead of fitting")
    parser.add_argument("--samples-per-cluster", type=int, default=30, help="trajectories drawn per panel")
    parser.set_defaults(func=_cluster)
