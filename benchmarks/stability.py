"""Numerical stability figures (issue 5): drift, degenerate geometry, determinism, output safety.

    python -m benchmarks.stability [--quick] [-o benchmarks/results/stability.json]

Runs the long forms of the measurements in ``tests/stress/`` and writes them as JSON, plus
the same tables in Markdown beside it (``stability.md``). ``make stress`` runs it after the
full stress suite. The crosscheck report reads the JSON; its schema, kept flat on purpose:

``schema``: ``"stability/1"``; ``created``: ISO 8601 UTC; ``environment``: python, numpy,
numba versions and CPU count; ``targets``: ``{"x_px": 1e-3, "relative": 1e-5}`` (issue 5).

``drift``: list, one row per (height, band mode, shading), each::

    {"height": int, "width": int, "shading": "gouraud" | "phong",
     "band_mode": "bands64" | "one-band", "band_height": int,
     "kernel_depth_rel": float,       # max |depth AOV - exact ray-plane depth| / depth
     "kernel_colour_rel": float|null, # Gouraud: max |rgb - exact| / exact (linear)
     "kernel_normal_abs": float|null, # Phong: max |normal AOV - exact unit normal|
     "kernel_coverage_mismatch": int, # pixels whose coverage differs from the exact one
     "min_edge_distance_px": float,   # nearest approach of a pixel centre to an edge
     "f64_x_px": float, "f64_depth_rel": float, "f64_attr_rel": float,  # float64 replica
     "f32_x_px": float, "f32_depth_rel": float, "f32_attr_rel": float,  # float32 replica
     "replica_matches_kernel": bool,  # float64 replica predicts the kernel's coverage
     "within_target": bool}           # the kernel and the float64 replica meet the targets

``long_spans``: list of the same kernel fields for a 16384 x 8 image (one row per shading).

``degenerate``: list, one row per case of ``tests/stress/degenerate.py``::

    {"case": str, "what": str, "why": str, "passed": bool, "error": str|null,
     "finite": bool, "covered_px": int, "max_coverage": int, "max_rgb": float}

``determinism``: list of ``{"scene": str, "comparison": str, "identical": bool}``.

``output_safety``: list of ``{"signal": str, "trigger": str, "fired": bool, "status": int,
"output": "absent" | "complete" | "previous" | "corrupt", "temp_left": bool}``.

``crashes``: count of degenerate cases that raised or produced NaN/inf (must be 0).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import signal
import tempfile
from pathlib import Path

import numba
import numpy as np

import scanline
from tests.stress import degenerate, drift  # run from the repository root: tests/ is importable

ROOT = Path(__file__).resolve().parent.parent

TARGET_X, TARGET_REL = 1e-3, 1e-5
SCENES = ("thesis/spheres.toml", "thesis/cylinder-spots.toml", "technique/open-plane-warn.toml")


def measure_drift(heights, width=16):
    rows = []
    for height in heights:
        for band_mode, band in (("bands64", 64), ("one-band", height)):
            for shading in ("gouraud", "phong"):
                k = drift.kernel_errors(width, height, shading, band)
                frame = k.pop("_frame")
                r = drift.replica_errors(
                    width, height, shading, band, kernel_coverage=frame.aovs["coverage"]
                )
                row = {
                    "height": height,
                    "width": width,
                    "shading": shading,
                    "band_mode": band_mode,
                    "band_height": k["band_height"],
                    "kernel_depth_rel": k["depth_rel"],
                    "kernel_colour_rel": k.get("colour_rel"),
                    "kernel_normal_abs": k.get("normal_abs"),
                    "kernel_coverage_mismatch": k["coverage_mismatch"],
                    "min_edge_distance_px": k["min_edge_distance_px"],
                    "f64_x_px": r["float64"]["x_px"],
                    "f64_depth_rel": r["float64"]["depth_rel"],
                    "f64_attr_rel": r["float64"]["attr_rel"],
                    "f32_x_px": r["float32"]["x_px"],
                    "f32_depth_rel": r["float32"]["depth_rel"],
                    "f32_attr_rel": r["float32"]["attr_rel"],
                    "replica_matches_kernel": r["coverage_matches_kernel"],
                }
                attr = (
                    row["kernel_colour_rel"] if shading == "gouraud" else row["kernel_normal_abs"]
                )
                row["within_target"] = bool(
                    row["kernel_depth_rel"] < TARGET_REL
                    and attr < TARGET_REL
                    and row["kernel_coverage_mismatch"] == 0
                    and row["f64_x_px"] < TARGET_X
                    and row["f64_depth_rel"] < TARGET_REL
                    and row["f64_attr_rel"] < TARGET_REL
                )
                rows.append(row)
                print(
                    f"drift h={height:5d} {band_mode:8s} {shading:7s} "
                    f"depth {row['kernel_depth_rel']:.1e} attr {attr:.1e} "
                    f"f64 x {row['f64_x_px']:.1e} f32 x {row['f32_x_px']:.1e} "
                    f"f32 depth {row['f32_depth_rel']:.1e}",
                    flush=True,
                )
    return rows


def measure_long_spans():
    rows = []
    for shading in ("gouraud", "phong"):
        k = drift.kernel_errors(16384, 8, shading, 64)
        k.pop("_frame")
        rows.append(
            {
                "height": 8,
                "width": 16384,
                "shading": shading,
                "kernel_depth_rel": k["depth_rel"],
                "kernel_colour_rel": k.get("colour_rel"),
                "kernel_normal_abs": k.get("normal_abs"),
                "kernel_coverage_mismatch": k["coverage_mismatch"],
            }
        )
    return rows


def measure_degenerate():
    rows = []
    for case in degenerate.CASES:
        row = {"case": case.name, "what": case.what, "why": case.why, "error": None,
               "passed": False, "finite": False}  # fmt: skip
        try:
            frames = degenerate.render_all(case)  # asserts finiteness on every render
        except AssertionError as error:  # NaN or infinity in an output channel
            row["error"] = f"not finite: {error}"[:300]
        except Exception as error:  # a crash
            row["error"] = f"{type(error).__name__}: {error}"[:300]
        else:
            row["finite"] = True
            try:
                summary = case.check(frames, case)
            except AssertionError as error:  # not the documented result
                row["error"] = f"AssertionError: {error}"[:300]
            else:
                row["passed"] = True
                row.update({k: summary[k] for k in ("covered_px", "max_coverage", "max_rgb")})
        rows.append(row)
        print(f"degenerate {case.name}: {'ok' if row['passed'] else row['error']}", flush=True)
    return rows


def measure_determinism(size=(240, 180)):
    from tests.stress.test_determinism import _edge_frame, _identical

    rows = []

    def add(scene, comparison, identical):
        rows.append({"scene": scene, "comparison": comparison, "identical": bool(identical)})

    for path in SCENES:
        scene = scanline.load_scene(ROOT / "scenes" / path)

        def render(scene=scene, **kw):
            options = scanline.RenderOptions(
                width_px=size[0], height_px=size[1], aovs=degenerate.AOVS, **kw
            )
            return scanline.render(scene, options)

        ref = render(threads=2, band_height=64)
        add(
            path,
            "two runs, 2 threads, bands of 64",
            _identical(ref, render(threads=2, band_height=64)),
        )
        add(path, "1 vs 2 threads, bands of 64", _identical(ref, render(threads=1, band_height=64)))
        for band in (1, 7, size[1]):
            same = _identical(ref, render(threads=2, band_height=band))
            add(path, f"bands of 64 vs {band}", same)
        add(path, "1 vs 2 threads, default bands", _identical(render(threads=1), render(threads=2)))

    case = degenerate.BY_NAME["coplanar overlapping faces"]
    a, b = (case.render(shading="flat", band_height=band) for band in (4, 40))
    add("coplanar overlapping faces", "bands of 4 vs 40", _identical(a, b))
    edge = "edge of slope 1/3 through pixel centres"
    four, eight = _edge_frame(threads=1, band_height=4), _edge_frame(threads=1, band_height=8)
    add(edge, "bands of 4 vs 8", _identical(four, eight))
    add(
        edge, "1 vs 2 threads, bands of 8", _identical(eight, _edge_frame(threads=2, band_height=8))
    )
    add(
        edge,
        "1 vs 2 threads, default bands",
        _identical(_edge_frame(threads=1), _edge_frame(threads=2)),
    )
    for row in rows:
        print(f"determinism {row['scene']}: {row['comparison']}: {row['identical']}", flush=True)
    return rows


def measure_output_safety():
    from tests.stress import test_output_safety as safety

    rows = []
    for sig in (signal.SIGKILL, signal.SIGINT):
        for trigger in ("cpu:0.3", "cpu:1.0", "writing", "previous"):
            folder = Path(tempfile.mkdtemp(prefix="stability-"))
            output = folder / "frame.exr"
            before = None
            if trigger == "previous":
                frame = scanline.render(
                    scanline.load_scene(safety.SCENE),
                    scanline.RenderOptions(width_px=safety.WIDTH, height_px=safety.HEIGHT,
                                           aovs=tuple(safety.AOV.split(","))),
                )  # fmt: skip
                scanline.write_image(output, frame)
                before = output.read_bytes()
            status, fired, _ = safety._run_and_kill(output, sig, "writing" if before else trigger)
            if not output.exists():
                state = "absent"
            elif before is not None and output.read_bytes() == before:
                state = "previous"
            else:
                try:
                    safety._assert_complete(output)
                    state = "complete"
                except Exception:
                    state = "corrupt"
            rows.append(
                {
                    "signal": sig.name,
                    "trigger": trigger,
                    "fired": fired,
                    "status": status,
                    "output": state,
                    "temp_left": bool(safety._temp_files(output)),
                }
            )
            print(f"output safety {rows[-1]}", flush=True)
            shutil.rmtree(folder, ignore_errors=True)
    return rows


def _fmt(value):
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.1e}"
    return str(value)


def markdown(data) -> str:
    lines = [
        "# Stability figures",
        "",
        f"Generated {data['created']} by `python -m benchmarks.stability`.",
        "",
    ]
    lines += [
        "## Incremental drift (max error against exact values; targets: x < 1e-3 px, "
        "depth and colour < 1e-5 relative)",
        "",
        "| height | bands | shading | kernel depth (rel) | kernel colour (rel) / normal (abs) "
        "| coverage mismatches | f64 x (px) | f64 depth (rel) | f32 x (px) | f32 depth (rel) "
        "| f32 attr (rel) | in target |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in data["drift"]:
        attr = r["kernel_colour_rel"] if r["shading"] == "gouraud" else r["kernel_normal_abs"]
        lines.append(
            f"| {r['height']} | {r['band_mode']} | {r['shading']} | {_fmt(r['kernel_depth_rel'])} "
            f"| {_fmt(attr)} | {r['kernel_coverage_mismatch']} | {_fmt(r['f64_x_px'])} "
            f"| {_fmt(r['f64_depth_rel'])} | {_fmt(r['f32_x_px'])} | {_fmt(r['f32_depth_rel'])} "
            f"| {_fmt(r['f32_attr_rel'])} | {'yes' if r['within_target'] else 'NO'} |"
        )
    lines += ["", "Long spans (16384 x 8):", ""]
    for r in data["long_spans"]:
        attr = r["kernel_colour_rel"] if r["shading"] == "gouraud" else r["kernel_normal_abs"]
        lines.append(
            f"- {r['shading']}: depth {_fmt(r['kernel_depth_rel'])}, colour/normal {_fmt(attr)}, "
            f"coverage mismatches {r['kernel_coverage_mismatch']}"
        )
    lines += ["", "## Degenerate geometry", "", "| case | result | what happens | covered px |",
              "|---|---|---|---|"]  # fmt: skip
    for r in data["degenerate"]:
        result = "ok" if r["passed"] else f"FAILED: {r['error']}"
        lines.append(f"| {r['case']} | {result} | {r['what']} | {r.get('covered_px', '-')} |")
    lines += ["", f"Crashes (exceptions or NaN/inf): {data['crashes']}", ""]
    lines += ["## Determinism", "", "| scene | comparison | bit-identical |", "|---|---|---|"]
    for r in data["determinism"]:
        lines.append(f"| {r['scene']} | {r['comparison']} | {'yes' if r['identical'] else 'no'} |")
    if data.get("output_safety"):
        lines += ["", "## Output safety", "",
                  "| signal | trigger | fired | status | output path | temp file left |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for r in data["output_safety"]:
            lines.append(
                f"| {r['signal']} | {r['trigger']} | {r['fired']} | {r['status']} | {r['output']} "
                f"| {r['temp_left']} |"
            )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.stability", description=__doc__.splitlines()[0])
    parser.add_argument(
        "-o", "--output", type=Path, default=ROOT / "benchmarks" / "results" / "stability.json"
    )
    parser.add_argument(
        "--quick", action="store_true", help="heights 256 and 16384 only, no kill runs"
    )
    args = parser.parse_args(argv)
    heights = (256, 16384) if args.quick else (64, 256, 1024, 4096, 16384)
    data = {
        "schema": "stability/1",
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "cpus": os.cpu_count(),
            "numba_threads": numba.config.NUMBA_NUM_THREADS,
        },
        "targets": {"x_px": TARGET_X, "relative": TARGET_REL},
        "drift": measure_drift(heights),
        "long_spans": measure_long_spans(),
        "degenerate": measure_degenerate(),
        "determinism": measure_determinism(),
        "output_safety": [] if args.quick else measure_output_safety(),
    }
    data["crashes"] = sum(1 for r in data["degenerate"] if not r["finite"])
    args.output.parent.mkdir(parents=True, exist_ok=True)
    temp = args.output.with_suffix(".json.tmp")
    temp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(temp, args.output)
    md = args.output.with_suffix(".md")
    md.write_text(markdown(data))
    print(f"wrote {args.output} and {md}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
