"""The process's memory: how much it may hold, and freed heap pages handed back to the system
between units of work."""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import sys

__all__ = ["memory_limit_bytes", "release_free_memory"]


def memory_limit_bytes() -> int | None:
    """The most memory this process can hold, in bytes: the machine's physical memory, or the
    address-space limit (``ulimit -v``, RLIMIT_AS) where that is lower; None where neither is
    known (a system without sysconf)."""
    limits = []
    with contextlib.suppress(AttributeError, ValueError, OSError):
        limits.append(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            limits.append(soft)
    except (ImportError, AttributeError, ValueError, OSError):
        pass
    return min(limits) if limits else None


def release_free_memory() -> None:
    """Hand the heap's free pages back to the system (glibc's malloc_trim; nothing elsewhere).

    glibc keeps the memory of freed arrays that it served from the heap rather than from mmap
    (its mmap threshold rises to the largest array freed, up to 32 MB), and a worker that has
    freed a cell's clusters and tracks went on holding 100-200 MB of them into the next stage
    (a detection on a 13 M-event sequence started at 582 MB after another detector's cells, 400
    MB in a fresh process). Trimming before each stage keeps the worker's memory to what it holds
    (on seq_130: tracking 911 against 949 MB; pixelwise's detection 965 against 983 MB). The pages
    the stage then takes cost it page faults (0.2-0.3 s a detection, about a minute of the full
    board's 79). The data set generator trims before each sequence for the same reason."""
    libc = _libc()
    if libc is not None:
        libc.malloc_trim(0)


@functools.cache
def _libc():
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.malloc_trim  # noqa: B018 - glibc only (musl has none)
    except (OSError, AttributeError):
        return None
    return libc
