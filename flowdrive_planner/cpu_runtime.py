"""Process-wide CPU settings for planning and evaluation: torch's intra-op threads and glibc's allocator.

Two settings decide how fast the network runs on a CPU, and neither belongs to the network:

- **Threads.** torch starts one intra-op thread per core in every process. A pool of N workers then runs N x cores
  spinning threads on the machine's cores, which slowed a loaded 2-core machine more than tenfold. Closed-loop
  numbers also depend (at the 1e-8 level) on the thread count, because a matmul sums in a different order. One
  thread per process (:data:`DEFAULT_THREADS`) is both the fastest per CPU second and the same on every machine.
- **Allocator.** glibc serves every allocation above its mmap threshold (128 KiB, growing on its own up to 32 MiB)
  with fresh pages and gives them back on free, so each activation of a K = 30 batch is page-faulted in again at
  every layer. :func:`tune_allocator` keeps freed memory in the heap instead (threshold 256 MiB, trim 512 MiB,
  top pad 64 MiB): the same arithmetic, 10-25 % less planning time (``benchmarks/network.py``).

:func:`configure_process` applies both; it changes the whole process, so callers apply it once, where they own the
process (a simulation worker, the ``flowdrive`` command, the devkit planner's ``initialize``). Nothing here runs at
import.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import sys
from typing import Optional

__all__ = ["DEFAULT_THREADS", "configure_process", "tune_allocator"]

LOGGER = logging.getLogger(__name__)

DEFAULT_THREADS = 1  # torch intra-op threads per planning / evaluation process

_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3  # glibc mallopt parameters (malloc.h)
_ALLOCATOR_SETTINGS = ((_M_MMAP_THRESHOLD, 256 << 20), (_M_TRIM_THRESHOLD, 512 << 20), (_M_TOP_PAD, 64 << 20))
_tuned = False


def tune_allocator() -> bool:
    """Keep freed memory in glibc's heap (see the module docstring); True if applied (now or before).

    A no-op returning False where the C library is not glibc (macOS, Windows, musl).
    """
    global _tuned
    if _tuned:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        LOGGER.debug("tune_allocator: no glibc mallopt here; allocator left as it is")
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    _tuned = all(mallopt(parameter, value) == 1 for parameter, value in _ALLOCATOR_SETTINGS)
    return _tuned


def configure_process(threads: Optional[int] = DEFAULT_THREADS, allocator: bool = True) -> None:
    """Set torch's intra-op ``threads`` (None: leave torch's setting) and, with ``allocator``, tune glibc's
    allocator for this process.

    Raises:
        ValueError: ``threads`` is not None or an integer >= 1.
    """
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"configure_process.threads: expected None or an int >= 1, got {threads!r}")
        import torch

        torch.set_num_threads(int(threads))
    if allocator:
        tune_allocator()
