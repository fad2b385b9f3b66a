"""Helpers shared by the peer renderers: repeated runs after warm-up, and the command line.

Every peer separates one-time setup (context, upload, compile) from per-frame work and reports
per-frame figures as the median of repeated runs after warm-up runs, as issue 4 asks. The
machine the figures were measured on is :func:`crosscheck.environment.machine_info`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanline.prepare import SHADING_CODES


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


def peer_parser(module: str, description: str, *, repeats: int, warmup: int) -> argparse.ArgumentParser:
    """The command line every peer starts from: ``scene``, ``--width``, ``--height``,
    ``--shading``, ``--repeats``, ``--warmup`` and ``--json``; each peer adds its own options.

    Every option's ``dest`` is the name of a keyword argument of the peer's ``measure`` (the
    scene file is ``scene_path``), so :func:`run_command_line` passes them on unchanged.

    Parameters
    ----------
    module : str
        The peer's module in :mod:`benchmarks.peers` (``"llvmpipe"``): the program's name.
    repeats, warmup : int
        The defaults of ``--repeats`` (timed frames) and ``--warmup`` (untimed ones first).
    """
    parser = argparse.ArgumentParser(prog=f"python -m benchmarks.peers.{module}", description=description)
    parser.add_argument("scene_path", metavar="scene")
    parser.add_argument("--width", type=int)
    parser.add_argument("--height", type=int)
    parser.add_argument("--shading", choices=tuple(SHADING_CODES))
    parser.add_argument("--repeats", type=int, default=repeats)
    parser.add_argument("--warmup", type=int, default=warmup)
    parser.add_argument("--json", help="also write the record to this file")
    return parser


def run_command_line(
    peer: str,
    parser: argparse.ArgumentParser,
    measure: Callable[..., dict],
    argv: list[str] | None = None,
    *,
    unavailable: tuple[type[BaseException], ...] = (),
) -> int:
    """A peer's command line: parse ``argv``, call ``measure(**options)``, print its record as
    JSON (and write it to ``--json``); returns the exit status.

    A bad scene file ends with its one-line message and status 2 (as scanline's CLI); a peer
    that cannot run on this machine (:class:`PeerUnavailable`, or the ``unavailable``
    exception types) with status 3.
    """
    from scanline.errors import InputError

    from . import PeerUnavailable

    options = vars(parser.parse_args(argv))
    json_path = options.pop("json")
    try:
        record = measure(**options)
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
