"""The million-face sphere (issue 12): a frame loop, and plain render calls of an unchanged scene.

    python -m benchmarks.big_mesh

The timing sphere with ``slices = 1000, stacks = 500`` (500k quads, 10^6 faces' worth of
vertices as llvmpipe's triangles), 400 x 400, all threads. ``frame_ms``: the best of 5 frames
with the prepared geometry and the output reused; ``plain_first_ms`` / ``plain_again_ms``: two
``scanline.render(scene, options)`` calls, the second of which reuses the prepared scene
(:func:`scanline.prepare.prepared_for`). To compare with another commit, run the same command in
a checkout of it (``git worktree add``) alternately with this one: the machine is noisy.
"""

from __future__ import annotations

import json
import time

import scanline
from scanline.prepare import prepare_scene
from scanline.scene import parse_scene

from .suites import TIMING_SPHERE


def measure() -> dict:
    text = TIMING_SPHERE.read_text().replace("slices = 38", "slices = 1000").replace("stacks = 20", "stacks = 500")
    scene = parse_scene(text, source=TIMING_SPHERE)
    out = {}
    for shading in ("gouraud", "phong"):
        options = scanline.RenderOptions(shading=shading, width_px=400, height_px=400)
        prepared = prepare_scene(scene, shading=shading)
        frame = scanline.render(scene, options, prepared=prepared)
        best = float("inf")
        for _ in range(5):
            start = time.perf_counter()
            frame = scanline.render(scene, options, prepared=prepared, out=frame)
            best = min(best, (time.perf_counter() - start) * 1e3)
        plain = []
        for _ in range(2):
            start = time.perf_counter()
            scanline.render(scene, options)
            plain.append((time.perf_counter() - start) * 1e3)
        out[shading] = {"frame_ms": round(best, 1), "plain_first_ms": round(plain[0]), "plain_again_ms": round(plain[1]),
                        "stages_ms": {k: round(v, 1) for k, v in frame.timings_ms.items()}}  # fmt: skip
    return out


if __name__ == "__main__":
    print(json.dumps(measure(), indent=1))
