"""Timing helpers shared by the peer renderers: repeated runs after warm-up, and the machine.

Every peer separates one-time setup (context, upload, compile) from per-frame work and reports
per-frame figures as the median of repeated runs after warm-up runs, as issue 4 asks.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class FrameTimes:
    """Wall-clock seconds of repeated runs of one frame, after warm-up.

    Attributes
    ----------
    seconds : (repeats,) float64
        One entry per timed run, in run order, seconds.
    warmup : int
        Runs made (and discarded) before the timed ones.
    """

    seconds: np.ndarray
    warmup: int

    @property
    def median(self) -> float:
        return float(np.median(self.seconds))

    @property
    def best(self) -> float:
        return float(np.min(self.seconds))

    @property
    def p90(self) -> float:
        return float(np.percentile(self.seconds, 90))

    def as_dict(self) -> dict:
        """Summary for JSON: median, min, p90 and count, seconds."""
        return {
            "median_s": self.median,
            "min_s": self.best,
            "p90_s": self.p90,
            "repeats": int(len(self.seconds)),
            "warmup": self.warmup,
        }


def print_record(peer: str, run: Callable[[], dict], json_path: str | None, *, unavailable=()) -> int:
    """A peer's command line: ``run()``, print its record as JSON; returns the exit status.

    A bad scene file ends with its one-line message and status 2 (as scanline's CLI); a peer
    that cannot run on this machine (:class:`PeerUnavailable`, or the ``unavailable``
    exception types) with status 3.
    """
    from scanline.errors import InputError

    from . import PeerUnavailable

    try:
        record = run()
    except InputError as error:
        print(str(error), file=sys.stderr)
        return 2
    except (PeerUnavailable, *unavailable) as error:
        print(f"{peer} peer unavailable: {error}", file=sys.stderr)
        return 3
    text = json.dumps(record, indent=2)
    if json_path:
        Path(json_path).write_text(text + "\n", encoding="utf-8")
    print(text)
    return 0


def lap(start: float) -> tuple[float, float]:
    """Seconds since ``start`` (a ``time.perf_counter()`` reading) and the new reading."""
    now = time.perf_counter()
    return now - start, now


def time_repeated(run: Callable[[], object], *, repeats: int, warmup: int) -> FrameTimes:
    """Call ``run`` ``warmup`` times untimed, then ``repeats`` times, each timed on its own.

    ``run`` must block until its work is done (a GPU peer calls ``glFinish`` or reads back).
    """
    if repeats < 1 or warmup < 0:
        raise ValueError(f"expected repeats >= 1 and warmup >= 0, got {repeats}, {warmup}")
    for _ in range(warmup):
        run()
    seconds = np.empty(repeats)
    for k in range(repeats):
        start = time.perf_counter()
        run()
        seconds[k] = time.perf_counter() - start
    return FrameTimes(seconds=seconds, warmup=warmup)


def machine_info() -> dict:
    """What the numbers were measured on: CPU model, core counts, OS, Python and the load."""
    model = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": model,
        "cpu_count": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "platform": platform.platform(),
        "python": platform.python_version(),
        # other work on the machine while measuring (1, 5, 15 minute averages)
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }
