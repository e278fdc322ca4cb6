"""``flowdrive cluster`` and ``flowdrive train`` on a small exported dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from flowdrive_planner.cli import main
from flowdrive_planner.model.checkpoint import load_checkpoint
from flowdrive_planner.training.balancing import ClusterModel
from tests.disk_full import file_size_limit
from tests.training.corruption import copy_dataset, flip_member_byte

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


def _train(data: Path, output: Path, *overrides: str) -> int:
    threads = torch.get_num_threads()
    try:
        return main(
            [
                "train",
                "--config",
                "config/training/small_cpu.yaml",
                f"data.path={data}",
                f"loop.output_dir={output}",
                "loop.max_steps=6",
                "loop.batch_size=4",
                "loop.progress=false",
                "data.num_workers=0",
                "data.num_clusters=3",
                "model.hidden_dim=32",
                "model.num_heads=2",
                "loop.num_threads=1",
                *overrides,
            ]
        )
    finally:
        torch.set_num_threads(threads)


def _one_error_line(capsys: pytest.CaptureFixture) -> str:
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("flowdrive train: error: "), lines
    return lines[0]


def test_a_corrupted_shard_stops_the_train_command_naming_the_shard(
    exported_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    data = copy_dataset(exported_dataset, tmp_path / "data")
    flip_member_byte(data / "shard_00001.npz", "lanes")
    # one loader worker (the small_cpu.yaml setting): its error is reported as the worker's one line
    status = _train(data, tmp_path / "run", "data.balance=none", "data.num_workers=1")  # 6 x 4: every sample
    assert status == 1
    line = _one_error_line(capsys)
    assert "shard_00001.npz[lanes]: corrupt member" in line and "(in DataLoader worker process 0)" in line
    assert not (tmp_path / "run" / "model.pt").exists()


def test_a_full_disk_during_training_is_one_line_naming_the_file(
    exported_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    with file_size_limit(64_000):  # losses.csv and clusters.npz fit, a checkpoint does not
        status = _train(exported_dataset, tmp_path / "run", "loop.checkpoint_every=2")
    assert status == 1
    line = _one_error_line(capsys)
    assert "[Errno 27] File too large: " in line and "step_00000002.pt" in line
    assert list((tmp_path / "run" / "checkpoints").iterdir()) == []


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("loop.max_steps=abc", "TrainingConfig.loop.max_steps: expected an int, got 'abc' (str)"),
        ("data=[1,2]", "training config override 'data=[1,2]': Cannot merge DictConfig with ListConfig"),
        ("loop.max_steps=[1", "training config override 'loop.max_steps=[1': while parsing a flow sequence"),
        ("loop.max_steps=${", "training config override 'loop.max_steps=${': no viable alternative"),
    ],
)
def test_a_bad_override_is_one_line(
    exported_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture, override: str, expected: str
) -> None:
    assert _train(exported_dataset, tmp_path / "run", override) == 1
    assert expected in _one_error_line(capsys)
    assert not (tmp_path / "run").exists()
