"""Rendering and scoring: every scene x technique x reference kind, one :class:`Row` each.

:func:`evaluate` renders each scene with the scanline renderer for every technique
(``flat``, ``gouraud``, ``phong``, overriding the scene's own), fetches the Mitsuba references
(:mod:`crosscheck.references`) and scores each pair (:mod:`crosscheck.metrics`); with the
timing studies (:mod:`crosscheck.studies`) it gives the :class:`Evaluation` that the claims
(:mod:`crosscheck.claims`) and the report (:mod:`crosscheck.report`) read.

Where coplanar faces of different materials overlap, the reference's choice between them is
arbitrary (:mod:`crosscheck.ties`): the scene gets a note and each of its rows a note with
the PSNR without those pixels.

Metrics ``psnr_db``, ``ssim``, ``flip_ldr``, ``max_abs`` and ``frac_over_1_255`` are LDR
(sRGB-encoded, clipped). Times are milliseconds of wall clock: ``scanline_ms`` the best of
several warm renders (Numba kernels compiled), ``mitsuba_ms`` Mitsuba's scene load plus its
best warm render.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scanline.errors import InputError
from scanline.scene import Scene, load_scene

from . import figures, locations, metrics, ties
from . import references as refs
from . import to_mitsuba as tm

TECHNIQUES = ("flat", "gouraud", "phong")
#: Longer image side of ``--quick`` reports (the shorter keeps the aspect ratio).
QUICK_SIDE = 128
#: Warm renders timed per scanline image (the best is kept); ``--quick`` takes 3.
REPEATS = 15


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
    notes: tuple[str, ...] = ()  # what the scores cannot show (ties.py), beside the row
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
        return {k: json_number(getattr(self, k)) for k in self.SCHEMA}


@dataclass
class Evaluation:
    """Everything the report shows."""

    rows: list[Row]
    scenes: dict[str, Scene]
    quick: bool
    raytraced: dict = field(default_factory=dict)  # scene -> Mitsuba same-mesh vs true surface
    timing: dict = field(default_factory=dict)  # claims 3 and 4's study
    transparency: dict = field(default_factory=dict)  # claim 5's study (crosscheck.physical)
    interpolation: dict = field(default_factory=dict)  # claim 10's study (crosscheck.interpolation)
    antialias: dict = field(default_factory=dict)  # claim 8's study (crosscheck.antialias)
    shadows: dict = field(default_factory=dict)  # claim 9's study (crosscheck.shadows)
    notes: list[str] = field(default_factory=list)



def json_number(v):
    """A float for JSON: non-finite values as the strings ``"inf"``, ``"-inf"``, ``"nan"``."""
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def discover_scenes(root: Path | None = None) -> list[Path]:
    """The thesis scenes, then the technique scenes (``root/thesis``, ``root/technique``).

    ``root`` is the checkout's ``scenes/`` by default (:func:`crosscheck.locations.scenes_folder`,
    whatever the working directory); outside a checkout there is none and the list is empty.
    """
    root = locations.scenes_folder() if root is None else root
    if root is None:
        return []
    out: list[Path] = []
    for sub in ("thesis", "technique"):
        out += sorted((root / sub).glob("*.toml"))
    return out


def scene_id(path: Path) -> str:
    """``thesis/spheres`` for ``scenes/thesis/spheres.toml``."""
    return f"{Path(path).parent.name}/{Path(path).stem}"


def scene_ids(paths: list[Path]) -> dict[str, Path]:
    """Each scene's :func:`scene_id` and its file, in order; ids must be unique.

    The id names a scene's rows, its images and its anchors in the report, so two files with
    one id (``a/s/x.toml`` and ``b/s/x.toml``) would overwrite each other: that is an
    :class:`~scanline.errors.InputError`, never a silent choice. The same file named twice
    counts once.
    """
    out: dict[str, Path] = {}
    for path in paths:
        sid = scene_id(path)
        if sid in out and Path(out[sid]).resolve() != Path(path).resolve():
            raise InputError(
                path, "",
                f"expected scenes with distinct ids (folder/name): {sid!r} is also the id of "
                f"{out[sid]}; rename one, or report them separately",
            )  # fmt: skip
        out.setdefault(sid, path)
    return out


def image_size(scene: Scene, *, quick: bool) -> tuple[int, int]:
    """(width, height): the camera's, or at most :data:`QUICK_SIDE` on the longer side."""
    w, h = scene.camera.width_px, scene.camera.height_px
    if not quick or max(w, h) <= QUICK_SIDE:
        return w, h
    s = QUICK_SIDE / max(w, h)
    return max(1, round(w * s)), max(1, round(h * s))


def render_scanline(scene: Scene, *, technique: str, width: int, height: int, repeats: int, shadows: str | None = None):
    """The scanline frame (with its ``object`` AOV) and the best of ``repeats`` warm times (ms).

    ``shadows`` overrides the scene's shadow technique (``RenderOptions.shadows``; None: the
    scene's). The best, not the mean: other processes share the cores, and they only ever add time.
    """
    import scanline

    options = scanline.RenderOptions(width_px=width, height_px=height, shading=technique, shadows=shadows)
    # the first call may compile kernels; it also gives the coverage (object AOV)
    first = scanline.render(
        scene, scanline.RenderOptions(width_px=width, height_px=height, shading=technique,
                                      shadows=shadows, aovs=("object",))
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

    scenes = {sid: load_scene(p) for sid, p in scene_ids(paths).items()}
    rows: list[Row] = []
    raytraced: dict = {}
    repeats = 3 if quick else REPEATS
    work = [(sid, t) for sid in scenes for t in TECHNIQUES]
    bar = tqdm(work, desc="crosscheck", unit="render", disable=not progress, file=sys.stderr)
    true_refs: dict[str, refs.Reference | None] = {}
    same_phong: dict[str, refs.Reference] = {}
    tied: dict[str, ties.Ties] = {}
    notes = []
    for sid, technique in bar:
        bar.set_postfix_str(f"{sid} {technique}")
        scene = scenes[sid]
        width, height = image_size(scene, quick=quick)
        frame, scanline_ms = render_scanline(scene, technique=technique, width=width, height=height, repeats=repeats)
        if sid not in tied:
            tied[sid] = ties.coplanar_ties(scene, width=width, height=height)
            if tie_note := ties.scene_note(tied[sid]):
                notes.append(f"{sid}: {tie_note}")
        if sid not in true_refs:
            try:
                true_refs[sid] = refs.get_reference(
                    scene, reference="true-surface", technique=None, width_px=width,
                    height_px=height, cache=cache,
                )  # fmt: skip
            except tm.NoTrueSurface as error:
                true_refs[sid] = None
                notes.append(f"{sid}: no true-surface reference ({error})")
        # same-mesh, or on a scene rendered with shadows the same mesh with exact shadows
        same_kind = tm.reference_kinds(scene)[0]
        same = refs.get_reference(
            scene, reference=same_kind, technique=technique, width_px=width, height_px=height,
            cache=cache,
        )  # fmt: skip
        if technique == "phong":
            same_phong[sid] = same
        for kind, ref in ((same_kind, same), ("true-surface", true_refs[sid])):
            if ref is None:
                continue
            rows.append(_row(sid, scene, technique, kind, frame, ref, scanline_ms, tied[sid]))
    for sid, same in same_phong.items():
        true = true_refs.get(sid)
        if true is not None:
            m = metrics.compare(same.rgb, true.rgb)
            raytraced[sid] = {"metrics": m.as_dict(), "mitsuba_ms": same.meta["mitsuba_ms"]}
    from . import physical

    transparency = physical.transparency_study(scenes, quick=quick)
    from . import interpolation

    interpolation_study = interpolation.interpolation_study(scenes, quick=quick)
    from . import antialias

    antialias_study = antialias.antialias_study(scenes, quick=quick, cache=cache)
    from . import shadows

    shadow_study = shadows.shadow_study(scenes, quick=quick, cache=cache)
    timing = {}
    if timing_study:
        from . import studies  # here: studies reads this module's sizes and techniques

        timing = studies.timing_study(scenes)
        timing["speed"] = studies.speed_study(scenes, quick=quick)
    return Evaluation(
        rows, scenes, quick, raytraced=raytraced, timing=timing, transparency=transparency,
        interpolation=interpolation_study, antialias=antialias_study, shadows=shadow_study, notes=notes,
    )  # fmt: skip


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
    shadows: str | None = None,
) -> Row:
    """One row: the scanline render (or ``frame``, e.g. a deliberately broken one) scored
    against one reference kind; ``shadows`` renders with that shadow technique instead of the
    scene's (``"map"`` against ``exact-shadows``). Raises :class:`~crosscheck.to_mitsuba.NoTrueSurface`."""
    scanline_ms = math.nan
    if frame is None:
        frame, scanline_ms = render_scanline(
            scene, technique=technique, width=width, height=height, repeats=repeats, shadows=shadows
        )
    ref = refs.get_reference(
        scene, reference=reference, technique=technique, width_px=width, height_px=height,
        cache=cache,
    )  # fmt: skip
    tied = ties.coplanar_ties(scene, width=width, height=height)
    return _row(scene_name, scene, technique, reference, frame, ref, scanline_ms, tied)


def interior_mask(scene: Scene, frame, reference_rgb: np.ndarray) -> np.ndarray:
    """Pixels inside the silhouettes of both images, one pixel in from any edge of either.

    The scanline coverage is its ``object`` AOV; Mitsuba's is every pixel that is not exactly
    the background colour (a shaded surface equals it only by coincidence).
    """
    covered = frame.aovs["object"] >= 0
    background = scene.camera.background_linear.astype(np.float32)
    hit = np.any(reference_rgb != background, axis=-1)
    return metrics.erode(covered, pixels=1) & metrics.erode(hit, pixels=1)


def _row(sid, scene, technique, kind, frame, ref: refs.Reference, scanline_ms: float, tied: ties.Ties) -> Row:
    rgb = frame.rgb
    m = metrics.compare(rgb, ref.rgb)
    notes = ()
    if ties.worth_a_note(tied):
        untied_psnr, _ = metrics.masked_psnr(rgb, ref.rgb, ~tied.mask)
        notes = (ties.row_note(tied, untied_psnr),)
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
        noise_floor=ref.meta.get("noise_floor", {}), notes=notes, variant=ref.meta.get("variant", ""),
        cached=bool(ref.meta.get("cached")),
        triptych_png=figures.triptych(rgb, ref.rgb),
        heat_max=figures.heat_scale(metrics.difference_map(rgb, ref.rgb)),
        images={"scanline": rgb, "mitsuba": ref.rgb},
    )  # fmt: skip
