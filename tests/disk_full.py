"""A full disk for the tests: while :func:`file_size_limit` is active, a write past ``limit`` bytes of any file fails
with ``OSError(EFBIG)``, as a write to a full disk fails with ``ENOSPC`` (the same path through every writer).

It uses the process's ``RLIMIT_FSIZE`` with ``SIGXFSZ`` ignored (POSIX only; elsewhere the tests skip) and puts both
back on exit.
"""

from __future__ import annotations

import signal
from contextlib import contextmanager
from typing import Iterator

import pytest


@contextmanager
def file_size_limit(limit: int) -> Iterator[None]:
    """Writes past ``limit`` bytes of a file fail with ``OSError(errno.EFBIG)`` inside the block."""
    resource = pytest.importorskip("resource")
    if not hasattr(signal, "SIGXFSZ"):
        pytest.skip("no SIGXFSZ on this platform")
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, handler)
