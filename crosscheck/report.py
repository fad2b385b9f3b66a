"""The crosscheck report: every scene x technique x reference kind, and the thesis' claims.

:func:`evaluate` renders each scene with the scanline renderer for every technique
(``flat``, ``gouraud``, ``phong``, overriding the scene's own), fetches the Mitsuba references
(:mod:`crosscheck.references`) and scores each pair (:mod:`crosscheck.metrics`);
:func:`settle_claims` turns the numbers into verdicts on the ten claims of the thesis;
:func:`write_report` writes ``index.html`` (self-contained, images embedded), ``summary.md``,
``metrics.json`` (the schema below, read by other tools) and the full-size images beside them.

``metrics.json``::

    {"environment": {...},
     "results": [{"scene", "technique", "reference", "width", "height", "psnr_db", "ssim",
                  "flip_ldr", "max_abs", "frac_over_1_255", "scanline_ms", "mitsuba_ms"}, ...],
     "claims": [{"id", "statement", "measured", "verdict"}, ...]}

``psnr_db``, ``ssim``, ``flip_ldr``, ``max_abs`` and ``frac_over_1_255`` are LDR metrics
(sRGB-encoded, clipped); an infinite PSNR is written as the JSON string ``"inf"``. Times are
milliseconds of wall clock on the machine in ``environment``: ``scanline_ms`` the best of
several warm renders (Numba kernels compiled), ``mitsuba_ms`` Mitsuba's scene load plus its
best warm render.
"""

from __future__ import annotations

import base64
import datetime
import html
import io
import json
import math
import os
import platform
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scanline.scene import Scene, load_scene

from . import metrics
from . import references as refs
from . import to_mitsuba as tm

TECHNIQUES = ("flat", "gouraud", "phong")
#: Longer image side of ``--quick`` reports (the shorter keeps the aspect ratio).
QUICK_SIDE = 128
#: Resolution of the timing study (claim 3), the thesis' own: 400 x 400 pixels.
TIMING_SIDE = 400
TIMING_REPEATS = 15
#: Claim 6: round-robin passes of the paired scanline / Mitsuba timing.
SPEED_ROUNDS = 9
#: Pause before a timing study, so that worker threads of earlier work stop spinning.
SETTLE_S = 0.3
#: Claim 1/2: a technique "suits" a surface when it is this many dB better than another.
MARGIN_DB = 3.0
#: Claim 1: a planar surface is rendered "fine" at this PSNR (dB) against the true surface.
FINE_PSNR_DB = 30.0
#: Claim 2: Laplacian errors within this fraction of each other are a tie.
MACH_TIE = 0.05
#: Claim 3: "varies little" = the slowest over the fastest at most this (the thesis' own table
#: spans 19 s / 14 s = 1.36 across shading models and 20 s / 18 s = 1.11 across lights).
LITTLE_RATIO = 1.5
#: Claim 6: "much faster" = at least this many times faster than Mitsuba at equal error.
MUCH_FASTER = 2.0
CURVED = {"sphere", "cylinder", "cone"}
PLANAR = {"cube", "plane"}

CLAIMS = {
    1: "Flat shading is inadequate for curved surfaces made of polygons, fine for planar ones.",
    2: "Gouraud and Phong suit curved surfaces; Phong renders highlights better (less Mach banding).",
    3: "Render time varies little with the shading model and the light type.",
    4: "Transparency costs about 60-80% more time.",
    5: "Non-linear transparency looks more realistic than linear on curved surfaces.",
    6: "The scanline renderer is much faster than ray tracing at satisfactory quality.",
    7: "Incremental (coherence-based) calculation risks accumulating error.",
    8: "Subpixel antialiasing smooths slanted edges and saves small objects from vanishing, "
    "at a cost that grows with the number of subpixels.",
    9: "Silhouette-only shadow volumes miss objects inside transparent shadow casters.",
    10: "Gouraud interpolation misbehaves inside concave polygons; Phong does not fix that.",
}
NOT_YET = {
    4: "needs transparency in the scanline renderer (a later issue, not yet filed)",
    5: "needs Kay-Greenberg transparency and the physical transparency reference (a later issue, not yet filed)",
    7: "issue 5 (numerical stability: stressing the incremental arithmetic)",
    8: "needs subpixel antialiasing and the area-coverage reference (a later issue, not yet filed)",
    9: "needs shadow volumes and the exact-shadows reference (a later issue, not yet filed)",
    10: "needs concave-polygon scenes with a stated ground truth for interpolation inside "
    "them (a later issue, not yet filed)",
}


@dataclass
class Row:
    """One comparison: a scanline render against one reference."""

    scene: str
    technique: str
    reference: str
    width: int
    height: int
    psnr_db: float
    ssim: float
    flip_ldr: float
    max_abs: float
    frac_over_1_255: float
    scanline_ms: float
    mitsuba_ms: float
    # beyond the metrics.json schema: shown in the HTML and Markdown
    psnr_linear_db: float = math.nan
    interior_psnr_db: float = math.nan
    flip_hdr: float = math.nan
    laplacian_error: float = math.nan
    interior_max_abs: float = math.nan
    noise_floor: dict = field(default_factory=dict)
    variant: str = ""
    cached: bool = False
    triptych_png: bytes = b""
    heat_max: float = 0.0
    images: dict = field(default_factory=dict)

    SCHEMA = (
        "scene", "technique", "reference", "width", "height", "psnr_db", "ssim", "flip_ldr",
        "max_abs", "frac_over_1_255", "scanline_ms", "mitsuba_ms",
    )  # fmt: skip

    def as_json(self) -> dict:
        return {k: _json_number(getattr(self, k)) for k in self.SCHEMA}


@dataclass
class Evaluation:
    """Everything the report shows."""

    rows: list[Row]
    scenes: dict[str, Scene]
    quick: bool
    raytraced: dict = field(default_factory=dict)  # scene -> Mitsuba same-mesh vs true surface
    timing: dict = field(default_factory=dict)  # claim 3's study
    notes: list[str] = field(default_factory=list)


# --- running ---------------------------------------------------------------------------------


def discover_scenes(root: Path = Path("scenes")) -> list[Path]:
    """The thesis scenes, then the technique scenes (``scenes/thesis``, ``scenes/technique``)."""
    out: list[Path] = []
    for sub in ("thesis", "technique"):
        out += sorted((root / sub).glob("*.toml"))
    return out


def scene_id(path: Path) -> str:
    """``thesis/spheres`` for ``scenes/thesis/spheres.toml``."""
    return f"{Path(path).parent.name}/{Path(path).stem}"


def image_size(scene: Scene, *, quick: bool) -> tuple[int, int]:
    """(width, height): the camera's, or at most :data:`QUICK_SIDE` on the longer side."""
    w, h = scene.camera.width_px, scene.camera.height_px
    if not quick or max(w, h) <= QUICK_SIDE:
        return w, h
    s = QUICK_SIDE / max(w, h)
    return max(1, round(w * s)), max(1, round(h * s))


def render_scanline(scene: Scene, *, technique: str, width: int, height: int, repeats: int):
    """The scanline frame (with its ``object`` AOV) and the best of ``repeats`` warm times (ms).

    The best, not the mean: other processes share the cores, and they only ever add time.
    """
    import scanline

    options = scanline.RenderOptions(width_px=width, height_px=height, shading=technique)
    # the first call may compile kernels; it also gives the coverage (object AOV)
    first = scanline.render(
        scene, scanline.RenderOptions(width_px=width, height_px=height, shading=technique,
                                      aovs=("object",))
    )  # fmt: skip
    times = []
    for _ in range(repeats):
        frame = scanline.render(scene, options)
        times.append(frame.timings_ms["total"])
    return first, min(times)


def evaluate(
    paths: list[Path],
    *,
    quick: bool,
    cache: Path | None = None,
    progress: bool = True,
    timing_study: bool = True,
) -> Evaluation:
    """Render and score every scene x technique x reference kind.

    Parameters
    ----------
    paths : list of Path
        Scene files.
    quick : bool
        Small images (:data:`QUICK_SIDE`) and fewer timing repeats.
    cache : Path or None
        Reference cache folder (:func:`crosscheck.references.cache_dir` by default).
    timing_study : bool
        Run claim 3's timing study (at the thesis' 400 x 400, whatever ``quick`` says).
    """
    from tqdm import tqdm

    scenes = {scene_id(p): load_scene(p) for p in paths}
    rows: list[Row] = []
    raytraced: dict = {}
    repeats = 3 if quick else TIMING_REPEATS
    work = [(sid, t) for sid in scenes for t in TECHNIQUES]
    bar = tqdm(work, desc="crosscheck", unit="render", disable=not progress, file=sys.stderr)
    true_refs: dict[str, refs.Reference | None] = {}
    same_phong: dict[str, refs.Reference] = {}
    notes = []
    for sid, technique in bar:
        bar.set_postfix_str(f"{sid} {technique}")
        scene = scenes[sid]
        width, height = image_size(scene, quick=quick)
        frame, scanline_ms = render_scanline(scene, technique=technique, width=width, height=height, repeats=repeats)
        if sid not in true_refs:
            try:
                true_refs[sid] = refs.get_reference(
                    scene, reference="true-surface", technique=None, width_px=width,
                    height_px=height, cache=cache,
                )  # fmt: skip
            except tm.NoTrueSurface as error:
                true_refs[sid] = None
                notes.append(f"{sid}: no true-surface reference ({error})")
        same = refs.get_reference(
            scene, reference="same-mesh", technique=technique, width_px=width, height_px=height,
            cache=cache,
        )  # fmt: skip
        if technique == "phong":
            same_phong[sid] = same
        for kind, ref in (("same-mesh", same), ("true-surface", true_refs[sid])):
            if ref is None:
                continue
            rows.append(_row(sid, scene, technique, kind, frame, ref, scanline_ms))
    for sid, same in same_phong.items():
        true = true_refs.get(sid)
        if true is not None:
            m = metrics.compare(same.rgb, true.rgb)
            raytraced[sid] = {"metrics": m.as_dict(), "mitsuba_ms": same.meta["mitsuba_ms"]}
    timing = _timing_study(scenes) if timing_study else {}
    if timing_study:
        timing["speed"] = _speed_study(scenes, quick=quick)
    return Evaluation(rows, scenes, quick, raytraced=raytraced, timing=timing, notes=notes)


def compare_one(
    scene: Scene,
    *,
    scene_name: str,
    technique: str,
    reference: str,
    width: int,
    height: int,
    cache: Path | None = None,
    frame=None,
    repeats: int = 1,
) -> Row:
    """One row: the scanline render (or ``frame``, e.g. a deliberately broken one) scored
    against one reference kind. Raises :class:`~crosscheck.to_mitsuba.NoTrueSurface`."""
    scanline_ms = math.nan
    if frame is None:
        frame, scanline_ms = render_scanline(scene, technique=technique, width=width, height=height, repeats=repeats)
    ref = refs.get_reference(
        scene, reference=reference, technique=technique, width_px=width, height_px=height,
        cache=cache,
    )  # fmt: skip
    return _row(scene_name, scene, technique, reference, frame, ref, scanline_ms)


def interior_mask(scene: Scene, frame, reference_rgb: np.ndarray) -> np.ndarray:
    """Pixels inside the silhouettes of both images, one pixel in from any edge of either.

    The scanline coverage is its ``object`` AOV; Mitsuba's is every pixel that is not exactly
    the background colour (a shaded surface equals it only by coincidence).
    """
    covered = frame.aovs["object"] >= 0
    background = scene.camera.background_linear.astype(np.float32)
    hit = np.any(reference_rgb != background, axis=-1)
    return metrics.erode(covered, pixels=1) & metrics.erode(hit, pixels=1)


def _row(sid, scene, technique, kind, frame, ref: refs.Reference, scanline_ms: float) -> Row:
    rgb = frame.rgb
    m = metrics.compare(rgb, ref.rgb)
    inside = interior_mask(scene, frame, ref.rgb)
    inside_psnr, inside_max = metrics.masked_psnr(rgb, ref.rgb, inside)
    h, w = rgb.shape[:2]
    return Row(
        scene=sid, technique=technique, reference=kind, width=w, height=h,
        psnr_db=m.psnr_db, ssim=m.ssim, flip_ldr=m.flip_ldr, max_abs=m.max_abs,
        frac_over_1_255=m.frac_over_1_255, scanline_ms=scanline_ms,
        mitsuba_ms=float(ref.meta["mitsuba_ms"]), psnr_linear_db=m.psnr_linear_db,
        interior_psnr_db=inside_psnr, interior_max_abs=inside_max, flip_hdr=m.flip_hdr,
        laplacian_error=metrics.laplacian_error(rgb, ref.rgb, inside),
        noise_floor=ref.meta.get("noise_floor", {}), variant=ref.meta.get("variant", ""),
        cached=bool(ref.meta.get("cached")),
        triptych_png=triptych(rgb, ref.rgb),
        heat_max=heat_scale(metrics.difference_map(rgb, ref.rgb)),
        images={"scanline": rgb, "mitsuba": ref.rgb},
    )  # fmt: skip


def _scanline_timer(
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


def _timing_study(scenes: dict[str, Scene]) -> dict:
    """Claim 3: scanline times per shading model and per light type, at 400 x 400.

    One thread, as the thesis' renderer had, timed in CPU time: relative times are then about
    the algorithm and robust to other processes holding a core of a small shared machine.
    """
    study: dict = {"side_px": TIMING_SIDE, "repeats": TIMING_REPEATS}
    name = next((n for n in ("thesis/timing-sphere", "technique/sphere-highlight") if n in scenes),
                None)  # fmt: skip
    if name is not None:
        timers = {
            t: _scanline_timer(
                scenes[name], technique=t, width=TIMING_SIDE, height=TIMING_SIDE, threads=1, cpu=True
            )  # fmt: skip
            for t in TECHNIQUES
        }
        study["shading"] = {"scene": name, "ms": interleaved_best(timers, rounds=TIMING_REPEATS)}
    if name is not None and (variants := light_variants(scenes[name])):
        timers = {
            kind: _scanline_timer(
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
    return study


def light_variants(scene: Scene) -> dict[str, Scene]:
    """The thesis' light-type timing (one sphere, Phong, 1P / 1D / 1S): the scene's single point
    light as it is, as a directional light along the same line, and as a Phong spot aimed at
    the object (exponent 10, Warn cone of 30 degrees). Empty when the scene has no point light.
    """
    import dataclasses

    points = [light for light in scene.lights if light.kind == "point"]
    if len(points) != 1 or not scene.objects:
        return {}
    point = points[0]
    others = tuple(light for light in scene.lights if light is not point)
    target = scene.objects[0].world_from_model[:3, 3]
    axis = (target - point.position) / np.linalg.norm(target - point.position)
    sun = dataclasses.replace(point, kind="directional", direction=axis)
    spot = dataclasses.replace(point, kind="spot", direction=axis, exponent=10.0, cutoff_deg=30.0)
    return {
        kind: dataclasses.replace(scene, lights=others + (light,))
        for kind, light in (("point", point), ("directional", sun), ("spot", spot))
    }


def _speed_study(scenes: dict[str, Scene], *, quick: bool) -> dict:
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
            "scanline": _scanline_timer(scene, technique="phong", width=width, height=height),
            "mitsuba_render": mitsuba_render,
        }
        best = interleaved_best(timers, rounds=SPEED_ROUNDS)
        out[sid] = {
            "width": width, "height": height, "scanline_ms": best["scanline"],
            "mitsuba_load_ms": min(loads), "mitsuba_render_ms": best["mitsuba_render"],
            "mitsuba_ms": min(loads) + best["mitsuba_render"],
        }  # fmt: skip
    return out


# --- the claims ------------------------------------------------------------------------------


def _kinds(scene: Scene) -> set[str]:
    return {(o.primitive or {}).get("kind", "mesh") for o in scene.objects}


def _has_specular(scene: Scene) -> bool:
    return any(np.any(o.material.ks > 0) for o in scene.objects)


def _pick(rows, sid, technique, reference) -> Row | None:
    for r in rows:
        if (r.scene, r.technique, r.reference) == (sid, technique, reference):
            return r
    return None


def settle_claims(ev: Evaluation, *, measured: dict | None = None) -> list[dict]:
    """The ten claims with what was measured and a verdict (see the module constants).

    ``measured`` holds the results on disk (:func:`crosscheck.measured.load_measured`): claim
    7 is settled from the drift study of issue 5 when it is there.
    """
    from .measured import claim_7

    drift = claim_7(measured) if measured else None
    out = []
    out.append(_claim_1(ev))
    out.append(_claim_2(ev))
    out.append(_claim_3(ev))
    for i in (4, 5):
        out.append(_not_yet(i))
    out.append(_claim_6(ev))
    out.append(drift or _not_yet(7))
    for i in (8, 9, 10):
        out.append(_not_yet(i))
    return sorted(out, key=lambda c: c["id"])


def _not_yet(i: int) -> dict:
    return {
        "id": i,
        "statement": CLAIMS[i],
        "measured": f"not measured here: {NOT_YET[i]}",
        "verdict": "not yet testable",
    }


def _claim(i: int, measured: str, verdict: str) -> dict:
    return {"id": i, "statement": CLAIMS[i], "measured": measured, "verdict": verdict}


def _hard_light_edges(scene: Scene) -> bool:
    """True when a spot has a Warn cone or flaps: a light boundary that can cross a face."""
    return any(light.kind == "spot" and (light.cutoff_deg is not None or light.has_flaps) for light in scene.lights)


def _claim_1(ev: Evaluation) -> dict:
    curved, planar = [], []
    for sid, scene in ev.scenes.items():
        f, g, p = (_pick(ev.rows, sid, t, "true-surface") for t in TECHNIQUES)
        if f is None or g is None or p is None:
            continue
        kinds = _kinds(scene)
        if _hard_light_edges(scene):
            continue  # a light edge across faces defeats flat and Gouraud alike, curved or not
        if kinds & CURVED:
            curved.append((sid, f.interior_psnr_db, min(g.interior_psnr_db, p.interior_psnr_db)))
        elif kinds <= PLANAR:
            planar.append((sid, f.interior_psnr_db, p.interior_psnr_db))
    if not curved or not planar:
        return _claim(1, "needs a curved and a planar scene with true-surface references",
                      "not yet testable")  # fmt: skip
    curved_bad = all(fl + MARGIN_DB <= smooth for _, fl, smooth in curved)
    planar_fine = all(fl >= FINE_PSNR_DB for _, fl, _ in planar)
    text = (
        "PSNR inside the silhouettes against the true surface (LDR, dB; the outline, which is "
        "the tessellation's and the same for every technique, is left out). Curved: "
        + "; ".join(f"{s} flat {fl:.1f} vs Gouraud/Phong >= {sm:.1f}" for s, fl, sm in curved)
        + ". Planar: "
        + "; ".join(f"{s} flat {fl:.1f} (Phong {ph:.1f})" for s, fl, ph in planar)
        + f". Criteria: flat at least {MARGIN_DB:g} dB worse than both smooth techniques on every "
        f"curved scene, and at least {FINE_PSNR_DB:g} dB on every planar one. Scenes with Warn "
        "cones or flaps are left out: their light edges cross faces, which no per-face or "
        "per-vertex technique can follow, curved or not (claim 2 lists them)."
    )
    return _claim(1, text, "confirmed" if curved_bad and planar_fine else "refuted")


def _claim_2(ev: Evaluation) -> dict:
    suits, highlights, edged, kinks = [], [], [], []
    for sid, scene in ev.scenes.items():
        if not _kinds(scene) & CURVED:
            continue
        f, g, p = (_pick(ev.rows, sid, t, "true-surface") for t in TECHNIQUES)
        gs, ps = (_pick(ev.rows, sid, t, "same-mesh") for t in ("gouraud", "phong"))
        if None in (f, g, p, gs, ps):
            continue
        entry = (sid, f.interior_psnr_db, g.interior_psnr_db, p.interior_psnr_db)
        (edged if _hard_light_edges(scene) else suits).append(entry)
        kinks.append((sid, g.laplacian_error * 1e3, p.laplacian_error * 1e3))
        if _has_specular(scene):
            highlights.append((sid, g.interior_psnr_db, p.interior_psnr_db, gs.psnr_db,
                               ps.psnr_db, gs.max_abs, ps.max_abs))  # fmt: skip
    if not suits or not highlights:
        return _claim(2, "needs curved scenes with specular materials", "not yet testable")
    ok_suits = all(min(g, p) >= fl + MARGIN_DB for _, fl, g, p in suits)
    ok_high = all(p > g and ps > gs for _, g, p, gs, ps, _, _ in highlights)
    # Phong no worse than Gouraud (within MACH_TIE) everywhere, and better on most scenes
    ok_mach = all(p <= g * (1 + MACH_TIE) for _, g, p in kinks) and 2 * sum(p < g for _, g, p in kinks) > len(kinks)
    text = (
        "PSNR inside the silhouettes (LDR, dB) flat / Gouraud / Phong against the true surface: "
        + "; ".join(f"{s} {fl:.1f} / {g:.1f} / {p:.1f}" for s, fl, g, p in suits)
        + (
            ". Under Warn cones or flaps (not counted for the first criterion): "
            + "; ".join(f"{s} {fl:.1f} / {g:.1f} / {p:.1f}" for s, fl, g, p in edged)
            if edged
            else ""
        )
        + ". Specular scenes, Gouraud vs Phong: true surface "
        + "; ".join(
            f"{s} {g:.1f} vs {p:.1f} dB (same mesh, whole image: {gs:.1f} vs {ps:.1f} dB, "
            f"max error {gm:.3f} vs {pm:.3f})"
            for s, g, p, gs, ps, gm, pm in highlights
        )
        + ". Shading kinks (Mach bands): mean |Laplacian error| of the luminance inside the "
        "silhouettes against the true surface, x 1e-3, Gouraud vs Phong: "
        + "; ".join(f"{s} {g:.2f} vs {p:.2f}" for s, g, p in kinks)
        + f". Criteria: both smooth techniques at least {MARGIN_DB:g} dB better than flat on every"
        " curved scene (Warn scenes aside), Phong better than Gouraud against both references on"
        f" every specular one, and Phong's Laplacian error below Gouraud's on most curved scenes "
        f"and above it by no more than {MACH_TIE:.0%} on any."
    )
    return _claim(2, text, "confirmed" if ok_suits and ok_high and ok_mach else "refuted")


def _claim_3(ev: Evaluation) -> dict:
    study = ev.timing
    parts, ratios = [], []
    if "shading" in study:
        ms = study["shading"]["ms"]
        r = max(ms.values()) / min(ms.values())
        ratios.append(r)
        parts.append(
            f"{study['shading']['scene']} at {TIMING_SIDE} x {TIMING_SIDE}: "
            + ", ".join(f"{t} {v:.1f} ms" for t, v in ms.items())
            + f" (slowest/fastest {r:.2f})"
        )
    if len(study.get("lights", {})) >= 2:
        ms = {k: v["ms"] for k, v in study["lights"].items()}
        r = max(ms.values()) / min(ms.values())
        ratios.append(r)
        parts.append(
            "Phong sphere by light type: "
            + ", ".join(f"{k} {v:.1f} ms" for k, v in ms.items())
            + f" (slowest/fastest {r:.2f})"
        )
    if len(ratios) < 2:
        return _claim(3, "needs the timing sphere (scenes/thesis/timing-sphere.toml) with its "
                      "point light" + (": " + "; ".join(parts) if parts else ""),
                      "not yet testable")  # fmt: skip
    text = (
        "; ".join(parts) + f". CPU time of one-thread renders, best of {TIMING_REPEATS} interleaved warm renders "
        "each. Criterion: "
        f"slowest/fastest at most {LITTLE_RATIO:g} (the thesis' own table: 1.36 across "
        "shading, 1.11 across lights). Across shading models: "
        + ("holds" if ratios[0] <= LITTLE_RATIO else "does not hold")
        + "; across light types: "
        + ("holds" if ratios[1] <= LITTLE_RATIO else "does not hold")
        + "."
    )
    return _claim(3, text, "confirmed" if max(ratios) <= LITTLE_RATIO else "refuted")


def _claim_6(ev: Evaluation) -> dict:
    items = []
    speed = ev.timing.get("speed", {})
    for sid, rt in ev.raytraced.items():
        p = _pick(ev.rows, sid, "phong", "true-surface")
        if p is None or sid not in speed:
            continue
        sp = speed[sid]
        items.append((sid, p.psnr_db, rt["metrics"]["psnr_db"], sp["scanline_ms"],
                      sp["mitsuba_ms"], sp["width"], sp["height"]))  # fmt: skip
    if not items:
        return _claim(6, "needs the thesis scenes with true-surface references and the speed "
                      "study", "not yet testable")  # fmt: skip
    # Mitsuba on the same mesh is at the same or better error whenever its PSNR is higher
    equal_or_better = [i for i in items if i[2] >= i[1]]
    speedups = [mit / max(sl, 1e-9) for _, _, _, sl, mit, _, _ in items]
    text = (
        "Phong scanline vs Mitsuba ray tracing the same mesh per pixel, both scored against the "
        "true surface (LDR PSNR, dB); times warm, best of "
        f"{SPEED_ROUNDS} alternating runs (Mitsuba: scene load + render): "
        + "; ".join(
            f"{s} ({w}x{h}) scanline {ps:.1f} dB in {sl:.1f} ms, Mitsuba {pm:.1f} dB in "
            f"{mit:.1f} ms (Mitsuba/scanline time {mit / max(sl, 1e-9):.2f})"
            for s, ps, pm, sl, mit, w, h in items
        )
        + f". Mitsuba's error is the same or better on {len(equal_or_better)} of {len(items)}. "
        f"Criterion: scanline at least {MUCH_FASTER:g}x faster on every thesis scene. Mitsuba "
        "here evaluates only the local model (no shadows, one ray per pixel), the cheapest ray "
        "tracing there is; the thesis' ray tracer did more."
    )
    if ev.quick:
        text += " (Quick report: small images, where fixed costs dominate both timings.)"
    verdict = "confirmed" if all(s >= MUCH_FASTER for s in speedups) else "refuted"
    return _claim(6, text, verdict)


# --- environment -----------------------------------------------------------------------------


def environment() -> dict:
    """Versions, variant, CPU and date of this run."""
    import drjit
    import mitsuba
    import numba

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "mitsuba": mitsuba.__version__,
        "drjit": drjit.__version__,
        "variant": tm.plugins.VARIANT,
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "load_average": " ".join(f"{v:.2f}" for v in os.getloadavg()),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
    }


# --- images ----------------------------------------------------------------------------------


def _to_png(rgb_linear: np.ndarray) -> bytes:
    """PNG bytes of a linear image, sRGB-encoded."""
    return _png(metrics.encode_srgb(rgb_linear))


def triptych(test_linear: np.ndarray, reference_linear: np.ndarray, *, title: str = "") -> bytes:
    """PNG bytes: scanline | Mitsuba | difference heat map | colour bar, side by side.

    The heat map is the per-pixel max over channels of the sRGB-encoded ``|difference|``,
    through matplotlib's ``magma`` from 0 (black) to the bar's top, which is
    :func:`heat_scale` (the largest difference, at least 1/255); ``title`` is unused in the
    image (the HTML captions it).
    """
    from matplotlib import colormaps

    diff = metrics.difference_map(test_linear, reference_linear)
    vmax = heat_scale(diff)
    h, w = diff.shape
    gap = np.ones((h, max(2, w // 40), 3))
    heat = colormaps["magma"](np.clip(diff / vmax, 0.0, 1.0))[..., :3]
    bar = colormaps["magma"](np.linspace(1.0, 0.0, h))[:, None, :3].repeat(max(4, w // 16), 1)
    strip = np.concatenate(
        [metrics.encode_srgb(test_linear), gap, metrics.encode_srgb(reference_linear), gap,
         heat, gap, bar],
        axis=1,
    )  # fmt: skip
    return _png(strip)


def heat_scale(diff: np.ndarray) -> float:
    """Top of a heat map's colour bar: the largest difference, at least 1/255."""
    return max(float(diff.max()), metrics.ONE_LSB)


def _png(rgb01: np.ndarray) -> bytes:
    import matplotlib.image

    buf = io.BytesIO()
    matplotlib.image.imsave(buf, (np.clip(rgb01, 0, 1) * 255.0 + 0.5).astype(np.uint8), format="png")
    return buf.getvalue()


# --- writing ---------------------------------------------------------------------------------


def metrics_json(ev: Evaluation, claims: list[dict], env: dict) -> dict:
    return {"environment": env, "results": [r.as_json() for r in ev.rows], "claims": claims}


def _json_number(v):
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def _fmt(v, digits=2) -> str:
    if isinstance(v, float):
        if math.isinf(v):
            return "inf"
        if math.isnan(v):
            return "n/a"
        return f"{v:.{digits}f}"
    return str(v)


def _floor_text(floor: dict) -> str:
    if not floor:
        return "n/a"
    if floor.get("deterministic"):
        return "deterministic"
    return f"{_fmt(float(floor.get('psnr_db', 'nan')), 1)} dB"


def summary_markdown(ev: Evaluation, claims: list[dict], env: dict) -> str:
    lines = ["# Crosscheck: scanline renderer against Mitsuba 3", ""]
    lines.append(
        f"{'Quick report (small images).' if ev.quick else 'Full-resolution report.'} "
        "LDR metrics on sRGB-encoded clipped images; times in ms (warm)."
    )
    lines += ["", "## Reference kinds", ""]
    for kind in ("same-mesh", "true-surface", "area-coverage"):
        lines.append(f"- `{kind}`: {tm.REFERENCE_DESCRIPTIONS[kind]}")
    lines += [
        "",
        "## The thesis' claims",
        "",
        "| # | claim | verdict | measured |",
        "|---|---|---|---|",
    ]
    for c in claims:
        lines.append(f"| {c['id']} | {c['statement']} | **{c['verdict']}** | {c['measured']} |")
    lines += [
        "", "## Results", "",
        "| scene | technique | reference | size | PSNR dB | SSIM | FLIP | max abs | >1/255 "
        "| PSNR inside dB | FLIP HDR | noise floor | scanline ms | Mitsuba ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in ev.rows:
        lines.append(
            f"| {r.scene} | {r.technique} | {r.reference} | {r.width}x{r.height} | "
            f"{_fmt(r.psnr_db)} | {_fmt(r.ssim, 4)} | {_fmt(r.flip_ldr, 4)} | {_fmt(r.max_abs, 4)} "
            f"| {_fmt(r.frac_over_1_255, 4)} | {_fmt(r.interior_psnr_db)} | {_fmt(r.flip_hdr, 4)} "
            f"| {_floor_text(r.noise_floor)} | "
            f"{_fmt(r.scanline_ms, 1)} | {_fmt(r.mitsuba_ms, 1)} |"
        )
    if ev.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in ev.notes]
    lines += ["", "## Environment", ""] + [f"- {k}: {v}" for k, v in env.items()]
    return "\n".join(lines) + "\n"


def index_html(ev: Evaluation, claims: list[dict], env: dict, image_links: dict) -> str:
    e = html.escape
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>crosscheck report</title>",
        "<style>body{font-family:sans-serif;margin:2em;max-width:1200px}"
        "table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #bbb;"
        "padding:3px 6px}th{background:#eee}.confirmed{color:#060}.refuted{color:#a00}"
        ".untestable{color:#777}img{max-width:100%}</style></head><body>",
        "<h1>Crosscheck: scanline renderer against Mitsuba 3</h1>",
        f"<p>{'Quick report (small images).' if ev.quick else 'Full-resolution report.'} "
        "Every comparison: the scanline render against a Mitsuba reference that evaluates the "
        "same illumination model (CONVENTIONS.md) exactly. PSNR, SSIM, FLIP, max abs and the "
        "fraction of pixels off by more than 1/255 are on sRGB-encoded, clipped images (LDR); "
        "times are warm wall-clock milliseconds on the machine below.</p>",
        "<h2>Reference kinds</h2><ul>",
    ]
    for kind in ("same-mesh", "true-surface", "area-coverage"):
        parts.append(f"<li><code>{kind}</code>: {e(tm.REFERENCE_DESCRIPTIONS[kind])}</li>")
    parts.append("</ul><h2>The thesis' claims</h2><table><tr><th>#</th><th>claim</th>"
                 "<th>verdict</th><th>measured</th></tr>")  # fmt: skip
    for c in claims:
        cls = {"confirmed": "confirmed", "refuted": "refuted"}.get(c["verdict"], "untestable")
        parts.append(
            f"<tr><td>{c['id']}</td><td>{e(c['statement'])}</td>"
            f"<td class='{cls}'><b>{e(c['verdict'])}</b></td><td>{e(c['measured'])}</td></tr>"
        )
    parts.append(
        "</table><h2>Results</h2><table><tr><th>scene</th><th>technique</th><th>reference</th>"
        "<th>size</th><th>PSNR dB</th><th>SSIM</th><th>FLIP</th><th>max abs</th><th>&gt;1/255</th>"
        "<th>PSNR inside dB</th><th>FLIP HDR</th><th>noise floor</th><th>scanline ms</th><th>Mitsuba ms</th>"
        "<th>variant</th></tr>"
    )
    for i, r in enumerate(ev.rows):
        parts.append(
            f"<tr><td><a href='#row{i}'>{e(r.scene)}</a></td><td>{r.technique}</td>"
            f"<td>{r.reference}</td><td>{r.width}x{r.height}</td><td>{_fmt(r.psnr_db)}</td>"
            f"<td>{_fmt(r.ssim, 4)}</td><td>{_fmt(r.flip_ldr, 4)}</td><td>{_fmt(r.max_abs, 4)}</td>"
            f"<td>{_fmt(r.frac_over_1_255, 4)}</td><td>{_fmt(r.interior_psnr_db)}</td>"
            f"<td>{_fmt(r.flip_hdr, 4)}</td>"
            f"<td>{_floor_text(r.noise_floor)}</td>"
            f"<td>{_fmt(r.scanline_ms, 1)}</td><td>{_fmt(r.mitsuba_ms, 1)}</td>"
            f"<td>{e(r.variant)}</td></tr>"
        )
    parts.append("</table>")
    if ev.notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{e(n)}</li>" for n in ev.notes) + "</ul>")
    parts.append("<h2>Images</h2>")
    for i, r in enumerate(ev.rows):
        data = base64.b64encode(r.triptych_png).decode()
        links = " ".join(f"<a href='{e(href)}'>{e(name)}</a>" for name, href in image_links.get(i, {}).items())
        parts.append(
            f"<h3 id='row{i}'>{e(r.scene)}: {r.technique} vs {r.reference}</h3>"
            f"<p>Left to right: scanline, Mitsuba, |difference| (sRGB, max over channels) in "
            f"magma from 0 to {r.heat_max:.4f} (colour bar at the right). PSNR {_fmt(r.psnr_db)} "
            f"dB, SSIM {_fmt(r.ssim, 4)}, FLIP {_fmt(r.flip_ldr, 4)}. Full size: {links}</p>"
            f"<img alt='triptych' src='data:image/png;base64,{data}'>"
        )
    parts.append("<h2>Environment</h2><table>")
    for k, v in env.items():
        parts.append(f"<tr><th>{e(k)}</th><td>{e(str(v))}</td></tr>")
    parts.append("</table></body></html>")
    return "\n".join(parts)


def write_report(ev: Evaluation, out_dir: Path) -> dict[str, Path]:
    """Write ``index.html``, ``summary.md``, ``metrics.json`` and ``images/``; return paths."""
    out_dir = Path(out_dir)
    images = out_dir / "images"
    images.mkdir(parents=True, exist_ok=True)
    from .measured import benchmarks_markdown, load_measured, measured_html, stability_markdown

    env = environment()
    measured = load_measured(Path("."))
    claims = settle_claims(ev, measured=measured)
    links: dict[int, dict[str, str]] = {}
    written: set[str] = set()
    for i, r in enumerate(ev.rows):
        slug = r.scene.replace("/", "-")
        names = {
            "scanline": f"{slug}-{r.technique}-scanline.png",
            "Mitsuba": f"{slug}-{r.reference}" + (f"-{r.technique}" if r.reference == "same-mesh" else "") + ".png",
        }
        for label, key in (("scanline", "scanline"), ("Mitsuba", "mitsuba")):
            if names[label] not in written:
                _atomic_write(images / names[label], _to_png(r.images[key]))
                written.add(names[label])
        links[i] = {k: f"images/{v}" for k, v in names.items()}
    paths = {
        "html": out_dir / "index.html",
        "markdown": out_dir / "summary.md",
        "json": out_dir / "metrics.json",
    }
    _atomic_write(paths["json"], json.dumps(metrics_json(ev, claims, env), indent=1).encode())
    markdown = summary_markdown(ev, claims, env)
    extra_md = "\n" + stability_markdown(measured) + "\n" + benchmarks_markdown(measured)
    _atomic_write(paths["markdown"], (markdown + extra_md).encode())
    page = index_html(ev, claims, env, links)
    page = page.replace("<h2>Environment</h2>", measured_html(measured) + "<h2>Environment</h2>", 1)
    _atomic_write(paths["html"], page.encode())
    return paths


def _atomic_write(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
