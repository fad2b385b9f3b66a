"""Measure every scene x technique x reference at the test resolution and print thresholds.toml.

    .venv/bin/python tests/crosscheck/measure_thresholds.py > tests/crosscheck/thresholds.toml

Given scene files, it prints only their entries, without the file's header (to append a new
scene's: ``... measure_thresholds.py scenes/thesis/new.toml >> tests/crosscheck/thresholds.toml``).
``--shadows map`` measures the scanline renderer with shadow maps (the scene's map settings)
instead of the scene's own technique, against ``exact-shadows`` only; its entries carry
``shadows = "map"``. ``--techniques phong`` limits the shading techniques.

Not a test: the tool that sets the thresholds from measurements. The bounds it writes:

- ``psnr_db_min``: the measured LDR PSNR less 0.3 dB (7% more squared error), at most 100 dB;
  ``interior_psnr_db_min`` likewise, inside the silhouettes of both images (the outline left
  out, so that the shading error is not drowned by the tessellated outline);
- ``ssim_min``: the measured SSIM with its dissimilarity ``1 - SSIM`` grown by a tenth;
- ``max_abs_max``: the measured LDR max error times 1.1 plus half of 1/255, at most 1.

Both renderers are deterministic, so the slack only absorbs rounding differences between
machines and harmless changes of arithmetic order; a wrong convention or a broken technique
moves these numbers by far more (``test_crosscheck_thresholds.py`` proves it with broken renders).
Each entry's reason is written from what the comparison measures (edit by hand where a scene
needs a better one).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from crosscheck import claims, evaluate, metrics, references  # noqa: E402
from crosscheck import to_mitsuba as tm  # noqa: E402
from scanline.scene import load_scene  # noqa: E402


def reason(scene, sid: str, technique: str, reference: str, shadows: str | None = None) -> str:
    text = _reason(scene, sid, technique, reference, shadows or scene.shadows)
    if any(o.material.transparent for o in scene.objects):
        text += "; through transparent layers"
    m, n = scene.antialias
    if m * n > 1:  # the references have one ray per pixel: the antialiased edges differ first
        text = f"{m}x{n} antialiased edges vs one ray; " + text
    return text


def _reason(scene, sid: str, technique: str, reference: str, shadows: str) -> str:
    parallel = scene.camera.projection == "parallel"
    edged = claims._hard_light_edges(scene)
    curved = bool(claims._kinds(scene) & claims.CURVED)
    if reference == "exact-shadows":
        shading = {"phong": "screen-space normals", "gouraud": "vertex intensities", "flat": "one evaluation a face"}
        if shadows == "map":
            return f"shadow maps ({scene.shadow_map.resolution} texels) vs exact shadow rays, plus {shading[technique]}"
        return f"shadow {shadows} vs exact shadow rays, plus {shading[technique]}"
    if reference == "same-mesh":
        if technique == "phong":
            if parallel:
                return "parallel view: screen-space = perspective-correct interpolation, near exact"
            modes = {o.interpolation for o in scene.objects}
            triangles = all(
                len(set(map(len, o.mesh.faces()))) == 1 and o.mesh.faces()[0].size == 3 for o in scene.objects
            )
            if modes == {"perspective"} and triangles:
                return "triangles interpolated perspective-correct, as Mitsuba does: float32 rounding only"
            if modes == {"mean-value"}:
                return "mean value coordinates vs Mitsuba's barycentric interpolation per triangle"
            if len(modes) > 1 or modes == {"perspective"}:
                return "per-polygon vs per-triangle interpolation (perspective-correct) differs"
            return "only screen-space vs perspective-correct normal interpolation differs"
        if technique == "gouraud":
            base = "vertex intensities interpolated vs the model per pixel (highlights, Mach bands)"
        else:
            base = "one evaluation at the barycentre vs per pixel with the face normal"
        return base + ("; Warn cone/flap edges cross faces" if edged else "")
    if not curved:
        return "the polygons are the true surface: as same-mesh" + (
            "; Warn cone/flap edges cross faces" if edged else ""
        )
    return {
        "flat": "faceted polygons against the smooth true surface, plus the polygonal outline",
        "gouraud": "tessellated outline and vertex-interpolated intensities vs the true surface",
        "phong": "tessellated outline and interpolated normals against the true surface",
    }[technique] + ("; Warn cone/flap edges cross faces" if edged else "")


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="*", type=Path, help="scene files (default: every scene, with the header)")
    parser.add_argument("--shadows", choices=("map",), help="measure this shadow technique against exact-shadows")
    parser.add_argument("--techniques", default=",".join(evaluate.TECHNIQUES), help="comma list (default: all)")
    args = parser.parse_args(argv)
    techniques = [t for t in evaluate.TECHNIQUES if t in args.techniques.split(",")]
    cache = references.cache_dir()  # the user's cache, as `crosscheck report` uses it
    if not args.scenes:
        print("# CI thresholds of the crosscheck: one entry per scene x technique x reference kind.")
        print("# Measured at the --quick resolution (longer side 128 px) by")
        print("# tests/crosscheck/measure_thresholds.py; bounds = measured less 0.3 dB PSNR, SSIM")
        print("# dissimilarity x 1.1, max error x 1.1 + 0.5/255 (all LDR, sRGB-encoded). Both")
        print("# renderers are deterministic: the slack absorbs rounding, not faults.")
    for path in args.scenes or evaluate.discover_scenes(ROOT / "scenes"):
        sid = evaluate.scene_id(path)
        scene = load_scene(path)
        width, height = evaluate.image_size(scene, quick=True)
        kinds = ("exact-shadows",) if args.shadows else tm.reference_kinds(scene)
        for technique in techniques:
            for kind in kinds:
                try:
                    row = evaluate.compare_one(
                        scene, scene_name=sid, technique=technique, reference=kind,
                        width=width, height=height, cache=cache, shadows=args.shadows,
                    )  # fmt: skip
                except tm.NoTrueSurface:
                    continue
                print()
                print("[[threshold]]")
                print(f'scene = "{sid}"')
                print(f'technique = "{technique}"')
                print(f'reference = "{kind}"')
                if args.shadows:
                    print(f'shadows = "{args.shadows}"')
                print(f"psnr_db_min = {_psnr_bound(row.psnr_db)}  # measured {row.psnr_db:.2f}")
                print(
                    f"interior_psnr_db_min = {_psnr_bound(row.interior_psnr_db)}  # measured {row.interior_psnr_db:.2f}"
                )
                ssim_min = math.floor((1.0 - 1.1 * (1.0 - row.ssim) - 1e-6) * 1e6) / 1e6
                print(f"ssim_min = {ssim_min}  # measured {row.ssim:.6f}")
                max_abs = min(1.0, math.ceil((1.1 * row.max_abs + 0.5 * metrics.ONE_LSB) * 1e4) / 1e4)
                print(f"max_abs_max = {max_abs}  # measured {row.max_abs:.4f}")
                print(f'reason = "{reason(scene, sid, technique, kind, args.shadows)}"')


def _psnr_bound(measured: float) -> float:
    return min(100.0, math.floor((measured - 0.3) * 100) / 100)


if __name__ == "__main__":
    main()
