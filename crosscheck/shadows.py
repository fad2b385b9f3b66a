"""Shadows (issue 9) and claim 9: shadow volumes and shadow maps against exact shadow rays.

The reference is ``exact-shadows`` (:mod:`crosscheck.to_mitsuba`): Mitsuba on the same polygons
and normals as the scanline renderer, with a shadow ray to every light from every shading point.
Both sides render Phong, so that what is left between them is the shadow technique's own error
(Phong against ``same-mesh`` alone is 69-88 dB on the thesis scenes).

The study (:func:`shadow_study`) runs on every scene rendered with shadows (``[render] shadows``
not ``"none"``), at the evaluation's image size, at most :data:`STUDY_MAX_SIDE` on the longer
side. Per scene:

- the scanline renderer with shadow volumes (the ``per-face`` rule for transparent casters;
  on scenes with a transparent object also ``silhouette``, the thesis' economy), and with shadow
  maps at each resolution of :data:`MAP_RESOLUTIONS` (the scene's bias and filter); one-thread CPU
  time, best of :data:`ROUNDS` interleaved frames, prepared geometry reused;
- Mitsuba's ``exact-shadows`` render itself at 1 spp (its error is zero by definition), one
  thread, best of :data:`MITSUBA_REPEATS` warm renders.

Scores, LDR (sRGB-encoded, clipped): PSNR, SSIM and FLIP against the reference, and the
**shadow-state mismatch**: the fraction of the image's pixels whose lit/shadowed state differs
from the reference's. A pixel is *shadowed* in an image when its linear luminance (Rec. 709) is
below that of the same renderer's image without shadows by more than :data:`DROP` of it plus
:data:`DROP_FLOOR` (:func:`shadow_mask`): each side is compared with its own unshadowed render
(scanline with ``shadows = "none"``, Mitsuba's ``same-mesh``), so the shading technique's error
cancels and only where light was removed counts. A partial shadow (a transparent caster's
filter, one light of several) counts as shadowed when it removes at least that fraction.

**Claim 9** (:func:`settle`) reads :data:`CLAIM_SCENE`: an opaque sphere (:data:`INNER_OBJECT`)
inside a transparent one. On the inner object's pixels (its ``object`` AOV in a render without
the transparent caster, so that the pixels seen through the glass count), the ``silhouette``
and ``per-face`` volumes are scored against the reference: the LDR PSNR there, and the *missed*
fraction, the share of the pixels the reference shows shadowed (filtered by the glass) that the
render shows lit. The claim is confirmed when the silhouette volumes miss more than
:data:`MISSED_MOST` of them while the per-face ones miss fewer than :data:`MISSED_FEW`, and the
silhouette PSNR there is at least :data:`MARGIN_DB` below the per-face one.

References
----------
Crow, F. C. (1977). Shadow algorithms for computer graphics. SIGGRAPH '77.
Williams, L. (1978). Casting curved shadows on curved surfaces. SIGGRAPH '78.
"""

from __future__ import annotations

import dataclasses
import io
import math
import sys
import time
from pathlib import Path

import numpy as np

from scanline.errors import InputError
from scanline.files import write_atomic
from scanline.pipeline import RenderOptions, render
from scanline.prepare import prepare_scene
from scanline.scene import Scene

from . import locations, metrics, tables
from . import references as refs
from . import to_mitsuba as tm

TECHNIQUE = "phong"
#: Shadow-map resolutions compared (texels per side of each map face).
MAP_RESOLUTIONS = (256, 1024, 2048)
#: Longer image side of the study outside quick reports (the camera's size when smaller).
STUDY_MAX_SIDE = 256
ROUNDS = 5  # interleaved timing rounds of the scanline settings (3 in quick reports)
MITSUBA_REPEATS = 3  # warm Mitsuba renders (the best is kept)
#: A pixel is shadowed when shadows remove more than this fraction of its luminance ...
DROP = 0.02
#: ... plus this much (linear luminance): the dark floor where a fraction means nothing.
DROP_FLOOR = 1e-3
#: Claim 9's scene and the object inside its transparent caster.
CLAIM_SCENE = "technique/shadow-inside-transparent"
INNER_OBJECT = "inner sphere"
MISSED_MOST = 0.5  # silhouette volumes "miss" the inner object: more than this share lit wrongly
MISSED_FEW = 0.05  # per-face volumes do not: fewer than this
MARGIN_DB = 3.0  # and the silhouette PSNR on the inner object is this much lower
PSNR_CAP_DB = 100.0  # the plot's top: exact (infinite PSNR) points are drawn there
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709, linear RGB


# --- the shadow state ----------------------------------------------------------------------------


def shadow_mask(with_shadows: np.ndarray, without: np.ndarray, *, drop: float = DROP) -> np.ndarray:
    """(H, W) bool: pixels where shadows remove more than ``drop`` of the luminance (module docstring).

    Parameters
    ----------
    with_shadows, without : (H, W, 3) float, linear RGB
        One renderer's image of a scene with shadows and without.
    """
    lit = np.asarray(without, np.float64)[..., :3] @ LUMINANCE
    shown = np.asarray(with_shadows, np.float64)[..., :3] @ LUMINANCE
    return lit - shown > drop * lit + DROP_FLOOR


def state_mismatch(mask: np.ndarray, reference_mask: np.ndarray) -> float:
    """The fraction of pixels whose shadow state differs from the reference's."""
    return float(np.mean(np.asarray(mask) != np.asarray(reference_mask)))


# --- the renders ---------------------------------------------------------------------------------


def settings(scene: Scene) -> dict[str, dict]:
    """The scanline settings of one scene: name -> RenderOptions fields."""
    out = {"volumes": {"shadows": "volumes", "transparent_casters": "per-face"}}
    if any(o.material.transparent for o in scene.objects):
        out["volumes silhouette"] = {"shadows": "volumes", "transparent_casters": "silhouette"}
    for resolution in MAP_RESOLUTIONS:
        out[f"map {resolution}"] = {"shadows": "map", "shadow_map_resolution": resolution}
    return out


def _options(width: int, height: int, **fields) -> RenderOptions:
    return RenderOptions(width_px=width, height_px=height, shading=TECHNIQUE, threads=1, **fields)


def scanline_points(scene: Scene, *, width: int, height: int, rounds: int) -> dict:
    """Every setting's image and best one-thread CPU time: ``{name: (rgb, ms)}``, with ``"none"``
    (no shadows: the state mask's baseline); and ``{name: why}`` of the settings the renderer
    refuses (one line each)."""
    from .studies import interleaved_best

    prepared = prepare_scene(scene, shading=TECHNIQUE)
    cases = {"none": {"shadows": "none"}, **settings(scene)}
    timers, frames, refused = {}, {}, {}
    for name, fields_ in cases.items():
        options = _options(width, height, **fields_)
        try:
            frames[name] = [render(scene, options, prepared=prepared)]
        except InputError as error:
            refused[name] = str(error)
            continue

        def timer(options=options, frame=frames[name]) -> float:
            t0 = time.thread_time()
            frame[0] = render(scene, options, prepared=prepared, out=frame[0])
            return (time.thread_time() - t0) * 1e3

        timers[name] = timer
    best = interleaved_best(timers, rounds=rounds)
    return {name: (frames[name][0].rgb.copy(), best[name]) for name in timers}, refused


def mitsuba_time(scene: Scene, *, width: int, height: int) -> float:
    """Mitsuba's ``exact-shadows`` render at 1 spp, one thread: best warm time (ms), scene loaded."""
    import drjit as dr

    description = tm.scene_dict(scene, reference="exact-shadows", shading=TECHNIQUE, width_px=width, height_px=height)
    mi_scene = tm.mi().load_dict(description)
    threads = dr.thread_count()
    dr.set_thread_count(1)
    try:
        tm.render(mi_scene, seed=0)  # compiles
        times = []
        for r in range(MITSUBA_REPEATS):
            t0 = time.perf_counter()
            tm.render(mi_scene, seed=1 + r)
            times.append((time.perf_counter() - t0) * 1e3)
        return min(times)
    finally:
        dr.set_thread_count(threads)


def inner_mask(scene: Scene, *, width: int, height: int, name: str = INNER_OBJECT) -> np.ndarray | None:
    """(H, W) bool: the pixels object ``name`` covers with every transparent object removed
    (so those seen through a transparent caster count); None when the scene has no such object."""
    kept = tuple(o for o in scene.objects if not o.material.transparent)
    index = next((i for i, o in enumerate(kept) if o.name == name), None)
    if index is None:
        return None
    alone = dataclasses.replace(scene, objects=kept)
    frame = render(alone, RenderOptions(width_px=width, height_px=height, shading=TECHNIQUE, shadows="none",
                                        aovs=("object",)))  # fmt: skip
    return frame.aovs["object"] == index


# --- the study -----------------------------------------------------------------------------------


def study_size(scene: Scene, *, quick: bool) -> tuple[int, int]:
    """The evaluation's size (:func:`crosscheck.evaluate.image_size`), at most :data:`STUDY_MAX_SIDE`."""
    from .evaluate import image_size

    w, h = image_size(scene, quick=quick)
    if max(w, h) <= STUDY_MAX_SIDE:
        return w, h
    s = STUDY_MAX_SIDE / max(w, h)
    return max(1, round(w * s)), max(1, round(h * s))


def score(rgb: np.ndarray, reference: np.ndarray, mask: np.ndarray, reference_mask: np.ndarray) -> dict:
    """One image's numbers against the reference (LDR) and its shadow-state mismatch."""
    m = metrics.compare(rgb, reference)
    return {"psnr_db": m.psnr_db, "ssim": m.ssim, "flip_ldr": m.flip_ldr, "max_abs": m.max_abs,
            "mismatch": state_mismatch(mask, reference_mask)}  # fmt: skip


def score_scene(scene: Scene, *, width: int, height: int, quick: bool, cache: Path | None = None) -> dict:
    """One scene's rows (module docstring), and claim 9's inner-object numbers where it has one."""
    exact = refs.get_reference(scene, reference="exact-shadows", technique=TECHNIQUE, width_px=width,
                               height_px=height, cache=cache)  # fmt: skip
    plain = refs.get_reference(scene, reference="same-mesh", technique=TECHNIQUE, width_px=width,
                               height_px=height, cache=cache)  # fmt: skip
    reference_mask = shadow_mask(exact.rgb, plain.rgb)
    points, refused = scanline_points(scene, width=width, height=height, rounds=3 if quick else ROUNDS)
    unshadowed = points.pop("none")[0]
    rows = []
    masks = {}
    for name, (rgb, ms) in points.items():
        masks[name] = shadow_mask(rgb, unshadowed)
        technique, _, setting = name.partition(" ")
        rows.append({"renderer": "scanline", "technique": technique, "setting": setting or "per-face",
                     "time_ms": ms, **score(rgb, exact.rgb, masks[name], reference_mask)})  # fmt: skip
    rows.append({"renderer": "mitsuba", "technique": "exact", "setting": "1 spp",
                 "time_ms": mitsuba_time(scene, width=width, height=height),
                 **score(exact.rgb, exact.rgb, reference_mask, reference_mask)})  # fmt: skip
    out = {
        "width": width, "height": height, "pixels": width * height,
        "shadowed_fraction": float(reference_mask.mean()),
        "reference_ms": float(exact.meta.get("mitsuba_ms", math.nan)),
        "rows": rows, "unavailable": refused,
    }  # fmt: skip
    inner = inner_mask(scene, width=width, height=height)
    if inner is not None and inner.any():
        filtered = inner & reference_mask
        out["inner"] = {"pixels": int(inner.sum()), "shadowed": int(filtered.sum()), "modes": {}}
        for name, mode in (("volumes", "per-face"), ("volumes silhouette", "silhouette")):
            if name not in points:
                continue
            psnr, worst = metrics.masked_psnr(points[name][0], exact.rgb, inner)
            missed = float(np.mean(~masks[name][filtered])) if filtered.any() else math.nan
            out["inner"]["modes"][mode] = {"psnr_db": psnr, "max_abs": worst, "missed": missed}
    return out


def shadow_scenes(scenes: dict[str, Scene]) -> list[str]:
    """The scenes rendered with shadows, in order."""
    return [sid for sid, scene in scenes.items() if tm.scene_shadows(scene) != "none"]


def shadow_study(scenes: dict[str, Scene], *, quick: bool, cache: Path | None = None) -> dict:
    """The study over every scene rendered with shadows: ``{}`` when there is none.

    Returns
    -------
    dict
        ``{"technique", "map_resolutions", "mask_rule", "scenes": {id: score_scene(...)}}``;
        each row ``{"renderer", "technique", "setting", "time_ms", "psnr_db", "ssim",
        "flip_ldr", "max_abs", "mismatch"}`` (LDR; ms; mismatch a fraction of the image).
    """
    present = shadow_scenes(scenes)
    if not present:
        return {}
    out = {"technique": TECHNIQUE, "map_resolutions": list(MAP_RESOLUTIONS), "mask_rule": MASK_RULE, "scenes": {}}
    for sid in present:
        width, height = study_size(scenes[sid], quick=quick)
        out["scenes"][sid] = score_scene(scenes[sid], width=width, height=height, quick=quick, cache=cache)
    return out


MASK_RULE = (
    f"a pixel is shadowed when shadows remove more than {DROP:.0%} of its linear luminance (plus {DROP_FLOOR:g}) "
    "against the same renderer's image without shadows (scanline with shadows none, Mitsuba same-mesh)"
)


# --- claim 9 -------------------------------------------------------------------------------------


def settle(study: dict) -> tuple[str, str] | None:
    """Claim 9's measured text and verdict; None without the study's claim scene."""
    s = study.get("scenes", {}).get(CLAIM_SCENE) if study else None
    if s is None:
        return None
    inner = s.get("inner")
    modes = (inner or {}).get("modes", {})
    if "per-face" not in modes or "silhouette" not in modes:
        return (f"{CLAIM_SCENE}: needs the inner object ({INNER_OBJECT!r}) and both transparent_casters modes",
                "not yet testable")  # fmt: skip
    pf, sil = modes["per-face"], modes["silhouette"]
    text = (
        f"{CLAIM_SCENE} ({s['width']}x{s['height']}), Phong shadow volumes against exact-shadows (Mitsuba, same mesh, "
        f"a shadow ray per light), on the {inner['pixels']} pixels of the {INNER_OBJECT} inside the transparent caster "
        f"({inner['shadowed']} of them shadowed in the reference: the light reaches them through the glass): "
        f"silhouette volumes {sil['psnr_db']:.1f} dB LDR PSNR, {sil['missed']:.0%} of the shadowed pixels shown lit; "
        f"per-face volumes {pf['psnr_db']:.1f} dB, {pf['missed']:.0%} shown lit. Criteria: silhouette misses more than "
        f"{MISSED_MOST:.0%} of them and per-face fewer than {MISSED_FEW:.0%}, and the silhouette PSNR there is at "
        f"least {MARGIN_DB:g} dB below per-face's. Shadow state: {MASK_RULE}."
    )
    if inner["shadowed"] == 0:
        return (text + " (the reference shadows none of the inner object's pixels)", "not yet testable")
    misses = sil["missed"] > MISSED_MOST and pf["missed"] < MISSED_FEW
    confirmed = misses and sil["psnr_db"] <= pf["psnr_db"] - MARGIN_DB
    return (text, "confirmed" if confirmed else "refuted")


# --- the report ----------------------------------------------------------------------------------

COLUMNS = ("scene", "renderer", "technique", "setting", "time (ms)", "PSNR dB", "SSIM", "FLIP", "state differs")
PLOT_NAME = "shadows-time-error.png"
PLOT_COLUMNS = 4


def plot(study: dict, path: Path) -> Path:
    """Time against error: one panel per scene, LDR PSNR against one-thread time (log); the volumes,
    the maps by resolution, and Mitsuba's exact render (drawn on the top line)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = study["scenes"]
    cols = min(PLOT_COLUMNS, len(scenes))
    rows_ = math.ceil(len(scenes) / cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(3.6 * cols, 3.1 * rows_), squeeze=False)
    for ax in axes.flat[len(scenes):]:
        ax.set_visible(False)
    for ax, (sid, s) in zip(axes.flat, scenes.items(), strict=False):
        capped = lambda db: min(db, PSNR_CAP_DB) if math.isfinite(db) or db > 0 else 0.0  # noqa: E731
        maps = sorted((r for r in s["rows"] if r["technique"] == "map"), key=lambda r: r["time_ms"])
        if maps:
            ax.semilogx([r["time_ms"] for r in maps], [capped(r["psnr_db"]) for r in maps], "o-C1", label="map")
            for r in maps:
                ax.annotate(r["setting"], (r["time_ms"], capped(r["psnr_db"])), fontsize=7)
        for r in s["rows"]:
            if r["technique"] == "volumes":
                style = "sC0" if r["setting"] == "per-face" else "DC3"
                ax.semilogx([r["time_ms"]], [capped(r["psnr_db"])], style,
                            label="volumes" + ("" if r["setting"] == "per-face" else " silhouette"))  # fmt: skip
            elif r["renderer"] == "mitsuba":
                ax.semilogx([r["time_ms"]], [PSNR_CAP_DB], "^C2", label="Mitsuba 1 spp (exact)")
        ax.set_title(sid, fontsize=8)
        ax.set_xlabel("ms per frame (one thread)", fontsize=7)
        ax.set_ylabel("PSNR dB (LDR)", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=80)
    plt.close(fig)
    write_atomic(path, buffer.getvalue())
    return path


def section(study: dict, *, images: Path | None = None) -> tables.Section | None:
    """The report's Shadows section: every row, claim 9's inner-object numbers, and the plot."""
    if not study:
        return None
    rows = []
    for sid, s in study["scenes"].items():
        for r in s["rows"]:
            rows.append(
                (sid, r["renderer"], r["technique"], r["setting"], tables.fmt(r["time_ms"]), tables.fmt(r["psnr_db"]),
                 tables.fmt(r["ssim"], 4), tables.fmt(r["flip_ldr"], 4), f"{100 * r['mismatch']:.2f}%")
            )  # fmt: skip
    sizes = "; ".join(
        f"{sid} {s['width']}x{s['height']} ({100 * s['shadowed_fraction']:.1f}% shadowed)"
        for sid, s in study["scenes"].items()
    )
    blocks: list = [
        "Shadows (crosscheck/shadows.py): each technique against the exact-shadows reference (Mitsuba on the same mesh "
        f"and normals, a shadow ray to every light from every shading point), {study['technique']} shading on both "
        "sides, LDR metrics. Scanline: shadow volumes (per-face; silhouette, the thesis' economy, on scenes with a "
        f"transparent object) and shadow maps at {', '.join(map(str, study['map_resolutions']))} texels a side (the "
        "scene's bias and filter), one thread, best of interleaved frames; Mitsuba: the reference itself at 1 spp, one "
        f"thread, best warm render (exact by definition). State differs: the fraction of the image whose lit/shadowed "
        f"state differs from the reference's; {study['mask_rule']}. Sizes (share of the image the reference shadows): "
        f"{sizes}.",
        tables.simple_table(COLUMNS, rows),
    ]
    missing = sorted({f"{name} ({why})" for s in study["scenes"].values() for name, why in s["unavailable"].items()})
    if missing:
        blocks.append("Not measured here (the renderer refuses them): " + "; ".join(missing) + ".")
    inner = [(sid, s["inner"]) for sid, s in study["scenes"].items() if s.get("inner", {}).get("modes")]
    if inner:
        blocks.append(tables.Heading("Objects inside a transparent caster (claim 9)"))
        blocks.append(
            "On the pixels of the object inside the transparent caster (seen through it), LDR PSNR against "
            "exact-shadows and the share of its pixels the reference shows shadowed that the render shows lit."
        )
        inner_rows = [
            (sid, mode, str(v["pixels"]), str(v["shadowed"]), tables.fmt(m["psnr_db"]), tables.fmt(m["max_abs"], 3),
             f"{100 * m['missed']:.1f}%")
            for sid, v in inner for mode, m in v["modes"].items()
        ]  # fmt: skip
        header = ("scene", "transparent casters", "pixels", "shadowed in reference", "PSNR dB", "max", "missed")
        blocks.append(tables.simple_table(header, inner_rows))
    if images is not None:
        path = plot(study, Path(images) / PLOT_NAME)
        blocks.append(tables.Figure("Run time against error (shadows): volumes, maps, Mitsuba 1 spp", path))
    return tables.Section("Shadows (claim 9)", blocks)


# --- command line --------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """``python -m crosscheck.shadows [--quick] [SCENE ...]``: the study alone, as Markdown.

    Prints the report's section and claim 9's verdict; with no scene, every scene of the
    checkout's ``scenes/`` rendered with shadows. References come from the usual cache.
    """
    import argparse

    from scanline.commands import run_command
    from scanline.scene import load_scene

    from .evaluate import discover_scenes, scene_ids

    parser = argparse.ArgumentParser(prog="python -m crosscheck.shadows", description=main.__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="*", type=Path, help="scene files (default: every scene with shadows)")
    parser.add_argument("--quick", action="store_true", help="the quick report's image sizes")
    args = parser.parse_args(argv)

    def work() -> int:
        paths = args.scenes or discover_scenes(locations.scenes_folder())
        scenes = {sid: load_scene(path) for sid, path in scene_ids(paths).items()}
        study = shadow_study(scenes, quick=args.quick)
        if not study:
            sys.stderr.write("crosscheck: error: expected a scene rendered with shadows ([render] shadows)\n")
            return 2
        print(tables.section_markdown(section(study)), end="")
        verdict = settle(study)
        settled = f"not settled (no {CLAIM_SCENE})" if verdict is None else f"{verdict[1]}. {verdict[0]}"
        print(f"\nClaim 9: {settled}")
        return 0

    return run_command("crosscheck", work)


if __name__ == "__main__":
    sys.exit(main())
