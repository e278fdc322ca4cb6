"""Process CPU settings: torch threads and glibc's allocator, with their clear errors."""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

import pytest
import torch

from flowdrive_planner.cpu_runtime import DEFAULT_THREADS, configure_process, tune_allocator


def test_configure_process_sets_torch_threads_and_none_leaves_them() -> None:
    before = torch.get_num_threads()
    try:
        configure_process(1, allocator=False)
        assert torch.get_num_threads() == 1
        torch.set_num_threads(2)
        configure_process(None, allocator=False)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
    assert DEFAULT_THREADS == 1


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2"])
def test_configure_process_rejects_bad_thread_counts(threads: object) -> None:
    with pytest.raises(ValueError, match=r"configure_process\.threads"):
        configure_process(threads, allocator=False)  # type: ignore[arg-type]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_tune_allocator_applies_on_linux_and_is_idempotent() -> None:
    assert tune_allocator() is True
    assert tune_allocator() is True
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    if not hasattr(libc, "mallinfo2"):
        pytest.skip("glibc < 2.33 has no mallinfo2")
    libc.mallinfo2.restype = _MallInfo2
    mapped = libc.mallinfo2().hblks  # chunks served by mmap
    values = torch.empty(4_000_000)  # 16 MB: above glibc's default mmap threshold, below the tuned one
    assert libc.mallinfo2().hblks == mapped  # served from the heap, not by fresh pages
    del values


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks")
    ] + [("keepcost", ctypes.c_size_t)]
