"""The thesis' ten claims, one registry entry each, and the verdicts on them.

:data:`CLAIMS` maps a claim's id to its :class:`Claim`: the statement (after the thesis,
``/work/shared/thesis/DIGEST.md``), the function that settles it from an
:class:`~crosscheck.evaluate.Evaluation` and the measurements on disk, and, for a claim that
cannot be settled yet, what will make it testable. :func:`settle_claims` runs them all.

A settling function returns ``(measured, verdict)``: what was measured, in words and numbers,
with the criterion, and ``"confirmed"``, ``"refuted"`` or ``"not yet testable"`` (when the
evaluation lacks what it needs); or None when it has nothing at all to go on, in which case
the entry's ``not_yet`` reason is reported.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from scanline.primitives import PRIMITIVES
from scanline.scene import Scene

from .evaluate import TECHNIQUES, Evaluation, Row
from .studies import SPEED_ROUNDS, TIMING_REPEATS, TIMING_SIDE

#: Claim 1/2: a technique "suits" a surface when it is this many dB better than another.
MARGIN_DB = 3.0
#: Claim 1: a planar surface is rendered "fine" at this PSNR (dB) against the true surface.
FINE_PSNR_DB = 30.0
#: Claim 2: Laplacian errors within this fraction of each other are a tie.
MACH_TIE = 0.05
#: Claim 3: "varies little" = the slowest over the fastest at most this (the thesis' own table
#: spans 19 s / 14 s = 1.36 across shading models and 20 s / 18 s = 1.11 across lights).
LITTLE_RATIO = 1.5
#: Claim 4: "about 60-80% more": the transparent over the opaque time within this band on every
#: technique (the thesis' 1.6-1.8, widened by 0.15 either way for "about").
ABOUT_RATIO = (1.45, 1.95)
#: Claim 6: "much faster" = at least this many times faster than Mitsuba at equal error.
MUCH_FASTER = 2.0
#: Primitives whose polygons tessellate a curved surface, and those that are the exact shape.
CURVED = {name for name, primitive in PRIMITIVES.items() if primitive.curved}
PLANAR = {name for name, primitive in PRIMITIVES.items() if not primitive.curved}
NOT_YET_TESTABLE = "not yet testable"

Settle = Callable[[Evaluation, dict], "tuple[str, str] | None"]


@dataclass(frozen=True)
class Claim:
    """One claim of the thesis.

    Attributes
    ----------
    id : int
        The claim's number (1-10, DIGEST.md's order).
    statement : str
        The claim, as the report states it.
    settle : callable or None
        ``settle(evaluation, measured) -> (measured_text, verdict) or None``; None: not
        testable with what the project has.
    not_yet : str
        What would make it testable (shown when ``settle`` is None or returns None).
    """

    id: int
    statement: str
    settle: Settle | None = None
    not_yet: str = ""

    def verdict(self, ev: Evaluation, measured: dict) -> dict:
        """``{"id", "statement", "measured", "verdict"}`` (the ``claims`` of ``metrics.json``)."""
        found = self.settle(ev, measured) if self.settle is not None else None
        if found is None:
            found = (f"not measured here: {self.not_yet}", NOT_YET_TESTABLE)
        text, verdict = found
        return {"id": self.id, "statement": self.statement, "measured": text, "verdict": verdict}


def settle_claims(ev: Evaluation, *, measured: dict | None = None) -> list[dict]:
    """Every claim of :data:`CLAIMS` with what was measured and a verdict, in id order.

    ``measured`` holds the results on disk (:func:`crosscheck.measured.load_measured`): claim
    7 is settled from the drift study of issue 5 when it is there.
    """
    return [CLAIMS[i].verdict(ev, measured or {}) for i in sorted(CLAIMS)]


# --- what the claims read ----------------------------------------------------------------------


def _kinds(scene: Scene) -> set[str]:
    return {(o.primitive or {}).get("kind", "mesh") for o in scene.objects}


def _one_sample(scene: Scene) -> bool:
    """One sample per pixel (no antialiasing), as the one-ray references of claims 1, 2 and 6."""
    m, n = scene.antialias
    return m * n == 1


def _unshadowed(scene: Scene) -> bool:
    """No shadow technique: claims 1, 2 and 6 score shading alone (shadows are claim 9's)."""
    return getattr(scene, "shadows", "none") == "none"


def _plain(scene: Scene) -> bool:
    """A scene claims 1, 2 and 6 read: one sample per pixel and no shadows."""
    return _one_sample(scene) and _unshadowed(scene)


def _has_specular(scene: Scene) -> bool:
    return any(np.any(o.material.ks > 0) for o in scene.objects)


def _pick(rows, sid, technique, reference) -> Row | None:
    for r in rows:
        if (r.scene, r.technique, r.reference) == (sid, technique, reference):
            return r
    return None


# --- the settling functions --------------------------------------------------------------------


def _hard_light_edges(scene: Scene) -> bool:
    """True when a spot has a Warn cone or flaps: a light boundary that can cross a face."""
    return any(light.kind == "spot" and (light.cutoff_deg is not None or light.has_flaps) for light in scene.lights)


def _claim_1(ev: Evaluation, measured: dict) -> tuple[str, str]:
    curved, planar = [], []
    for sid, scene in ev.scenes.items():
        if not _plain(scene):
            continue  # antialiased (claim 8's study) or shadowed (claim 9's) renders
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
        return ("needs a curved and a planar scene with true-surface references",
                      NOT_YET_TESTABLE)  # fmt: skip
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
    return (text, "confirmed" if curved_bad and planar_fine else "refuted")


def _claim_2(ev: Evaluation, measured: dict) -> tuple[str, str]:
    suits, highlights, edged, kinks = [], [], [], []
    for sid, scene in ev.scenes.items():
        if not _kinds(scene) & CURVED or not _plain(scene):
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
        return ("needs curved scenes with specular materials", NOT_YET_TESTABLE)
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
    return (text, "confirmed" if ok_suits and ok_high and ok_mach else "refuted")


def _claim_3(ev: Evaluation, measured: dict) -> tuple[str, str]:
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
        return ("needs the timing sphere (scenes/thesis/timing-sphere.toml) with its "
                      "point light" + (": " + "; ".join(parts) if parts else ""),
                      NOT_YET_TESTABLE)  # fmt: skip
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
    return (text, "confirmed" if max(ratios) <= LITTLE_RATIO else "refuted")


def _claim_4(ev: Evaluation, measured: dict) -> tuple[str, str] | None:
    study = ev.timing.get("transparency")
    if not study:
        return None
    ratios = {t: study[t]["ratio"] for t in TECHNIQUES if t in study}
    lo, hi = ABOUT_RATIO
    text = (
        f"{study['scene']} at {TIMING_SIDE} x {TIMING_SIDE}, opaque against the same sphere with linear kt = 0.5 "
        "(two layers, front and back, on every covered pixel): "
        + ", ".join(f"{t} {study[t]['opaque_ms']:.1f} -> {study[t]['transparent_ms']:.1f} ms "
                    f"(x{r:.2f}, {100 * (r - 1):+.0f}%)" for t, r in ratios.items())
        + f". CPU time of one-thread renders, best of {TIMING_REPEATS} interleaved warm renders each. Criterion: "
        f"transparent/opaque within {lo:g}-{hi:g} on every technique (the thesis' 24/14, 26/16, 34/19 s = "
        "1.71, 1.63, 1.79)."
    )  # fmt: skip
    if not ratios:
        return (text, NOT_YET_TESTABLE)
    inside = all(lo <= r <= hi for r in ratios.values())
    if not inside:
        text += " Here transparency costs " + ("more" if max(ratios.values()) > hi else "less") + " than that."
    return (text, "confirmed" if inside else "refuted")


def _claim_5(ev: Evaluation, measured: dict) -> tuple[str, str] | None:
    from .physical import TIE_DB, WALLS

    study = ev.transparency
    if not study:
        return None
    decisive = study["walls"][WALLS[0]]
    tests = {s: v for s, v in decisive["scenes"].items() if v["curved"] and v["role"] == "test"}
    parts = []
    for wall, st in study["walls"].items():
        parts.append(
            f"{wall} glass (fitted on {study['fit_scene']}: linear kt {_rgb(st['fitted']['linear_kt'])}; "
            f"Kay-Greenberg kt_min {_rgb(st['fitted']['kt_min'])}, kt_max {_rgb(st['fitted']['kt_max'])}, "
            f"p {st['fitted']['kt_power']:g}): "
            + "; ".join(f"{s} ({v['role']}) linear {v['linear_psnr_db']:.1f} vs Kay-Greenberg "
                        f"{v['kay_greenberg_psnr_db']:.1f} dB" for s, v in st["scenes"].items())
        )  # fmt: skip
    text = (
        "PSNR (LDR, dB) of the Phong scanline render against the physical reference (index-matched shells of "
        f"absorbing medium, sigma {_rgb(study['sigma'])} per unit, Beer-Lambert along the ray), with the parameters "
        "fitted on one scene: " + ". ".join(parts) + f". Criterion: on {WALLS[0]} glass (the inner "
        f"surface the object scaled by {1 - study['wall_fraction']:g}: the thesis' drinking glass, fig. 4.6), "
        f"Kay-Greenberg closer than linear (by at least {TIE_DB:g} dB PSNR) on every curved test scene. "
        "Solid glass, thickest through the centre, "
        "is the opposite of Kay-Greenberg's premise; it is shown for contrast, not counted."
    )
    if not tests:
        return (text, NOT_YET_TESTABLE)
    ok = all(v["kay_greenberg_psnr_db"] - v["linear_psnr_db"] >= TIE_DB for v in tests.values())
    return (text, "confirmed" if ok else "refuted")


def _rgb(values) -> str:
    return "(" + ", ".join(f"{float(v):.2f}" for v in values) + ")"


def _claim_6(ev: Evaluation, measured: dict) -> tuple[str, str]:
    items = []
    speed = ev.timing.get("speed", {})
    for sid, rt in ev.raytraced.items():
        p = _pick(ev.rows, sid, "phong", "true-surface")
        if p is None or sid not in speed or not _plain(ev.scenes[sid]):
            continue  # (an antialiased scene's cost: claim 8's study; a shadowed one's: claim 9's section)
        sp = speed[sid]
        items.append((sid, p.psnr_db, rt["metrics"]["psnr_db"], sp["scanline_ms"],
                      sp["mitsuba_ms"], sp["width"], sp["height"]))  # fmt: skip
    if not items:
        return ("needs the thesis scenes with true-surface references and the speed "
                      "study", NOT_YET_TESTABLE)  # fmt: skip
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
    return (text, verdict)


def _claim_7(ev: Evaluation, measured: dict) -> tuple[str, str] | None:
    from .measured import claim_7

    found = claim_7(measured) if measured else None
    return None if found is None else (found["measured"], found["verdict"])


def _claim_8(ev: Evaluation, measured: dict) -> tuple[str, str] | None:
    from .antialias import settle

    return settle(ev.antialias)


def _claim_9(ev: Evaluation, measured: dict) -> tuple[str, str] | None:
    from .shadows import settle

    return settle(ev.shadows)


def _claim_10(ev: Evaluation, measured: dict) -> tuple[str, str] | None:
    from .interpolation import settle

    return settle(ev.interpolation)


# --- the registry ------------------------------------------------------------------------------

CLAIMS: dict[int, Claim] = {
    c.id: c
    for c in (
        Claim(1, "Flat shading is inadequate for curved surfaces made of polygons, fine for planar ones.", _claim_1),
        Claim(
            2, "Gouraud and Phong suit curved surfaces; Phong renders highlights better (less Mach banding).", _claim_2
        ),
        Claim(3, "Render time varies little with the shading model and the light type.", _claim_3),
        Claim(
            4,
            "Transparency costs about 60-80% more time.",
            _claim_4,
            not_yet="needs the timing sphere (scenes/thesis/timing-sphere.toml) and the timing study (issue 11)",
        ),
        Claim(
            5,
            "Non-linear transparency looks more realistic than linear on curved surfaces.",
            _claim_5,
            not_yet="needs the physical-reference study on technique/transparent-spheres and its test scenes "
            "(issue 11)",
        ),
        Claim(6, "The scanline renderer is much faster than ray tracing at satisfactory quality.", _claim_6),
        Claim(
            7,
            "Incremental (coherence-based) calculation risks accumulating error.",
            _claim_7,
            not_yet="issue 5 (numerical stability: stressing the incremental arithmetic)",
        ),
        Claim(
            8,
            "Subpixel antialiasing smooths slanted edges and saves small objects from vanishing, "
            "at a cost that grows with the number of subpixels.",
            _claim_8,
            not_yet="needs the antialiasing scenes (scenes/technique/slanted-edges.toml, slivers.toml) and their "
            "study against the area-coverage reference (crosscheck/antialias.py, issue 10)",
        ),
        Claim(
            9,
            "Silhouette-only shadow volumes miss objects inside transparent shadow casters.",
            _claim_9,
            not_yet="needs the shadow scene technique/shadow-inside-transparent.toml and its study against the "
            "exact-shadows reference (crosscheck/shadows.py, issue 9)",
        ),
        Claim(
            10,
            "Gouraud interpolation misbehaves inside concave polygons; Phong does not fix that.",
            _claim_10,
            not_yet="needs the concave-face scenes (scenes/technique/concave-l.toml, concave-star.toml) and "
            "their study (crosscheck/interpolation.py, issue 13)",
        ),
    )
}
