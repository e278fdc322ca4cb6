"""Damaged copies of exported datasets for the tests: a flipped byte inside one ``.npz`` member (the zip stays
intact, only the member's CRC-32 no longer matches), or NaN values written as a valid shard."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np

from flowdrive_planner.world.synthetic.export import load_shard, write_npz


def flip_member_byte(path: Path, member: str, offset: int = 1000) -> None:
    """Invert one byte of ``member``'s data, ``offset`` bytes after the start of its ``.npy`` payload."""
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo(f"{member}.npy")
    data = bytearray(path.read_bytes())
    name_length, extra_length = (
        int.from_bytes(data[info.header_offset + k : info.header_offset + k + 2], "little") for k in (26, 28)
    )
    position = info.header_offset + 30 + name_length + extra_length + offset
    assert offset < info.file_size
    data[position] ^= 0xFF
    path.write_bytes(bytes(data))


def copy_dataset(source: Path, target: Path) -> Path:
    """A copy of an export folder (the session fixture must stay intact)."""
    shutil.copytree(source, target)
    return target


def poison_shard(path: Path, key: str = "lanes") -> None:
    """Rewrite a shard as a valid archive whose ``key`` array is NaN in every sample."""
    arrays = load_shard(path)
    arrays[key] = np.full_like(arrays[key], np.nan)
    write_npz(path, arrays)
