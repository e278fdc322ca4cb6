"""Trainer: a resumed run (after a stop or a SIGKILL) repeats the uninterrupted run's losses; checkpoints and CSV."""

from __future__ import annotations

import errno
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import BinaryIO, Iterator, List

import pytest
import torch
from omegaconf import OmegaConf

from flowdrive_planner.model.checkpoint import load_checkpoint
from flowdrive_planner.training.checkpoints import list_checkpoints
from flowdrive_planner.training.config import DataConfig, LoopConfig, OptimConfig, TrainingConfig
from flowdrive_planner.training.loss_log import read_loss_log
from flowdrive_planner.training.non_finite import NonFiniteTrainingError
from flowdrive_planner.training.trainer import Trainer
from tests.conftest import REPO_ROOT
from tests.training.corruption import copy_dataset, poison_shard
from tests.training.helpers import TINY


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    """One intra-op thread, as the subprocess runs use (identical float reductions across processes)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def small_config(data: Path, output: Path, **loop: object) -> TrainingConfig:
    settings = {
        "output_dir": str(output),
        "max_steps": 8,
        "batch_size": 4,
        "checkpoint_every": 3,
        "keep_last": 2,
        "progress": False,
        "num_threads": 1,
        **loop,
    }
    return TrainingConfig(
        data=DataConfig(path=str(data), balance="cluster", num_clusters=4),
        model=TINY,
        optim=OptimConfig(warmup_steps=3),
        loop=LoopConfig(**settings),
    )  # type: ignore[arg-type]


def losses(output: Path) -> List[float]:
    rows = read_loss_log(output / "losses.csv")
    assert [int(r["step"]) for r in rows] == list(range(1, len(rows) + 1))
    return [r["loss"] for r in rows]


def test_resume_after_a_stop_repeats_the_uninterrupted_losses(exported_dataset: Path, tmp_path: Path) -> None:
    reference = Trainer(small_config(exported_dataset, tmp_path / "a"))
    result = reference.fit()
    assert result.step == 8 and result.model_path == tmp_path / "a" / "model.pt"
    assert [step for step, _ in list_checkpoints(tmp_path / "a" / "checkpoints")] == [6, 8]  # keep the last 2
    interrupted = Trainer(small_config(exported_dataset, tmp_path / "b"))
    interrupted.fit(until_step=5)  # "killed" after step 5: the newest checkpoint is step 3
    assert len(losses(tmp_path / "b")) == 5
    resumed = Trainer(small_config(exported_dataset, tmp_path / "b"))
    assert (resumed.step, resumed.epoch, resumed.batch_in_epoch) == (3, 0, 3)
    assert len(losses(tmp_path / "b")) == 3  # rows after the checkpoint were dropped
    resumed.fit()
    expected, got = losses(tmp_path / "a"), losses(tmp_path / "b")
    assert len(got) == 8 and max(abs(a - b) for a, b in zip(expected, got)) <= 1e-6
    assert expected[5] != expected[6]  # the steps differ (the test is not vacuous)
    for name, value in reference.net.state_dict().items():
        torch.testing.assert_close(resumed.net.state_dict()[name], value, atol=1e-6, rtol=0, msg=name)
    ema_model = load_checkpoint(tmp_path / "b" / "model.pt")
    for name, value in resumed.ema.shadow.items():
        assert torch.equal(dict(ema_model.named_parameters())[name], value), name


def test_sigkill_mid_run_then_resume(exported_dataset: Path, tmp_path: Path) -> None:
    config = small_config(exported_dataset, tmp_path / "killed", max_steps=100000, checkpoint_every=4, keep_last=3)
    config = replace(config, data=replace(config.data, balance="scenario"))
    path = tmp_path / "config.yaml"
    OmegaConf.save(OmegaConf.create(config.to_dict()), path)
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT), "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "flowdrive_planner.training", "--config", str(path)]
    deadline = time.monotonic() + 60.0
    with open(tmp_path / "stderr.txt", "w") as log:  # a file, not a pipe: a full pipe would block the child
        process = subprocess.Popen(command, cwd=REPO_ROOT, env=env, stdout=subprocess.DEVNULL, stderr=log)
        try:
            while not any(step >= 8 for step, _ in list_checkpoints(tmp_path / "killed" / "checkpoints")):
                assert process.poll() is None, (tmp_path / "stderr.txt").read_text()
                assert time.monotonic() < deadline, "no checkpoint within 60 s"
                time.sleep(0.02)
        finally:
            process.send_signal(signal.SIGKILL)
            process.wait()
    assert process.returncode == -signal.SIGKILL
    resumed = Trainer(config)
    start = resumed.step
    assert start >= 8 and start % 4 == 0
    resumed.fit(until_step=start + 4)
    baseline = Trainer(replace(config, loop=replace(config.loop, output_dir=str(tmp_path / "baseline"))))
    baseline.fit(until_step=start + 4)
    expected, got = losses(tmp_path / "baseline"), losses(tmp_path / "killed")
    assert len(got) == len(expected) == start + 4
    assert max(abs(a - b) for a, b in zip(expected, got)) <= 1e-6


def test_a_non_finite_loss_stops_training_naming_the_step_and_the_samples(
    exported_dataset: Path, tmp_path: Path
) -> None:
    data = copy_dataset(exported_dataset, tmp_path / "data")
    poison_shard(data / "shard_00001.npz")  # a valid archive whose lanes are NaN
    trainer = Trainer(small_config(data, tmp_path / "run"))
    with pytest.raises(NonFiniteTrainingError) as error:
        trainer.fit()
    message = str(error.value)
    match = re.match(r"training stopped at step (\d+): loss nan, gradient norm nan", message)
    assert match is not None, message
    step = int(match.group(1))
    assert "samples with non-finite features or future: shard_00001.npz[" in message
    assert "shard_00000.npz" not in message  # only the poisoned samples are named
    assert trainer.step == step - 1 and len(losses(tmp_path / "run")) == step - 1
    assert not (tmp_path / "run" / "model.pt").exists()
    assert all(s < step for s, _ in list_checkpoints(tmp_path / "run" / "checkpoints"))
    assert all(bool(p.isfinite().all()) for p in trainer.net.parameters())  # the bad step changed nothing


def test_a_start_without_checkpoint_drops_the_rows_and_temporaries_of_a_killed_run(
    exported_dataset: Path, tmp_path: Path
) -> None:
    # Killed while writing the first checkpoint: three rows logged, only a temporary checkpoint file on disk.
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    orphan = run / "checkpoints" / ".step_00000003.pt.0123abcd.tmp"
    orphan.write_bytes(b"torn")
    Trainer(small_config(exported_dataset, run)).fit(until_step=3)
    (run / "checkpoints" / "step_00000003.pt").unlink()
    orphan.write_bytes(b"torn")
    assert len(losses(run)) == 3
    trainer = Trainer(small_config(exported_dataset, run))
    assert trainer.step == 0 and losses(run) == [] and not orphan.exists()
    trainer.fit(until_step=2)
    assert len(losses(run)) == 2  # steps 1, 2 once each (losses() checks the numbering)


def test_a_full_disk_during_a_checkpoint_is_an_oserror_naming_it_with_no_temporary_left(
    exported_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_space(payload: object, stream: BinaryIO) -> None:
        stream.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(torch, "save", no_space)
    trainer = Trainer(small_config(exported_dataset, tmp_path / "run"))
    with pytest.raises(OSError, match="No space left on device") as error:
        trainer.fit()
    assert error.value.filename == str(tmp_path / "run" / "checkpoints" / "step_00000003.pt")
    assert list((tmp_path / "run" / "checkpoints").iterdir()) == []
