"""The timing studies of the thesis' claims 3, 4 and 6.

:func:`timing_study` (claims 3 and 4): one-thread CPU time of the scanline renderer per shading
model and per light type at the thesis' 400 x 400 (the light variants:
:mod:`crosscheck.timing_variants`), and per shading model the transparent sphere against the
opaque one, timed interleaved in the same run (the overhead as a ratio of the two).
:func:`speed_study` (claim 6): Phong scanline against Mitsuba ray tracing the same mesh, timed
in alternation. Every timing is the best of round-robin passes (:func:`interleaved_best`).
"""

from __future__ import annotations

import math
import time

from scanline.scene import Scene

from . import to_mitsuba as tm
from .evaluate import TECHNIQUES, image_size
from .timing_variants import light_variants, transparent_variant

#: Resolution of the timing study (claim 3), the thesis' own: 400 x 400 pixels.
TIMING_SIDE = 400
TIMING_REPEATS = 15
#: Claim 6: round-robin passes of the paired scanline / Mitsuba timing.
SPEED_ROUNDS = 9
#: Pause before a timing study, so that worker threads of earlier work stop spinning.
SETTLE_S = 0.3

__all__ = ["interleaved_best", "light_variants", "scanline_timer", "speed_study", "timing_study"]


def scanline_timer(
    scene: Scene,
    *,
    technique: str,
    width: int,
    height: int,
    threads: int | None = None,
    cpu: bool = False,
):
    """A callable that renders once and returns its time (ms).

    ``cpu=False``: the renderer's own wall-clock total. ``cpu=True``: the calling thread's CPU
    time around the call (for one-thread renders, which run on the calling thread: the work
    itself, not inflated by time spent descheduled on a shared machine, nor by idle worker
    threads of earlier parallel work spinning in the same process).
    """
    import scanline

    options = scanline.RenderOptions(width_px=width, height_px=height, shading=technique, threads=threads)
    scanline.render(scene, options)  # compile

    def wall() -> float:
        return scanline.render(scene, options).timings_ms["total"]

    def cpu_time() -> float:
        t0 = time.thread_time()
        scanline.render(scene, options)
        return (time.thread_time() - t0) * 1e3

    return cpu_time if cpu else wall


def interleaved_best(timers: dict, *, rounds: int) -> dict:
    """Best time (ms) of each timer over ``rounds`` round-robin passes.

    Round-robin, after a short pause to let the previous work's spinning threads go idle, so
    that load from other processes on a shared machine falls on all timers alike; the best,
    not the mean, because interference only ever adds time.
    """
    time.sleep(SETTLE_S)
    best = {k: math.inf for k in timers}
    for _ in range(rounds):
        for k, timer in timers.items():
            best[k] = min(best[k], timer())
    return best


def timing_study(scenes: dict[str, Scene]) -> dict:
    """Claim 3: scanline times per shading model and per light type, at 400 x 400.

    One thread, as the thesis' renderer had, timed in CPU time: relative times are then about
    the algorithm and robust to other processes holding a core of a small shared machine.
    """
    study: dict = {"side_px": TIMING_SIDE, "repeats": TIMING_REPEATS}
    name = next((n for n in ("thesis/timing-sphere", "technique/sphere-highlight") if n in scenes),
                None)  # fmt: skip
    if name is not None:
        timers = {
            t: scanline_timer(
                scenes[name], technique=t, width=TIMING_SIDE, height=TIMING_SIDE, threads=1, cpu=True
            )  # fmt: skip
            for t in TECHNIQUES
        }
        study["shading"] = {"scene": name, "ms": interleaved_best(timers, rounds=TIMING_REPEATS)}
    if name is not None and (variants := light_variants(scenes[name])):
        timers = {
            kind: scanline_timer(
                variant,
                technique="phong",
                width=TIMING_SIDE,
                height=TIMING_SIDE,
                threads=1,
                cpu=True,
            )
            for kind, variant in variants.items()
        }
        best = interleaved_best(timers, rounds=TIMING_REPEATS)
        study["lights"] = {k: {"scene": f"{name} ({k} light)", "ms": v} for k, v in best.items()}
    if name is not None:
        study["transparency"] = {"scene": name, **transparency_overhead(scenes[name], rounds=TIMING_REPEATS)}
    return study


def transparency_overhead(scene: Scene, *, rounds: int, width: int = TIMING_SIDE, height: int = TIMING_SIDE) -> dict:
    """Claim 4: per technique the opaque and the transparent sphere (:func:`transparent_variant`),
    one thread, CPU time, the best of ``rounds`` interleaved passes over all six renders.

    Returns
    -------
    dict
        ``{technique: {"opaque_ms", "transparent_ms", "ratio"}}``, ``ratio`` transparent over
        opaque (1.6-1.8 in the thesis' table).
    """
    glass = transparent_variant(scene)
    timers = {}
    for t in TECHNIQUES:
        for label, variant in (("opaque", scene), ("transparent", glass)):
            timers[(t, label)] = scanline_timer(variant, technique=t, width=width, height=height, threads=1, cpu=True)
    best = interleaved_best(timers, rounds=rounds)
    return {
        t: {"opaque_ms": best[(t, "opaque")], "transparent_ms": best[(t, "transparent")],
            "ratio": best[(t, "transparent")] / best[(t, "opaque")]}
        for t in TECHNIQUES
    }  # fmt: skip


def speed_study(scenes: dict[str, Scene], *, quick: bool) -> dict:
    """Claim 6: Phong scanline against Mitsuba on the same mesh, timed in alternation.

    Mitsuba's time is its scene load (acceleration structure; best of two) plus its best
    render; the scanline renderer's total includes its own preparation. Both warm.
    """
    out = {}
    for sid, scene in scenes.items():
        if not sid.startswith("thesis/"):
            continue
        width, height = image_size(scene, quick=quick)
        description = tm.scene_dict(scene, reference="same-mesh", shading="phong",
                                    width_px=width, height_px=height)  # fmt: skip
        loads = []
        for _ in range(2):
            t0 = time.perf_counter()
            mi_scene = tm.mi().load_dict(description)
            loads.append((time.perf_counter() - t0) * 1e3)
        tm.render(mi_scene)  # compile

        def mitsuba_render(mi_scene=mi_scene):
            t0 = time.perf_counter()
            tm.render(mi_scene)
            return (time.perf_counter() - t0) * 1e3

        timers = {
            "scanline": scanline_timer(scene, technique="phong", width=width, height=height),
            "mitsuba_render": mitsuba_render,
        }
        best = interleaved_best(timers, rounds=SPEED_ROUNDS)
        out[sid] = {
            "width": width, "height": height, "scanline_ms": best["scanline"],
            "mitsuba_load_ms": min(loads), "mitsuba_render_ms": best["mitsuba_render"],
            "mitsuba_ms": min(loads) + best["mitsuba_render"],
        }  # fmt: skip
    return out
