"""The process allocator: keep a frame's large buffers for the next frame instead of handing
them back to the operating system.

Every frame allocates its per-face arrays anew (the clip stage's vertex rows, the edge table,
the corner attributes): on a million faces some 600 MB. glibc's ``malloc`` serves any block
above its mmap threshold (at most 32 MB by default) with a fresh ``mmap`` and returns it with
``munmap`` when freed, so the next frame faults every one of those pages in again, zeroed by
the kernel: on this project's 2-core machine that was 27-39% of a million-face frame
(terrain-1m at 1920 x 1080, Phong: 474-502 ms a frame, 305-348 ms with the blocks kept;
``benchmarks/results/latest.md`` has the peer table with it).

:func:`keep_freed_buffers` raises the mmap threshold to :data:`MMAP_THRESHOLD_BYTES` and the
trim threshold to :data:`TRIM_THRESHOLD_BYTES` (``mallopt``), so blocks up to that size come
from the heap and a freed one is reused by the next frame's allocation of the same size. It is
the memory a frame loop keeps anyway with its frame buffers; the cost is that a process's
resident size stays at its largest frame's until it exits. It changes no pixel.

It runs once, when the render pipeline is imported. ``SCANLINE_KEEP_FREED_MEMORY=0`` in the
environment leaves the allocator as it was; so does a C library other than glibc (it is
looked up, not assumed).
"""

from __future__ import annotations

import ctypes
import os

__all__ = ["MMAP_THRESHOLD_BYTES", "TRIM_THRESHOLD_BYTES", "keep_freed_buffers"]

# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3

MMAP_THRESHOLD_BYTES = 1 << 30  # blocks above this still get their own mapping
TRIM_THRESHOLD_BYTES = (1 << 31) - 1  # free memory kept at the heap's top (mallopt takes an int)

_done: bool | None = None


def keep_freed_buffers() -> bool:
    """Set glibc's thresholds once per process; True when they are set (see module docstring)."""
    global _done
    if _done is not None:
        return _done
    _done = False
    if os.environ.get("SCANLINE_KEEP_FREED_MEMORY", "1").strip() == "0":
        return _done
    try:
        libc = ctypes.CDLL(None)  # the process's own symbols (find_library would run ldconfig: start-up time)
        mallopt = libc.mallopt
        gnu_libc = libc.gnu_get_libc_version  # glibc's own: another C library's mallopt differs
    except (OSError, AttributeError):
        return _done
    del gnu_libc
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    _done = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    )
    return _done
