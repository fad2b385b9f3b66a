"""Where an edge pixel's surfaces are shaded: centre, centroid or per sample (issue 10).

Each scene rendered with m x n antialiasing in the three ``antialias_shading`` modes, scored
on its edge pixels against the same renderer at 16 x 16 samples per pixel (a render 16 times
larger, box-filtered down): the reference differs from the antialiased image only by the
antialiasing technique. Edge pixels: where that reference differs from the one-sample image
by more than 1e-3 (linear). LDR PSNR (sRGB-encoded, clipped), dB, higher is better.

    python -m benchmarks.aa_shading
"""

from __future__ import annotations

import numpy as np

import scanline
from crosscheck import metrics

from .suites import ROOT

SCENES = ("thesis/spheres", "thesis/cylinder-spots", "technique/cube-point")
SETTINGS = ((2, 2), (4, 4), (8, 8), (4, 2))
MODES = ("centre", "centroid", "per-sample")
REFERENCE_SIDE = 16
SIZE = (120, 90)


def measure() -> list[dict]:
    rows = []
    for name in SCENES:
        scene = scanline.load_scene(ROOT / "scenes" / f"{name}.toml")
        width, height = SIZE if scene.camera.width_px != scene.camera.height_px else (SIZE[0], SIZE[0])
        k = REFERENCE_SIDE
        big = scanline.render(scene, scanline.RenderOptions(width_px=width * k, height_px=height * k)).rgb
        reference = big.reshape(height, k, width, k, 3).mean(axis=(1, 3))
        one = scanline.render(scene, scanline.RenderOptions(width_px=width, height_px=height)).rgb
        edge = np.abs(reference - one).max(axis=2) > 1e-3
        row = {"scene": name, "edge_pixels": int(edge.sum()), "1x1": metrics.masked_psnr(one, reference, edge)[0]}
        for m, n in SETTINGS:
            for mode in MODES:
                options = scanline.RenderOptions(width_px=width, height_px=height, antialias=(m, n), antialias_shading=mode)
                image = scanline.render(scene, options).rgb
                row[f"{m}x{n} {mode}"] = metrics.masked_psnr(image, reference, edge)[0]
        rows.append(row)
    return rows


def markdown(rows: list[dict]) -> str:
    columns = ["1x1"] + [f"{m}x{n} {mode}" for m, n in SETTINGS for mode in MODES]
    out = ["| scene | edge pixels | " + " | ".join(columns) + " |", "|---|---|" + "---|" * len(columns)]
    for r in rows:
        out.append(f"| {r['scene']} | {r['edge_pixels']} | " + " | ".join(f"{r[c]:.2f}" for c in columns) + " |")
    return "\n".join(out)


if __name__ == "__main__":
    print(markdown(measure()))
