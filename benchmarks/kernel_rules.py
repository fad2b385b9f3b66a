"""The guard of the Numba rules (docs/design.md): the scan kernel's cost per technique, pinned.

    python -m benchmarks.kernel_rules [--quick] [--asm]

An innocent-looking edit of a per-pixel loop (an array taken out of a record inside it, an
array handed to a helper, an early exit in the wrong place) has cost this project 5-13x on
one technique while leaving the others alone. Such a slip does not change a pixel, so no
test sees it; it does change the *ratio* of the scan stage's time between techniques on the
same frame, which machine speed and load mostly cancel out of. This benchmark renders the
thesis' timing sphere (400 x 400, frame loop: prepared geometry and buffers reused) with flat,
Gouraud and Phong shading interleaved, takes the median scan-stage time of each
(``frame.timings_ms["scan"]``) and checks the ratios against the pinned ranges below, measured
on this project's machine when the kernels took their records (see the closing note of the
records issue). Exit status 1 when a ratio leaves its range; ``make bench`` records the
figures in benchmarks/results/latest.json.

It also checks that the Phong model's run kernel (``illumination.illuminate_run``, docs/design.md
"The Phong pixels by runs") still vectorises: compiled afresh, its packed double-precision
instructions are counted by register width; none is a break (exit 1), as a slip of the rules
makes the loops scalar without changing a pixel. ``--asm`` prints them alone, and the square
roots of the whole opaque scan kernel compiled afresh (a minute: packed ones in the run
lane's geometry and point-light loops, scalar ones in the per-pixel path).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from collections import Counter

import numba as nb
import numpy as np

import scanline
from benchmarks.suites import TIMING_SPHERE
from scanline import illumination as il
from scanline.prepare import prepare_scene

TECHNIQUES = ("flat", "gouraud", "phong")
SIZE_PX = 400
# ratio of median scan-stage times -> (lowest, highest) accepted. Measured on the project's
# 2-core machine when the kernels took their records: Gouraud/flat 0.96, Phong/Gouraud 2.95
# (flat 1.12, Gouraud 1.08, Phong 3.17 ms). Each range leaves about 2x either way for noise
# and honest change; a broken pixel loop has cost 5x or more.
PINNED = {
    "gouraud/flat": (0.5, 2.0),
    # Phong / Gouraud 2.95 then; 1.9-2.0 since the Phong pixels go by vectorised runs (the
    # range's low end moved from 1.5 to 1.0 with it)
    "phong/gouraud": (1.0, 6.0),
}


def packed_instructions() -> dict[str, int]:
    """The packed double-precision instructions (``...pd`` on ``xmm``, ``ymm`` or ``zmm`` registers)
    of :func:`scanline.illumination.illuminate_run`, compiled afresh (the assembly of a cached
    kernel is not kept), by register, and its packed square roots (``sqrtpd``: the distance to
    a point light, found only when that loop is vectorised; the scalar loop has ``sqrtsd``)."""
    kernel = nb.njit(error_model="numpy")(il.illuminate_run.py_func)
    rows = np.zeros((1, il.LIGHT_COLUMNS))
    rows[0, il.L_KIND] = il.POINT
    materials = np.zeros((1, il.MATERIAL_COLUMNS))
    materials[0, il.M_N] = 25.0
    kernel(np.zeros(il.RUN_SCRATCH), 8, 0, rows, materials, np.ones(3), np.array([0, 1]), np.array([0]), True)
    asm = kernel.inspect_asm(kernel.signatures[0])
    width = Counter(re.findall(r"\bv?\w+pd\s[^\n]*%([xyz])mm", asm))
    return {**{f"{register}mm": width[register] for register in "xyz"}, "sqrtpd": len(re.findall(r"\bv?sqrtpd\b", asm))}


SCAN_ASM_PROBE = """
import re, scanline
from scanline import scan
scene = scanline.load_scene({scene!r})
scanline.render(scene, scanline.RenderOptions(width_px=64, height_px=64, shading="phong", threads=1))
asm = scan.scan_bands_serial.inspect_asm(scan.scan_bands_serial.signatures[0])
print(len(re.findall(r"\\bvsqrtpd\\b", asm)), len(re.findall(r"\\bvsqrtsd\\b", asm)))
"""


def scan_kernel_square_roots() -> dict[str, int]:
    """The packed and scalar square roots (``vsqrtpd``, ``vsqrtsd``) of the opaque scan kernel
    as it renders the timing sphere with Phong shading on one thread, compiled afresh in a
    process of its own with an empty cache (a minute: the kernel and everything it calls)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        probe = SCAN_ASM_PROBE.format(scene=str(TIMING_SPHERE))
        done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, env=env)
    packed, scalar = (int(x) for x in done.stdout.split()[-2:])
    return {"vsqrtpd": packed, "vsqrtsd": scalar}


def scan_times_ms(*, rounds: int) -> dict[str, float]:
    """Median scan-stage time of each technique, interleaved over ``rounds`` frames each."""
    scene = scanline.load_scene(TIMING_SPHERE)
    loops = {}
    for technique in TECHNIQUES:
        options = scanline.RenderOptions(width_px=SIZE_PX, height_px=SIZE_PX, shading=technique)
        prepared = prepare_scene(scene, shading=technique)
        frame = scanline.render(scene, options, prepared=prepared)
        loops[technique] = (options, prepared, [frame])
    for _ in range(3):  # warm: compiled kernels loaded, buffers touched
        for options, prepared, frame in loops.values():
            frame[0] = scanline.render(scene, options, prepared=prepared, out=frame[0])
    times = {technique: [] for technique in TECHNIQUES}
    for _ in range(rounds):
        for technique, (options, prepared, frame) in loops.items():
            frame[0] = scanline.render(scene, options, prepared=prepared, out=frame[0])
            times[technique].append(frame[0].timings_ms["scan"])
    return {technique: statistics.median(values) for technique, values in times.items()}


def kernel_ratios(*, quick: bool) -> dict:
    """The scan times, their ratios, and whether each lies in its pinned range."""
    scan_ms = scan_times_ms(rounds=30 if quick else 120)
    ratios = {
        "gouraud/flat": scan_ms["gouraud"] / scan_ms["flat"],
        "phong/gouraud": scan_ms["phong"] / scan_ms["gouraud"],
    }
    checks = {
        name: {"ratio": value, "range": list(PINNED[name]), "ok": PINNED[name][0] <= value <= PINNED[name][1]}
        for name, value in ratios.items()
    }
    packed = packed_instructions()
    vectorised = {"packed": packed, "ok": packed["sqrtpd"] > 0}
    return {"scene": "timing sphere", "size_px": SIZE_PX, "scan_ms": scan_ms, "ratios": checks,
            "vectorised": vectorised}  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.kernel_rules", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rounds")
    parser.add_argument("--asm", action="store_true", help="only count the run kernel's packed instructions")
    args = parser.parse_args(argv)
    if args.asm:
        print(f"illuminate_run: packed double-precision instructions {packed_instructions()}")
        print(f"the opaque scan kernel (timing sphere, Phong, one thread): square roots {scan_kernel_square_roots()}")
        return 0
    result = kernel_ratios(quick=args.quick)
    for technique, ms in result["scan_ms"].items():
        print(f"scan {technique:8s} {ms:7.3f} ms (median, {SIZE_PX} x {SIZE_PX})")
    broken = []
    for name, check in result["ratios"].items():
        lo, hi = check["range"]
        verdict = "ok" if check["ok"] else "OUT OF RANGE"
        print(f"{name:14s} {check['ratio']:6.2f}  (pinned {lo:g}..{hi:g}) {verdict}")
        if not check["ok"]:
            broken.append(name)
    check = result["vectorised"]
    print(f"illuminate_run packed {check['packed']} {'ok' if check['ok'] else 'NOT VECTORISED'}")
    if not check["ok"]:
        broken.append("illuminate_run vectorised")
    if broken:
        print(f"kernel rules: {', '.join(broken)} out of range: a per-pixel loop got slower (docs/design.md)")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
