"""The thesis' timing table (section 5.4) on the timing sphere, 400 x 400, 760 faces.

    python -m benchmarks.thesis_timing [--repeats N] [--json PATH]     (from the repository root)

For each row (shading x light kind x transparency) it prints the warm per-frame time (median
of N renders after warm-up, in this process) next to the thesis' seconds on a SPARCstation
370, then the time from a fresh process to the first image with an empty and with a warm
Numba cache. A transparency row renders the sphere made transparent (linear kt = 0.5:
:func:`crosscheck.timing_variants.transparent_variant`) interleaved with the opaque sphere,
render for render, and gives the overhead as the ratio of the two medians measured in that
same run (claim 4: the thesis' 24/14, 26/16 and 34/19 s are 1.71, 1.63 and 1.79). Results go
to benchmarks/results/thesis_timing.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import scanline
from crosscheck.environment import machine_info
from crosscheck.timing_variants import light_variants, transparent_variant
from scanline.files import write_atomic

ROOT = Path(__file__).resolve().parent.parent

SCENE = ROOT / "scenes" / "thesis" / "timing-sphere.toml"
# (shading, transparency, light kind, thesis seconds)
THESIS_ROWS = [
    ("flat", False, "point", 14.0),
    ("flat", True, "point", 24.0),
    ("gouraud", False, "point", 16.0),
    ("gouraud", True, "point", 26.0),
    ("phong", False, "point", 19.0),
    ("phong", False, "directional", 18.0),
    ("phong", False, "spot", 20.0),
    ("phong", True, "point", 34.0),
]


def with_light(scene, kind: str):
    """The timing scene with its point light as a light of another kind (the thesis' 1P, 1D, 1S;
    the variants and their parameters: :mod:`crosscheck.timing_variants`)."""
    return light_variants(scene)[kind]


def warm_ms(scene, shading: str, repeats: int) -> dict:
    options = scanline.RenderOptions(shading=shading)
    for _ in range(5):
        scanline.render(scene, options)
    times, stages = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        frame = scanline.render(scene, options)
        times.append((time.perf_counter() - start) * 1e3)
        stages.append(frame.timings_ms)
    return {
        "median_ms": statistics.median(times),
        "p10_ms": float(np.percentile(times, 10)),
        "p90_ms": float(np.percentile(times, 90)),
        "stages_median_ms": {k: statistics.median(s[k] for s in stages) for k in stages[0]},
    }


def transparency_ms(scene, shading: str, repeats: int) -> dict:
    """The transparent sphere and the opaque one rendered alternately: both medians and their ratio."""
    options = scanline.RenderOptions(shading=shading)
    glass = transparent_variant(scene)
    for _ in range(5):
        scanline.render(scene, options)
        scanline.render(glass, options)
    times: dict[str, list[float]] = {"opaque": [], "transparent": []}
    for _ in range(repeats):
        for label, variant in (("opaque", scene), ("transparent", glass)):
            start = time.perf_counter()
            scanline.render(variant, options)
            times[label].append((time.perf_counter() - start) * 1e3)
    median = {k: statistics.median(v) for k, v in times.items()}
    return {
        "median_ms": median["transparent"],
        "p10_ms": float(np.percentile(times["transparent"], 10)),
        "p90_ms": float(np.percentile(times["transparent"], 90)),
        "opaque_median_ms": median["opaque"],
        "overhead_ratio": median["transparent"] / median["opaque"],
    }


def row_times(scene, shading: str, transparent: bool, kind: str, repeats: int) -> dict:
    """One row of the table: its timings (and, with transparency, the overhead ratio)."""
    variant = with_light(scene, kind)
    if transparent:
        return transparency_ms(variant, shading, repeats)
    return warm_ms(variant, shading, repeats)


FIRST_IMAGE = """
import time; start = time.perf_counter()
import scanline
frame = scanline.render(scanline.load_scene({scene!r}))
print((time.perf_counter() - start) * 1e3)
"""


def cold_start_ms(cache_dir: str) -> dict:
    """A fresh process to the first 400 x 400 image: in-process ms and whole-process ms."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    start = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", FIRST_IMAGE.format(scene=str(SCENE))], env=env, capture_output=True,
        text=True, check=True, cwd=ROOT,
    )  # fmt: skip
    return {"process_ms": (time.perf_counter() - start) * 1e3, "import_to_image_ms": float(out.stdout.split()[-1])}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=60)
    parser.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "thesis_timing.json")
    args = parser.parse_args(argv)

    scene = scanline.load_scene(SCENE)
    rows = []
    print(f"{'shading':8} {'transp.':7} {'light':12} {'thesis s':>8} {'ours ms':>8} {'p90 ms':>7} {'speed-up':>9}")
    for shading, transparent, kind, thesis_s in THESIS_ROWS:
        row = {"shading": shading, "transparency": transparent, "light": kind, "thesis_s": thesis_s}
        row.update(row_times(scene, shading, transparent, kind, args.repeats))
        row["speedup_vs_thesis"] = thesis_s * 1e3 / row["median_ms"]
        overhead = f"  x{row['overhead_ratio']:.2f} of opaque" if transparent else ""
        print(f"{shading:8} {'yes' if transparent else 'no':7} {kind:12} {thesis_s:8.0f} {row['median_ms']:8.2f} "
              f"{row['p90_ms']:7.2f} {row['speedup_vs_thesis']:8.0f}x{overhead}")  # fmt: skip
        rows.append(row)

    with tempfile.TemporaryDirectory() as cache:
        empty = cold_start_ms(cache)
        warm = cold_start_ms(cache)
    print(f"first image, fresh process: empty JIT cache {empty['process_ms']:.0f} ms "
          f"(import to image {empty['import_to_image_ms']:.0f} ms); warm cache {warm['process_ms']:.0f} ms "
          f"(import to image {warm['import_to_image_ms']:.0f} ms)")  # fmt: skip

    import numba

    result = {
        "scene": str(SCENE.relative_to(ROOT)),
        "width": scene.camera.width_px,
        "height": scene.camera.height_px,
        "faces": scene.face_count,
        "repeats": args.repeats,
        "rows": rows,
        "cold_start": {"empty_cache": empty, "warm_cache": warm},
        "environment": {
            **machine_info(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "threads": numba.config.NUMBA_NUM_THREADS,
            "threading_layer": numba.threading_layer(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        },
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.json, json.dumps(result, indent=2).encode())
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
