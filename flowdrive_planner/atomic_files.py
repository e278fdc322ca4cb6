"""Atomic file writes that clean up after themselves, and the sweep of the leftovers of killed writers.

:func:`atomic_write` writes into a temporary file beside the target (``.NAME.XXXXXXXX.tmp``) and renames it over the
target with ``os.replace``, so a reader sees the old file or the new one, never a torn one. Whatever happens while
writing (an exception, a full disk), the temporary file is removed before the error propagates. A disk error is
raised as an ``OSError`` that names the target, also when the writer turned it into another exception (``torch.save``
reports a full disk as ``RuntimeError: ... unexpected pos``).

A killed process cannot clean up: :func:`remove_stale_temporaries` deletes the temporary files that such writers
left in a folder (the trainer and the dataset export call it when they start).
"""

from __future__ import annotations

import os
import re
import secrets
from pathlib import Path
from typing import Any, BinaryIO, Callable, List, Optional, Tuple, Union, cast

__all__ = ["atomic_write", "atomic_write_bytes", "remove_stale_temporaries"]

PathLike = Union[str, "os.PathLike[str]"]
# ".NAME." + 8 random hex digits + ".tmp" (the names atomic_write uses)
_TEMPORARY = re.compile(r"^\..+\.[0-9a-f]{8}\.tmp$")


class _RecordingStream:
    """A binary stream that remembers the first ``OSError`` its ``write`` raised (and raises it on)."""

    def __init__(self, stream: BinaryIO) -> None:
        self._stream = stream
        self.error: Optional[OSError] = None

    def write(self, data: Any) -> int:
        try:
            return self._stream.write(data)
        except OSError as error:
            self.error = self.error or error
            raise

    def __getattr__(self, name: str) -> Any:  # flush, tell, seek, seekable, fileno, ...
        return getattr(self._stream, name)


def _disk_error(error: OSError, target: Path) -> OSError:
    """``error`` again, naming the file being written (``[Errno 28] No space left on device: 'target'``)."""
    if error.errno is None:
        return OSError(f"{target}: write failed ({error})")
    return OSError(error.errno, error.strerror or os.strerror(error.errno), str(target))


def _create_temporary(target: Path) -> Tuple[int, Path]:
    """A new empty file ``.NAME.XXXXXXXX.tmp`` beside ``target``, opened for writing; its permissions follow the
    umask like those of a plain ``open`` (``tempfile.mkstemp`` would make it private)."""
    while True:
        temporary = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), temporary
        except FileExistsError:
            continue


def atomic_write(path: PathLike, write: Callable[[BinaryIO], None], fsync: bool = False) -> Path:
    """Write ``path`` atomically: ``write(stream)`` fills a temporary file in the same folder (created if needed),
    which then replaces ``path``. Returns ``path``.

    ``fsync=True`` flushes the data to the disk before the rename (checkpoints). On any exception the temporary file
    is deleted; an ``OSError`` of the writes (also one the writer swallowed and replaced by another exception) is
    raised as an ``OSError`` naming ``path``.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = _create_temporary(target)
    except OSError as error:
        raise _disk_error(error, target) from error
    stream: Optional[_RecordingStream] = None
    try:
        try:
            with os.fdopen(handle, "wb") as raw:
                stream = _RecordingStream(raw)
                write(cast(BinaryIO, stream))
                raw.flush()
                if fsync:
                    os.fsync(raw.fileno())
            os.replace(temporary, target)
        except Exception as error:
            recorded = stream.error if stream is not None else None
            if recorded is not None:
                raise _disk_error(recorded, target) from error
            if isinstance(error, OSError) and error.filename is None:  # flush, fsync or close
                raise _disk_error(error, target) from error
            raise
    finally:
        temporary.unlink(missing_ok=True)  # gone already after os.replace
    return target


def atomic_write_bytes(path: PathLike, data: bytes) -> Path:
    """:func:`atomic_write` of the bytes ``data`` (e.g. a JSON text, encoded). Returns ``path``."""

    def write(stream: BinaryIO) -> None:
        stream.write(data)

    return atomic_write(path, write)


def remove_stale_temporaries(folder: PathLike) -> List[Path]:
    """Delete the temporary files :func:`atomic_write` left in ``folder`` when its process was killed; returns
    them. Only call it while no other process writes into ``folder``."""
    source = Path(folder)
    if not source.is_dir():
        return []
    stale = sorted(p for p in source.iterdir() if _TEMPORARY.match(p.name) and p.is_file())
    for path in stale:
        path.unlink(missing_ok=True)
    return stale
