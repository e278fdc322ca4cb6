"""``flowdrive cluster`` and ``flowdrive train`` on a small exported dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from flowdrive_planner.cli import main
from flowdrive_planner.model.checkpoint import load_checkpoint
from flowdrive_planner.training.balancing import ClusterModel

PNG = b"\x89PNG\r\n\x1a\n"


def test_cluster_command_writes_the_model_and_both_figures(
    exported_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    status = main(
        [
            "cluster",
            "--data",
            str(exported_dataset),
            "--output",
            str(tmp_path),
            "--num-clusters",
            "4",
            "--samples-per-cluster",
            "3",
        ]
    )
    assert status == 0
    model = ClusterModel.load(tmp_path / "clusters.npz")
    assert model.num_clusters == 4 and int(model.counts.sum()) == 24
    for name in ("cluster_centers.png", "cluster_counts.png"):
        assert (tmp_path / name).read_bytes()[:8] == PNG
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("24 samples, 4 clusters")
    rows = [line.split("|") for line in lines[2:]]
    assert sorted(int(r[3]) for r in rows) == sorted(model.counts.tolist())
    per_epoch = np.array([[float(v) for v in r[4].split()] for r in rows])
    np.testing.assert_allclose(per_epoch.sum(0), [24, 24, 24], atol=3)  # each strategy draws N per epoch (rounded)
    np.testing.assert_allclose(per_epoch[:, 2], 6, atol=1)  # cluster balancing: N / K each


def test_train_command_trains_and_writes_an_ema_model(exported_dataset: Path, tmp_path: Path) -> None:
    threads = torch.get_num_threads()
    try:
        status = main(
            [
                "train",
                "--config",
                "config/training/small_cpu.yaml",
                f"data.path={exported_dataset}",
                f"loop.output_dir={tmp_path}",
                "loop.max_steps=2",
                "loop.batch_size=4",
                "loop.progress=false",
                "data.num_workers=0",
                "data.num_clusters=3",
                "model.hidden_dim=32",
                "model.num_heads=2",
                "loop.num_threads=1",
            ]
        )
    finally:
        torch.set_num_threads(threads)
    assert status == 0
    net = load_checkpoint(tmp_path / "model.pt")
    assert net.config.hidden_dim == 32 and (tmp_path / "checkpoints" / "step_00000002.pt").is_file()
