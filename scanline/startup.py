"""What a fresh process spends before it renders: imports, and loading the compiled kernels.

The kernels are Numba functions compiled with ``cache=True``: the first process after an
install (or after a kernel module changed) compiles them, about 40 s on this project's
2-core machine, and every later process loads them from the cache, about 0.1 s for a render's
eight (``scanline.kernel_cache``: without the compiler's full refresh). Both happen
inside the first call of each kernel, so a render's stage timings count them; the
``scanline render`` command takes them out and prints them apart (README, "Rendering a scene"):

- :func:`kernel_cache_empty` tells, before anything is compiled, whether it is about to be
  (the index files Numba writes beside each kernel are missing or older than the source);
- :func:`kernel_time` measures the time spent loading or compiling kernels inside a block
  (the time Numba holds its compiler lock, from Numba's event API);
- :func:`process_age_ms` is the time since the process started (imports included).
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Iterator

__all__ = ["FIRST_COMPILE_S", "kernel_cache_empty", "kernel_time", "process_age_ms"]

FIRST_COMPILE_S = 40  # compiling every kernel into an empty cache, 2 cores (benchmarks' "cold" suite: 41 s)
SAMPLE_KERNELS = 24  # kernels whose cache index kernel_cache_empty reads


def process_age_ms() -> float | None:
    """Milliseconds since this process started (Linux ``/proc``; None elsewhere)."""
    try:
        with open("/proc/self/stat") as stat, open("/proc/uptime") as uptime:
            start_ticks = int(stat.read().rsplit(")", 1)[1].split()[19])
            uptime_s = float(uptime.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None
    return max(0.0, (uptime_s - start_ticks / os.sysconf("SC_CLK_TCK")) * 1e3)


def scanline_kernels() -> list:
    """The cached Numba dispatchers of the scanline modules imported so far."""
    from numba.core.dispatcher import Dispatcher

    found = []
    for name, module in list(sys.modules.items()):
        if name == "scanline" or name.startswith("scanline."):
            for value in list(vars(module).values()):
                if isinstance(value, Dispatcher) and getattr(value, "_cache", None) is not None:
                    found.append(value)
    return found


def kernel_cache_empty() -> bool:
    """Whether the kernels are about to be compiled rather than loaded from Numba's cache.

    True when most of the kernels of the imported pipeline modules have no valid entry in
    their cache index (``*.nbi``, where Numba puts it: ``__pycache__`` beside the module, or
    under ``NUMBA_CACHE_DIR``), by Numba's own test (the source stamp recorded in the index;
    comparing file times instead disagreed with it once sources had been rewritten by git, and
    printed the notice on every warm run).
    Cheap: one small index file read for each of at most :data:`SAMPLE_KERNELS` kernels, evenly
    spread over them (a cache is filled and emptied whole: by the warm-up, by a change to any
    kernel module; reading all hundred indexes was 15 ms of every start). False when it cannot
    tell.
    """
    from . import pipeline  # noqa: F401  (imports every stage module and its kernels)

    try:
        kernels = sorted({id(k): k for k in scanline_kernels()}.values(), key=lambda k: k.py_func.__qualname__)
        kernels = kernels[:: max(1, -(-len(kernels) // SAMPLE_KERNELS))]
        # Numba's IndexDataCacheFile: an empty index when it is missing or stale
        missing = sum(not kernel._cache._cache_file._load_index() for kernel in kernels)
        return len(kernels) > 0 and 2 * missing > len(kernels)
    except (AttributeError, OSError, ImportError):  # a Numba without these internals
        return False


@contextlib.contextmanager
def kernel_time() -> Iterator[list[float]]:
    """Measure the milliseconds spent loading (or compiling) kernels inside the block.

    Yields a one-element list that holds the figure once the block ends (0.0 when every
    kernel the block called was already loaded).
    """
    from numba.core import event

    spent = [0.0]

    def add(seconds: float) -> None:
        spent[0] += seconds * 1e3

    with event.install_timer("numba:compiler_lock", add):
        yield spent


def now_ms() -> float:
    return time.perf_counter() * 1e3
