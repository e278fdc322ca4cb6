"""The loss CSV: rewinding to a step (torn lines dropped), and disk errors naming the file."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from flowdrive_planner.training.loss_log import COLUMNS, LossLog, read_loss_log
from tests.disk_full import file_size_limit


def _row(step: int) -> dict:
    return {
        "step": step,
        "epoch": 0,
        "loss": 0.5 / step,
        "lr": 1e-4,
        "grad_norm": 1.5,
        "samples": 4 * step,
        "elapsed_s": 0.1,
    }


def test_rewind_keeps_the_complete_rows_up_to_the_step(tmp_path: Path) -> None:
    log = LossLog(tmp_path / "losses.csv")
    for step in range(1, 6):
        log.append(_row(step))
    with open(log.path, "a") as stream:
        stream.write("6,0,0.08")  # torn by a kill
    log.rewind(3)
    assert [row["step"] for row in read_loss_log(log.path)] == [1, 2, 3]
    assert read_loss_log(log.path)[1] == _row(2)
    log.rewind(0)
    assert log.path.read_text() == ",".join(COLUMNS) + "\n" and os.listdir(tmp_path) == ["losses.csv"]


def test_disk_errors_name_the_file_and_a_failed_rewind_keeps_the_old_log(tmp_path: Path) -> None:
    log = LossLog(tmp_path / "losses.csv")
    for step in range(1, 40):
        log.append(_row(step))
    size = log.path.stat().st_size
    with file_size_limit(size), pytest.raises(OSError) as error:
        log.append(_row(40))
    assert error.value.errno == errno.EFBIG and error.value.filename == str(log.path)
    before = log.path.read_bytes()
    with file_size_limit(100), pytest.raises(OSError) as error:
        log.rewind(20)  # the new file would pass 100 bytes
    assert error.value.filename == str(log.path)
    assert log.path.read_bytes() == before and os.listdir(tmp_path) == ["losses.csv"]
