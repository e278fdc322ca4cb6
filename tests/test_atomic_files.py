"""Atomic writes: the target is replaced or untouched, no temporary file survives an error, disk errors name the
target; the sweep of temporaries left by killed writers."""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import BinaryIO, Callable

import numpy as np
import pytest
import torch

from flowdrive_planner.atomic_files import atomic_write, remove_stale_temporaries
from tests.disk_full import file_size_limit


def _write_bytes(data: bytes) -> Callable[[BinaryIO], None]:
    def write(stream: BinaryIO) -> None:
        stream.write(data)

    return write


def test_write_replaces_the_target_with_the_umask_permissions(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "file.bin"
    assert atomic_write(target, _write_bytes(b"old")) == target
    assert atomic_write(target, _write_bytes(b"new"), fsync=True) == target
    assert target.read_bytes() == b"new" and os.listdir(target.parent) == ["file.bin"]
    mask = os.umask(0o022)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask  # like open(), not private like tempfile.mkstemp


def test_a_writer_raising_mid_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "file.bin"
    target.write_bytes(b"old")

    def no_space(stream: BinaryIO) -> None:
        stream.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError, match="No space left on device") as caught:
        atomic_write(target, no_space)
    assert caught.value.errno == errno.ENOSPC and caught.value.filename == str(target)

    def broken(stream: BinaryIO) -> None:
        stream.write(b"partial")
        raise KeyError("writer bug")

    with pytest.raises(KeyError, match="writer bug"):  # other errors propagate as they are
        atomic_write(target, broken)
    assert target.read_bytes() == b"old" and os.listdir(tmp_path) == ["file.bin"]


@pytest.mark.parametrize("kind", ["torch", "numpy"])
def test_a_full_disk_is_an_oserror_naming_the_file_also_through_torch_save(tmp_path: Path, kind: str) -> None:
    # torch.save reports a failed write as "RuntimeError: ... unexpected pos"; the write's OSError is raised instead.
    target = tmp_path / f"big.{kind}"

    def write(stream: BinaryIO) -> None:
        if kind == "torch":
            torch.save({"weights": torch.zeros(100_000)}, stream)
        else:
            np.savez(stream, weights=np.zeros(100_000))

    with file_size_limit(64_000), pytest.raises(OSError) as caught:
        atomic_write(target, write)
    assert caught.value.errno == errno.EFBIG and caught.value.filename == str(target)
    assert str(target) in str(caught.value)
    assert os.listdir(tmp_path) == []


def test_stale_temporaries_of_killed_writers_are_removed_and_nothing_else(tmp_path: Path) -> None:
    stale = [tmp_path / ".step_00000003.pt.0a1b2c3d.tmp", tmp_path / ".losses.csv.deadbeef.tmp"]
    kept = [tmp_path / "step_00000003.pt", tmp_path / ".hidden", tmp_path / "notes.tmp", tmp_path / ".x.XYZ.tmp"]
    for path in stale + kept:
        path.write_bytes(b"")
    assert remove_stale_temporaries(tmp_path) == sorted(stale)
    assert sorted(os.listdir(tmp_path)) == sorted(p.name for p in kept)
    assert remove_stale_temporaries(tmp_path / "missing") == []
