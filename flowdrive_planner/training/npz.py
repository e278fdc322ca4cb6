"""Read the arrays of an ``.npz`` archive memory-mapped, without loading them (uncompressed members only).

``np.load`` ignores ``mmap_mode`` for ``.npz`` files. An uncompressed (``ZIP_STORED``) member is a plain ``.npy``
file at a fixed offset inside the archive, so it can be mapped directly: the local zip header gives the data start,
the ``.npy`` header gives dtype, shape and order. Compressed, 0-d or empty members are read normally. Object arrays
are refused (no pickles).

A memory map skips the zip CRC-32 check that a normal read does, so corrupted bytes inside an intact archive would
go unnoticed: ``verify`` reads the chosen members once, in 1 MB chunks, and checks their CRC-32 (a mismatch is a
``ValueError`` naming the file and the member).
"""

from __future__ import annotations

import os
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Collection, Dict, Union

import numpy as np

__all__ = ["open_npz"]

PathLike = Union[str, "os.PathLike[str]"]
_LOCAL_HEADER = struct.Struct("<IHHHHHIIIHH")  # zip local file header (30 bytes)
_LOCAL_SIGNATURE = 0x04034B50
_CHUNK = 1 << 20
_CORRUPT = (zipfile.BadZipFile, EOFError, zlib.error)  # bad CRC-32, truncated member, bad deflate stream


def _read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, where: str) -> np.ndarray:
    try:
        with archive.open(info) as stream:
            return np.lib.format.read_array(stream, allow_pickle=False)
    except _CORRUPT as error:
        raise ValueError(f"{where}: corrupt member ({error})") from error


def _verify_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, where: str) -> None:
    """Read the member to its end (the zip reader checks its CRC-32 there)."""
    try:
        with archive.open(info) as stream:
            while stream.read(_CHUNK):
                pass
    except _CORRUPT as error:
        raise ValueError(f"{where}: corrupt member, its bytes do not match the archive's checksum ({error})") from error


def open_npz(path: PathLike, mmap: bool = True, verify: Union[bool, Collection[str]] = False) -> Dict[str, np.ndarray]:
    """All arrays of ``path`` by name (``.npy`` suffix removed); uncompressed members memory-mapped read-only.

    ``verify``: check the CRC-32 of every member (``True``) or of the named ones before mapping them (members read
    normally are always checked).

    Raises:
        FileNotFoundError: no file.
        ValueError: not a zip archive, a member that is not ``.npy``, an object array, or a corrupt member (bad
            CRC-32, truncated).
    """
    source = Path(path)
    if not source.is_file():
        raise FileNotFoundError(f"npz {source}: no such file")
    try:
        archive = zipfile.ZipFile(source)
    except zipfile.BadZipFile as error:
        raise ValueError(f"npz {source}: not a zip archive ({error})") from error
    arrays: Dict[str, np.ndarray] = {}
    with archive, open(source, "rb") as raw:
        for info in archive.infolist():
            if not info.filename.endswith(".npy"):
                raise ValueError(f"npz {source}: member {info.filename!r} is not a .npy array")
            name = info.filename[: -len(".npy")]
            where = f"npz {source}[{name}]"
            if not mmap or info.compress_type != zipfile.ZIP_STORED:
                arrays[name] = _read_member(archive, info, where)
                continue
            if verify is True or (verify is not False and name in verify):
                _verify_member(archive, info, where)
            raw.seek(info.header_offset)
            fields = _LOCAL_HEADER.unpack(raw.read(_LOCAL_HEADER.size))
            if fields[0] != _LOCAL_SIGNATURE:
                raise ValueError(f"{where}: corrupt zip local header")
            raw.seek(info.header_offset + _LOCAL_HEADER.size + fields[9] + fields[10])
            version = np.lib.format.read_magic(raw)
            if version not in ((1, 0), (2, 0)):  # version 3 (utf-8 field names): read it normally
                arrays[name] = _read_member(archive, info, where)
                continue
            read_header = (
                np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            )
            shape, fortran, dtype = read_header(raw)
            if dtype.hasobject:
                raise ValueError(f"{where}: object arrays are not supported (no pickles)")
            if len(shape) == 0 or int(np.prod(shape)) == 0:
                arrays[name] = _read_member(archive, info, where)
                continue
            arrays[name] = np.memmap(
                source, dtype=dtype, mode="r", shape=shape, order="F" if fortran else "C", offset=raw.tell()
            )
    return arrays
