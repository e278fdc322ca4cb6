"""A DataLoader worker's error as one line: the worker's own message instead of torch's wrapped traceback."""

from __future__ import annotations

from typing import Optional

__all__ = ["worker_error"]


def worker_error(error: Exception) -> Optional[Exception]:
    """A DataLoader worker's error (``Caught ValueError in DataLoader worker process 0.`` + the worker's traceback) as
    the same type with the worker's own one-line message; None when ``error`` is not one or cannot be rebuilt."""
    head, _, rest = str(error).partition("\n")
    lines = [line for line in rest.splitlines() if line.strip()]
    if not (head.startswith("Caught ") and " in DataLoader worker " in head and lines):
        return None
    prefix = f"{type(error).__name__}: "
    last = lines[-1]
    message = last[last.index(prefix) + len(prefix) :] if prefix in last else last
    try:
        return type(error)(f"{message} ({head.split(' ', 2)[2].rstrip('.')})")
    except Exception:  # an exception type that needs other arguments
        return None
