"""The plain CSV of training losses (one row per optimizer step, written by rank 0, flushed every row).

Columns: ``step, epoch, loss, lr, grad_norm, samples, elapsed_s``. ``loss`` is the mean over the step's
micro-batches and all ranks; ``lr`` the rate the step used; ``grad_norm`` the global gradient L2 norm before
clipping; ``samples`` the samples seen by all ranks so far; ``elapsed_s`` the wall time of this process so far.
When a run starts, :meth:`LossLog.rewind` drops the rows beyond its starting step (the checkpoint it resumes from, or
all of them at step 0) and a torn last line of a killed run, so no step is logged twice.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import BinaryIO, Dict, List, Mapping, Union

from flowdrive_planner.atomic_files import atomic_write

__all__ = ["COLUMNS", "LossLog", "read_loss_log"]

PathLike = Union[str, "os.PathLike[str]"]
COLUMNS = ("step", "epoch", "loss", "lr", "grad_norm", "samples", "elapsed_s")


def read_loss_log(path: PathLike) -> List[Dict[str, float]]:
    """The complete rows of a loss CSV (rows with a missing or unparsable value are skipped)."""
    source = Path(path)
    if not source.is_file():
        return []
    rows: List[Dict[str, float]] = []
    with open(source, newline="") as stream:
        for row in csv.DictReader(stream):
            try:
                rows.append({name: float(row[name]) for name in COLUMNS})
            except (KeyError, TypeError, ValueError):
                continue
    return rows


def _format(value: float) -> str:
    return str(int(value)) if float(value).is_integer() and abs(value) < 2**53 else repr(float(value))


class LossLog:
    """Appends rows to ``path`` when ``enabled`` (rank 0); a no-op otherwise."""

    def __init__(self, path: PathLike, enabled: bool = True) -> None:
        self.path = Path(path)
        self.enabled = bool(enabled)

    def rewind(self, step: int) -> None:
        """Keep only the complete rows with ``step <= step`` (atomic rewrite; no rewrite when nothing changes)."""
        if not self.enabled or not self.path.is_file():
            return
        rows = [row for row in read_loss_log(self.path) if row["step"] <= step]
        lines = [",".join(COLUMNS)] + [",".join(_format(row[name]) for name in COLUMNS) for row in rows]
        data = "".join(line + "\n" for line in lines).encode()
        if self.path.read_bytes() == data:
            return

        def write(stream: BinaryIO) -> None:
            stream.write(data)

        atomic_write(self.path, write)

    def append(self, row: Mapping[str, float]) -> None:
        """Write one row (header first if the file is new)."""
        if not self.enabled:
            return
        missing = [name for name in COLUMNS if name not in row]
        if missing:
            raise ValueError(f"LossLog.append: missing columns {missing}")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            new = not self.path.is_file() or self.path.stat().st_size == 0
            with open(self.path, "a", newline="") as stream:
                if new:
                    stream.write(",".join(COLUMNS) + "\n")
                stream.write(",".join(_format(row[name]) for name in COLUMNS) + "\n")
                stream.flush()
        except OSError as error:  # a full disk: name the file (a torn line is dropped by the next rewind)
            if error.errno is None or error.filename is not None:
                raise
            raise OSError(error.errno, error.strerror, str(self.path)) from error
