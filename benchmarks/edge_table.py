"""Where the edge table's time goes: its phases, one by one, on one thread (issue 12's terrain).

    python -m benchmarks.edge_table [--scene PATH] [--width W] [--height H] [--shading S] [--repeats N]

By default the million-face terrain of the peer table (``benchmarks.suites._million_face_scenes``,
written into a temporary folder) at 1920 x 1080, Gouraud: the one peer cell over 1.0 at the
last bench. The scene is rendered once to capture the raster polygons that the pipeline hands
to :func:`scanline.edges.build_edge_table`; then the serial kernels of
:func:`scanline.edges._build` are called one at a time, and the parallel build whole, each
``--repeats`` times, and the fastest of each is printed (ms). The first call of each serial
kernel compiles it (they are not called from Python otherwise), which is not timed.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

import scanline
from scanline import edges, pipeline
from scanline.clip import CHUNK

PHASES = ("count lines", "first places", "allocate", "write edges", "bucket", "sort lines")


def phases(polygons, *, height_px: int, band_height: int) -> dict[str, float]:
    """One pass of :func:`scanline.edges._build`'s phases, each timed (ms)."""
    poly_start, xs, ys, zs, attr = (polygons.poly_start, polygons.x_raster, polygons.y_raster, polygons.z_key,
                                    polygons.attr)  # fmt: skip
    flag = np.zeros(0)
    n_polys = len(poly_start) - 1
    marks = [time.perf_counter()]
    places = np.zeros((1, height_px), np.int64)
    edges._count_lines(0, n_polys, poly_start, ys, height_px, places[0])
    marks.append(time.perf_counter())
    line_first = edges._first_places(places)
    marks.append(time.perf_counter())
    rows, ints = edges._edge_arrays(line_first[height_px], attr.shape[1])
    poly, first, last, start, step, order = edges._edge_fields(rows, ints)
    marks.append(time.perf_counter())
    edges._edge_range(0, n_polys, poly_start, xs, ys, zs, attr, flag, height_px, poly, first, last, start, step,
                      places[0], 0, order)  # fmt: skip
    marks.append(time.perf_counter())
    count, line_edge = edges._bucket(line_first, last, order, height_px, band_height)
    marks.append(time.perf_counter())
    edges._sort_lines(0, height_px, count, line_edge, first, start, step)
    marks.append(time.perf_counter())
    return {name: (b - a) * 1e3 for name, a, b in zip(PHASES, marks[:-1], marks[1:], strict=True)}


def measure(scene_path: Path, *, width: int, height: int, shading: str, repeats: int) -> dict:
    captured = {}

    def capture(polygons, **keywords):
        captured.setdefault("call", (polygons, keywords))
        return build(polygons, **keywords)

    build = pipeline.build_edge_table
    pipeline.build_edge_table = capture
    try:
        scene = scanline.load_scene(scene_path)
        scanline.render(scene, scanline.RenderOptions(width_px=width, height_px=height, shading=shading))
    finally:
        pipeline.build_edge_table = build
    polygons, keywords = captured["call"]
    height_px, band_height = keywords["height_px"], keywords["band_height"]
    best = dict.fromkeys(PHASES, float("inf"))
    for repeat in range(repeats + 1):  # (the first compiles the serial kernels: not counted)
        for name, ms in phases(polygons, height_px=height_px, band_height=band_height).items():
            if repeat:
                best[name] = min(best[name], ms)
    table = edges.build_edge_table(polygons, height_px=height_px, band_height=band_height)
    parallel = []
    for _ in range(repeats):
        start = time.perf_counter()
        edges.build_edge_table(polygons, height_px=height_px, band_height=band_height)
        parallel.append((time.perf_counter() - start) * 1e3)
    return {
        "scene": scene_path.name, "size": f"{width}x{height}", "shading": shading, "polygons": polygons.count,
        "edges": table.count, "bucket_entries": len(table.line_edge), "serial_ms": {k: round(v, 1) for k, v in best.items()},
        "serial_total_ms": round(sum(best.values()), 1), "parallel_build_ms": [round(ms, 1) for ms in parallel],
        "parallel_build": f"build_edge_table on every thread, chunks of {CHUNK} polygons",
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.edge_table", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", type=Path, default=None, help="default: the million-face terrain")
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument("--shading", default="gouraud")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        if args.scene is None:
            from .suites import _million_face_scenes

            args.scene = next(p for p in _million_face_scenes(Path(tmp)) if p.stem == "terrain-1m")
        result = measure(args.scene, width=args.width, height=args.height, shading=args.shading, repeats=args.repeats)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
