"""Claim 8: subpixel antialiasing against an area-coverage reference, and what it costs.

The **area-coverage** reference (:func:`area_coverage`) is Mitsuba on the same polygons and
normals as the scanline renderer (the ``same-mesh`` conversion of :mod:`crosscheck.to_mitsuba`)
with a box filter and an exact ``k x k`` grid of centred rays per pixel, no jitter
(:data:`GRID` = 16: a multiple of every ``m`` and ``n`` of :data:`SETTINGS`, and at least 16):
the ``same-mesh`` scene rendered at ``k W x k H`` with one centred ray per pixel, in bands of
rows (:data:`BAND_PIXELS`, to bound Dr.Jit's memory), each band box-downsampled by ``k``
(:func:`downsample`; a band's rays agree with those of one whole render to float32 rounding,
3e-8 on the slanted-edge chart). Each of its samples sits at ``(i + (c + 0.5)/k, j + (r + 0.5)/k)``, the
sample positions of CONVENTIONS.md at ``m = n = k``; the pixel is their mean. What is left
between it and a scanline ``m x n`` render is the antialiasing technique (coverage on a coarser
grid, shading once per polygon and pixel) and the shading technique's own error, which the
study keeps small by rendering Phong. Entries live in the reference cache beside the others
(:mod:`crosscheck.references`: the same key fields, with ``reference = "area-coverage"`` and
the grid), as the downsampled ``W x H`` image.

**Edge pixels** (:func:`edge_mask`): pixels whose ``k x k`` reference samples do not all see
the same surface: the scanline renderer's ``object`` AOV, rendered without antialiasing at the
reference's own ``k W x k H`` sample positions, is not constant over the pixel's block (an
object against the background or against another object). Interior pixels are the rest. The
error is scored on the edge pixels apart from the whole image.

**Small objects** (:func:`small_objects`): faces whose reference footprint covers less than
:data:`SMALL_AREA_PX` pixels of area and that lie over the background alone (every reference
sample of every pixel they touch is that face or the background). One *vanishes* from an image
when none of the pixels it touches differs from the background there by half an 8-bit step
(LDR), though it does in the reference.

The study (:func:`antialias_study`) runs on the scenes of :data:`SCENES` present, at the
evaluation's image size (at most :data:`STUDY_MAX_SIDE` on the longer side), Phong:

- the scanline renderer at each ``m x n`` of :data:`SETTINGS` with the scene's (default)
  subpixel shading, and at 4 x 4 with each of :data:`SHADINGS`; one-thread CPU time, best of
  :data:`ROUNDS` interleaved frames (prepared geometry reused);
- Mitsuba on the same mesh at each of :data:`MITSUBA_SPP` samples per pixel with its own
  jittered stratified sampler, one thread, best warm render;
- Mesa llvmpipe at each of :data:`MSAA` samples (``benchmarks/peers/llvmpipe.py`` in a process
  of its own, one rasteriser thread; only from a checkout, where ``benchmarks/`` is), its
  per-frame median.

Claim 8's verdict (:func:`settle`): subpixel antialiasing *smooths slanted edges* when the
edge-pixel PSNR of the slanted-edge chart rises with every larger square setting and 4 x 4 is
at least :data:`SMOOTHER_DB` above 1 x 1; it *saves small objects from vanishing* when fewer
small objects of the slivers scene vanish at every larger square setting, and no more at 8 x 8
than in Mitsuba's image at the same 64 (jittered) samples per pixel (a face smaller than the
subpixel spacing can fall between the samples of any fixed grid); and its cost *grows with the
number of subpixels* when the time rises (beyond :data:`TIME_TIE`) from each square setting to
the next on every scene.

References
----------
Carpenter, L. (1984). The A-buffer, an antialiased hidden surface method. SIGGRAPH.
Crow, F. C. (1977). The aliasing problem in computer-generated shaded images. CACM 20(11).
"""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from scanline.files import write_atomic
from scanline.pipeline import RenderOptions, render
from scanline.prepare import prepare_scene
from scanline.scene import Scene

from . import locations, metrics, tables
from . import references as refs
from . import to_mitsuba as tm

#: The study's scenes, and what each is for.
SCENES = {
    "technique/slanted-edges": "edges at 32 angles",
    "technique/slivers": "subpixel slivers and tiny triangles",
    "technique/checkerboard": "a checkerboard to the horizon",
    "thesis/spheres-aa": "the thesis spheres",
}
#: The scanline settings (m columns x n rows of subpixels), the square ones in order of m*n.
SETTINGS = ((1, 1), (2, 2), (4, 4), (8, 8), (4, 2))
SQUARE = ((1, 1), (2, 2), (4, 4), (8, 8))
#: Subpixel shading modes compared at 4 x 4 (the scene's default is in the SETTINGS rows).
SHADINGS = ("centre", "centroid", "per-sample")
TECHNIQUE = "phong"
#: Reference samples per pixel side: a multiple of every m and n above, at least 16.
GRID = 16
#: Largest number of rays Mitsuba traces at once for the reference (a band of rows).
BAND_PIXELS = 2048 * 2048
MITSUBA_SPP = (1, 4, 16, 64, 256)
MSAA = (0, 2, 4, 8)
#: Longer image side of the study outside quick reports (the camera's size when smaller).
STUDY_MAX_SIDE = 256
ROUNDS = 7  # interleaved timing rounds of the scanline settings (3 in quick reports)
MITSUBA_REPEATS = 3  # warm Mitsuba renders per sample count (the best is kept)
LLVMPIPE_REPEATS = 20
SMALL_AREA_PX = 2.0  # a face covering less area than this (pixels) is a small object
SMOOTHER_DB = 6.0  # 4 x 4 smooths edges when this much above 1 x 1 on the edge pixels
TIME_TIE = 0.05  # a time within this fraction of the previous setting's does not "grow"
AREA_SCHEMA = 1  # bump when the way the reference is made changes


# --- the reference -------------------------------------------------------------------------------


def downsample(image: np.ndarray, k: int) -> np.ndarray:
    """Box-filter an image by ``k`` on each axis: each output pixel the mean of a ``k x k`` block.

    Parameters
    ----------
    image : (k H, k W, C) or (k H, k W) array
    k : int
        Block side, at least 1; both image sides must be multiples of it.

    Returns
    -------
    (H, W, C) or (H, W) float32 (accumulated in float64)
    """
    image = np.asarray(image)
    if k < 1 or image.shape[0] % k or image.shape[1] % k:
        raise ValueError(f"expected image sides that are multiples of k = {k}, got {image.shape[:2]}")
    h, w = image.shape[0] // k, image.shape[1] // k
    blocks = image.astype(np.float64).reshape(h, k, w, k, *image.shape[2:])
    return blocks.mean(axis=(1, 3)).astype(np.float32)


def area_fields(scene: Scene, *, technique: str, width_px: int, height_px: int, grid: int) -> dict:
    """The cache key fields of an area-coverage reference (see :mod:`crosscheck.references`)."""
    fields_ = refs.reference_fields(
        scene, reference="same-mesh", technique=technique, width_px=width_px, height_px=height_px, seed=0
    )
    return {**fields_, "reference": "area-coverage", "grid": int(grid), "area_schema": AREA_SCHEMA}


def area_coverage(
    scene: Scene,
    *,
    technique: str = TECHNIQUE,
    width_px: int,
    height_px: int,
    grid: int = GRID,
    cache: Path | None = None,
    use_cache: bool = True,
    band_pixels: int = BAND_PIXELS,
) -> refs.Reference:
    """The area-coverage reference of a scene (module docstring), from the cache when valid.

    Returns
    -------
    Reference
        ``rgb`` (H, W, 3) float32 linear; ``meta`` with ``render_ms`` (all bands),
        ``bands`` and ``deterministic`` (the first band rendered again at another seed is
        bit-identical: no jitter).
    """
    fields_ = area_fields(scene, technique=technique, width_px=width_px, height_px=height_px, grid=grid)
    key = refs.key_of(fields_)
    folder = Path(cache) if cache is not None else refs.cache_dir()
    if use_cache and (found := refs.read_entry(folder, key, fields_)) is not None:
        return found
    rgb, meta = render_area_coverage(
        scene, technique=technique, width_px=width_px, height_px=height_px, grid=grid, band_pixels=band_pixels
    )
    meta = {"key": key, "fields": fields_, **meta}
    refs.write_entry(folder, key, rgb, meta)
    return refs.Reference(rgb=rgb, meta={**meta, "cached": False})


def render_area_coverage(
    scene: Scene, *, technique: str, width_px: int, height_px: int, grid: int, band_pixels: int = BAND_PIXELS
) -> tuple[np.ndarray, dict]:
    """Render the reference: the same-mesh scene at ``grid`` times the size, band by band."""
    big_w, big_h = width_px * grid, height_px * grid
    description = tm.scene_dict(scene, reference="same-mesh", shading=technique, width_px=big_w, height_px=big_h)
    rows = max(grid, (band_pixels // big_w) // grid * grid)  # whole pixel rows per band
    out = np.empty((height_px, width_px, 3), np.float32)
    t0 = time.perf_counter()
    deterministic = None
    bands = 0
    for y0 in range(0, big_h, rows):
        h = min(rows, big_h - y0)
        film = {**description["sensor"]["film"], "crop_offset_x": 0, "crop_offset_y": y0,
                "crop_width": big_w, "crop_height": h}  # fmt: skip
        mi_scene = tm.mi().load_dict({**description, "sensor": {**description["sensor"], "film": film}})
        band = tm.render(mi_scene, seed=0)
        if deterministic is None:
            deterministic = bool(np.array_equal(band, tm.render(mi_scene, seed=1)))
        out[y0 // grid : (y0 + h) // grid] = downsample(band, grid)
        bands += 1
    return out, {
        "variant": tm.plugins.VARIANT,
        "render_ms": (time.perf_counter() - t0) * 1e3,
        "bands": bands,
        "deterministic": deterministic,
        "noise_floor": {"deterministic": deterministic},
    }


# --- where the edges are -------------------------------------------------------------------------


def fine_aovs(scene: Scene, *, width_px: int, height_px: int, grid: int = GRID) -> dict[str, np.ndarray]:
    """The ``object`` and ``face`` AOVs at the reference's sample positions (``grid`` times the
    size, no antialiasing): (grid H, grid W) int32 each."""
    options = RenderOptions(
        width_px=width_px * grid, height_px=height_px * grid, shading=TECHNIQUE, aovs=("object", "face"),
        antialias=(1, 1),
    )  # fmt: skip
    frame = render(scene, options)
    return {"object": frame.aovs["object"], "face": frame.aovs["face"]}


def edge_mask(fine_object: np.ndarray, grid: int) -> np.ndarray:
    """(H, W) bool: pixels whose ``grid x grid`` samples of the ``object`` AOV are not all equal.

    Parameters
    ----------
    fine_object : (grid H, grid W) int
        The object AOV at the reference's sample positions (-1 the background).
    """
    h, w = fine_object.shape[0] // grid, fine_object.shape[1] // grid
    blocks = np.asarray(fine_object).reshape(h, grid, w, grid)
    return blocks.min(axis=(1, 3)) != blocks.max(axis=(1, 3))


def small_objects(fine: dict[str, np.ndarray], grid: int, *, small_area_px: float = SMALL_AREA_PX) -> list[np.ndarray]:
    """The pixels (flat indices into the W x H image) of each small object over the background.

    A face is small when fewer than ``small_area_px * grid**2`` reference samples see it; it is
    over the background alone when every sample of every pixel it touches sees it or nothing.
    """
    obj, face = np.asarray(fine["object"]), np.asarray(fine["face"])
    h, w = obj.shape[0] // grid, obj.shape[1] // grid
    key = np.where(obj >= 0, obj.astype(np.int64) * (1 << 32) + face.astype(np.int64), -1)
    rows, cols = np.indices(key.shape)
    pixel = (rows // grid) * w + cols // grid
    hit = key >= 0
    keys, samples = np.unique(key[hit], return_counts=True)
    pairs = np.unique(np.stack([key[hit], pixel[hit]], axis=1), axis=0)  # (face key, pixel) touched
    # a pixel seen by more than one face (or face and something else than background) is shared
    faces_per_pixel = np.bincount(pairs[:, 1], minlength=h * w)
    out = []
    bounds = np.searchsorted(pairs[:, 0], keys, side="left"), np.searchsorted(pairs[:, 0], keys, side="right")
    for k, (lo, hi) in enumerate(zip(*bounds, strict=True)):
        if samples[k] >= small_area_px * grid * grid:
            continue
        touched = pairs[lo:hi, 1]
        if np.all(faces_per_pixel[touched] == 1):
            out.append(touched)
    return out


def vanished(rgb: np.ndarray, background_linear: np.ndarray, objects: list[np.ndarray]) -> int:
    """How many of ``objects`` (pixel index arrays) leave every pixel they touch within half an
    8-bit step of the background (LDR)."""
    shown = _shown(rgb, background_linear)
    return sum(1 for touched in objects if not shown[touched].any())


def _shown(rgb: np.ndarray, background_linear: np.ndarray) -> np.ndarray:
    encoded = metrics.encode_srgb(np.asarray(rgb, np.float64)).reshape(-1, 3)
    back = metrics.encode_srgb(np.asarray(background_linear, np.float64).reshape(1, 3))
    return np.abs(encoded - back).max(axis=1) >= 0.5 * metrics.ONE_LSB


# --- the renders ---------------------------------------------------------------------------------


def setting_name(m: int, n: int, shading: str | None = None) -> str:
    return f"{m}x{n}" + (f" {shading}" if shading else "")


def _scanline_timer(scene: Scene, *, width: int, height: int, antialias, shading: str | None):
    """A callable: one one-thread frame (prepared geometry reused), its CPU time in ms; and the frame."""
    options = RenderOptions(
        width_px=width, height_px=height, shading=TECHNIQUE, threads=1, antialias=antialias,
        antialias_shading=shading,
    )  # fmt: skip
    prepared = prepare_scene(scene, shading=TECHNIQUE)
    frames = [render(scene, options, prepared=prepared)]

    def timer() -> float:
        t0 = time.thread_time()
        frames[0] = render(scene, options, prepared=prepared, out=frames[0])
        return (time.thread_time() - t0) * 1e3

    return timer, frames


def scanline_points(scene: Scene, *, width: int, height: int, rounds: int) -> dict:
    """Every scanline setting's image and best one-thread CPU time: ``{name: (rgb, ms, m, n, shading)}``."""
    from .studies import interleaved_best

    cases = {setting_name(m, n): ((m, n), None) for m, n in SETTINGS}
    cases.update({setting_name(4, 4, s): ((4, 4), s) for s in SHADINGS})
    timers, frames = {}, {}
    for name, (aa, shading) in cases.items():
        timers[name], frames[name] = _scanline_timer(scene, width=width, height=height, antialias=aa, shading=shading)
    best = interleaved_best(timers, rounds=rounds)
    return {
        name: (frames[name][0].rgb.copy(), best[name], aa[0], aa[1], shading) for name, (aa, shading) in cases.items()
    }


def mitsuba_points(scene: Scene, *, width: int, height: int, seed: int = 0) -> dict:
    """Mitsuba on the same mesh at each of :data:`MITSUBA_SPP` (jittered stratified sampler, one
    thread, best of :data:`MITSUBA_REPEATS` warm renders): ``{spp: (rgb, ms)}``."""
    import drjit as dr

    description = tm.scene_dict(scene, reference="same-mesh", shading=TECHNIQUE, width_px=width, height_px=height)
    sampler = {"type": "stratified", "sample_count": 1, "jitter": True}
    mi_scene = tm.mi().load_dict({**description, "sensor": {**description["sensor"], "sampler": sampler}})
    threads = dr.thread_count()
    dr.set_thread_count(1)
    try:
        out = {}
        for spp in MITSUBA_SPP:
            image = tm.mi().render(mi_scene, spp=spp, seed=seed)  # compiles
            times = []
            for r in range(MITSUBA_REPEATS):
                t0 = time.perf_counter()
                np.array(tm.mi().render(mi_scene, spp=spp, seed=seed + 1 + r), dtype=np.float32)
                times.append((time.perf_counter() - t0) * 1e3)
            out[spp] = (np.array(image, dtype=np.float32)[..., :3], min(times))
        return out
    finally:
        dr.set_thread_count(threads)


def llvmpipe_points(scene: Scene, *, width: int, height: int) -> tuple[dict, dict]:
    """llvmpipe at each of :data:`MSAA` (its per-frame median, one thread): ``({samples: (rgb,
    ms)}, {samples: why not})``. The peer runs from the checkout's ``benchmarks/``."""
    root = locations.checkout()
    if root is None or not (root / "benchmarks" / "peers" / "llvmpipe.py").exists():
        return {}, {s: "no checkout with benchmarks/peers (an installed copy)" for s in MSAA}
    if scene.path is None:
        return {}, {s: "the scene has no file for the peer to read" for s in MSAA}
    points, missing = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for samples in MSAA:
            image = Path(tmp) / f"msaa{samples}.npy"
            done = subprocess.run(
                [sys.executable, "-m", "benchmarks.peers.llvmpipe", str(scene.path), "--width", str(width),
                 "--height", str(height), "--shading", TECHNIQUE, "--msaa", str(samples), "--threads", "1",
                 "--repeats", str(LLVMPIPE_REPEATS), "--image", str(image)],
                cwd=root, capture_output=True, text=True, timeout=600, check=False,
            )  # fmt: skip
            if done.returncode != 0:
                lines = done.stderr.strip().splitlines()
                missing[samples] = lines[-1] if lines else f"exit status {done.returncode}"
                continue
            record = json.loads(done.stdout)
            points[samples] = (np.load(image), 1e3 * record["frame"]["median_s"])
    for fewer, more in zip(MSAA[1:], MSAA[2:], strict=False):
        if fewer in points and more in points and np.array_equal(points[fewer][0], points[more][0]):
            del points[fewer]  # the driver rounded the request up (llvmpipe: 2 -> 4)
            missing[fewer] = f"renders the same image as {more}x MSAA (the driver rounds {fewer} samples up)"
    return points, missing


# --- the study -----------------------------------------------------------------------------------


def study_size(scene: Scene, *, quick: bool) -> tuple[int, int]:
    """The study's image size: the evaluation's (:func:`crosscheck.evaluate.image_size`), at
    most :data:`STUDY_MAX_SIDE` on the longer side."""
    from .evaluate import image_size

    w, h = image_size(scene, quick=quick)
    if max(w, h) <= STUDY_MAX_SIDE:
        return w, h
    s = STUDY_MAX_SIDE / max(w, h)
    return max(1, round(w * s)), max(1, round(h * s))


def score(rgb: np.ndarray, reference: np.ndarray, edges: np.ndarray, background, objects) -> dict:
    """One image's numbers against the area-coverage reference (LDR, sRGB-encoded)."""
    whole, whole_max = metrics.masked_psnr(rgb, reference, np.ones(edges.shape, bool))
    edge, edge_max = metrics.masked_psnr(rgb, reference, edges)
    inside, _ = metrics.masked_psnr(rgb, reference, ~edges)
    return {
        "psnr_db": whole, "max_abs": whole_max, "edge_psnr_db": edge, "edge_max_abs": edge_max,
        "interior_psnr_db": inside, "vanished": vanished(rgb, background, objects),
    }  # fmt: skip


def score_scene(scene: Scene, *, width: int, height: int, quick: bool, cache: Path | None = None) -> dict:
    """One scene's rows: every renderer and setting, time and error (see the module docstring)."""
    reference = area_coverage(scene, width_px=width, height_px=height, cache=cache)
    centred = refs.get_reference(scene, reference="same-mesh", technique=TECHNIQUE, width_px=width,
                                 height_px=height, cache=cache)  # fmt: skip
    fine = fine_aovs(scene, width_px=width, height_px=height)
    edges = edge_mask(fine["object"], GRID)
    objects = small_objects(fine, GRID)
    background = scene.camera.background_linear
    shown_in_reference = _shown(reference.rgb, background)
    objects = [o for o in objects if shown_in_reference[o].any()]
    rows = []

    def add(renderer: str, setting: str, rgb, ms: float, **extra) -> None:
        rows.append({"renderer": renderer, "setting": setting, "time_ms": ms,
                     **score(rgb, reference.rgb, edges, background, objects), **extra})  # fmt: skip

    add("mitsuba one centred ray", "1 ray", centred.rgb, math.nan)
    for name, (rgb, ms, m, n, shading) in scanline_points(scene, width=width, height=height,
                                                          rounds=3 if quick else ROUNDS).items():  # fmt: skip
        add("scanline", name, rgb, ms, m=m, n=n, shading=shading or "default")
    for spp, (rgb, ms) in mitsuba_points(scene, width=width, height=height).items():
        add("mitsuba", f"{spp} spp", rgb, ms, spp=spp)
    msaa, missing = llvmpipe_points(scene, width=width, height=height)
    for samples, (rgb, ms) in msaa.items():
        add("llvmpipe", f"{samples}x MSAA" if samples else "no MSAA", rgb, ms, samples=samples)
    return {
        "width": width, "height": height, "pixels": width * height, "edge_pixels": int(np.count_nonzero(edges)),
        "small_objects": len(objects), "reference_ms": float(reference.meta.get("render_ms", math.nan)),
        "reference_cached": bool(reference.meta.get("cached")), "rows": rows,
        "unavailable": {f"llvmpipe {s}x MSAA": why for s, why in missing.items()},
    }  # fmt: skip


def antialias_study(scenes: dict[str, Scene], *, quick: bool, cache: Path | None = None) -> dict:
    """Claim 8's study over the scenes of :data:`SCENES` present: ``{}`` when none is.

    Returns
    -------
    dict
        ``{"grid", "technique", "settings", "edge_rule", "scenes": {id: score_scene(...)}}``;
        each row ``{"renderer", "setting", "time_ms", "psnr_db", "max_abs", "edge_psnr_db",
        "edge_max_abs", "interior_psnr_db", "vanished", ...}`` (LDR, ms).
    """
    present = [sid for sid in SCENES if sid in scenes]
    if not present:
        return {}
    out = {"grid": GRID, "technique": TECHNIQUE, "settings": [setting_name(m, n) for m, n in SETTINGS],
           "edge_rule": "the object AOV at the reference's grid of samples is not constant over the pixel",
           "scenes": {}}  # fmt: skip
    for sid in present:
        width, height = study_size(scenes[sid], quick=quick)
        out["scenes"][sid] = score_scene(scenes[sid], width=width, height=height, quick=quick, cache=cache)
    return out


# --- claim 8 -------------------------------------------------------------------------------------


def _scanline(rows: list[dict], name: str) -> dict | None:
    return next((r for r in rows if r["renderer"] == "scanline" and r["setting"] == name), None)


def cost_slope(ms: list[float]) -> float:
    """Least-squares slope of log(time) against log(m*n) over the square settings (:data:`SQUARE`):
    0 when subpixels cost nothing, 1 when the time is proportional to their number."""
    samples = [m * n for m, n in SQUARE]
    return float(np.polyfit(np.log(samples), np.log(ms), 1)[0])


def settle(study: dict) -> tuple[str, str] | None:
    """Claim 8's measured text and verdict; None without the study or without antialiasing."""
    scenes = study.get("scenes", {})
    square = [setting_name(m, n) for m, n in SQUARE]
    if not scenes or not all(_scanline(s["rows"], q) is not None for s in scenes.values() for q in square):
        return None
    parts, checks = [], {}
    chart = scenes.get("technique/slanted-edges")
    if chart is not None:
        edge = [_scanline(chart["rows"], q)["edge_psnr_db"] for q in square]
        rising = all(b > a for a, b in zip(edge, edge[1:], strict=False))
        checks["smooths slanted edges"] = rising and edge[2] >= edge[0] + SMOOTHER_DB
        parts.append(
            f"slanted-edge chart ({chart['edge_pixels']} edge pixels of {chart['pixels']}), edge-pixel PSNR "
            + ", ".join(f"{q} {v:.1f} dB" for q, v in zip(square, edge, strict=True))
        )
    small = scenes.get("technique/slivers")
    if small is not None and small["small_objects"]:
        lost = [_scanline(small["rows"], q)["vanished"] for q in square]
        same_count = next((r["vanished"] for r in small["rows"] if r["renderer"] == "mitsuba" and r.get("spp") == 64),
                          None)  # fmt: skip
        fewer = all(b < a for a, b in zip(lost, lost[1:], strict=False))
        checks["saves small objects"] = fewer and (same_count is None or lost[3] <= same_count)
        parts.append(
            f"slivers: of {small['small_objects']} small objects (under {SMALL_AREA_PX:g} px^2, over the background) "
            + ", ".join(f"{q} loses {v}" for q, v in zip(square, lost, strict=True))
            + ("" if same_count is None else f" (Mitsuba at 64 jittered samples per pixel: {same_count})")
        )
    grows = []
    for sid, s in scenes.items():
        ms = [_scanline(s["rows"], q)["time_ms"] for q in square]
        grows.append(all(b > a * (1 + TIME_TIE) for a, b in zip(ms, ms[1:], strict=False)))
        parts.append(
            f"{sid} time "
            + ", ".join(f"{q} x{v / ms[0]:.2f}" for q, v in zip(square[1:], ms[1:], strict=True))
            + f" of 1x1 ({ms[0]:.1f} ms; log-log slope against m*n {cost_slope(ms):.2f})"
        )
    checks["cost grows with m*n"] = all(grows)
    text = (
        f"Phong, against the area-coverage reference (Mitsuba, same mesh, {study['grid']}x{study['grid']} centred "
        "rays per pixel, box filter; LDR). " + "; ".join(parts) + ". Criteria: the edge-pixel PSNR of the "
        f"slanted-edge chart rises with every larger square setting, 4x4 at least {SMOOTHER_DB:g} dB above 1x1; "
        "fewer small objects vanish at every larger square setting, and 8x8 loses no more than Mitsuba at the same "
        "64 samples per pixel; the one-thread time rises by more than "
        f"{TIME_TIE:.0%} from each square setting to the next on every scene. "
        + "; ".join(f"{name}: {'holds' if ok else 'does not hold'}" for name, ok in checks.items())
        + "."
    )
    if len(checks) < 3:
        return (text + " (needs the slanted-edge chart and the slivers scene)", "not yet testable")
    return (text, "confirmed" if all(checks.values()) else "refuted")


# --- the report ----------------------------------------------------------------------------------

COLUMNS = (
    "scene", "renderer", "setting", "time (ms)", "PSNR dB", "edge PSNR dB", "edge max", "interior PSNR dB",
    "vanished",
)  # fmt: skip
PLOT_NAME = "antialias-time-error.png"


#: The plot's series: label, renderer, which of its rows, matplotlib style.
SERIES = (
    ("scanline m x m", "scanline", lambda r: r["shading"] == "default" and r["m"] == r["n"], "o-C0"),
    ("scanline m x n", "scanline", lambda r: r["shading"] == "default" and r["m"] != r["n"], "DC0"),
    ("Mitsuba spp", "mitsuba", lambda r: True, "s--C1"),
    ("llvmpipe MSAA", "llvmpipe", lambda r: True, "^:C2"),
)


def _plotted(rows: list[dict], renderer: str, which) -> list[dict]:
    """The renderer's timed points that ``which`` keeps, in order of time."""
    pts = [r for r in rows if r["renderer"] == renderer and which(r)]
    pts = [r for r in pts if math.isfinite(r["time_ms"]) and math.isfinite(r["edge_psnr_db"])]
    return sorted(pts, key=lambda r: r["time_ms"])


def plot(study: dict, path: Path) -> Path:
    """The time-against-error plot: one panel per scene, edge-pixel PSNR against time (log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = study["scenes"]
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 3.8), squeeze=False)
    for ax, (sid, s) in zip(axes[0], scenes.items(), strict=True):
        for label, renderer, which, style in SERIES:
            pts = _plotted(s["rows"], renderer, which)
            if not pts:
                continue
            ax.semilogx([r["time_ms"] for r in pts], [r["edge_psnr_db"] for r in pts], style, label=label)
            for r in pts:
                ax.annotate(r["setting"], (r["time_ms"], r["edge_psnr_db"]), fontsize=7)
        ax.set(title=sid, xlabel="ms per frame (one thread)", ylabel="edge-pixel PSNR dB (LDR)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    write_atomic(path, buffer.getvalue())
    return path


def section(study: dict, *, images: Path | None = None) -> tables.Section | None:
    """The report's section: the table of every row, and (with ``images``) the plot written there."""
    if not study:
        return None
    rows = []
    for sid, s in study["scenes"].items():
        for r in s["rows"]:
            rows.append(
                (sid, r["renderer"], r["setting"], tables.fmt(r["time_ms"]), tables.fmt(r["psnr_db"]),
                 tables.fmt(r["edge_psnr_db"]), tables.fmt(r["edge_max_abs"], 3), tables.fmt(r["interior_psnr_db"]),
                 f"{r['vanished']} of {s['small_objects']}" if s["small_objects"] else "-")
            )  # fmt: skip
    sizes = "; ".join(
        f"{sid} {s['width']}x{s['height']}, {s['edge_pixels']} edge pixels" for sid, s in study["scenes"].items()
    )
    missing = sorted({f"{k} ({v})" for s in study["scenes"].values() for k, v in s["unavailable"].items()})
    blocks: list = [
        f"Claim 8 (crosscheck/antialias.py): each renderer against the area-coverage reference (Mitsuba on the "
        f"same mesh, {study['grid']}x{study['grid']} centred rays per pixel, box filter), {study['technique']} "
        f"shading. Edge pixels: {study['edge_rule']}; interior: the others. Scanline: m x n subpixels (the "
        "scene's subpixel shading; 4x4 also with each mode), one thread, best of interleaved frames; Mitsuba: "
        "jittered stratified samples, one thread, best warm render; llvmpipe: multisampling, one rasteriser "
        "thread, median frame. `mitsuba one centred ray` is the same-mesh reference (no time). Vanished: small "
        f"objects (faces under {SMALL_AREA_PX:g} px^2 over the background) that leave no pixel off the "
        f"background. Sizes: {sizes}.",
        tables.simple_table(COLUMNS, rows),
    ]
    if missing:
        blocks.append("Not measured here: " + "; ".join(missing) + ".")
    if images is not None:
        path = plot(study, Path(images) / PLOT_NAME)
        blocks.append(tables.Figure("Run time against edge-pixel error (antialiasing, claim 8)", path))
    return tables.Section("Antialiasing (claim 8)", blocks)


# --- command line --------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """``python -m crosscheck.antialias [--quick] [SCENE ...]``: the study alone, as Markdown.

    Prints the report's section and claim 8's verdict; with no scene, the scenes of
    :data:`SCENES` in the checkout's ``scenes/``. References come from the usual cache.
    """
    import argparse

    from scanline.commands import run_command
    from scanline.scene import load_scene

    from .evaluate import scene_ids

    parser = argparse.ArgumentParser(prog="python -m crosscheck.antialias", description=main.__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="*", type=Path, help="scene files (default: the study's scenes)")
    parser.add_argument("--quick", action="store_true", help="the quick report's image sizes")
    args = parser.parse_args(argv)

    def work() -> int:
        folder = locations.scenes_folder()
        paths = args.scenes or ([folder / f"{sid}.toml" for sid in SCENES] if folder is not None else [])
        scenes = {sid: load_scene(path) for sid, path in scene_ids(paths).items()}
        study = antialias_study(scenes, quick=args.quick)
        if not study:
            given, wanted = ", ".join(scenes) or "none", ", ".join(SCENES)
            sys.stderr.write(f"crosscheck: error: expected one of the study's scenes ({wanted}), got {given}\n")
            return 2
        print(tables.section_markdown(section(study)), end="")
        verdict = settle(study)
        settled = "not settled (no antialiased render)" if verdict is None else f"{verdict[1]}. {verdict[0]}"
        print(f"\nClaim 8: {settled}")
        return 0

    return run_command("crosscheck", work)


if __name__ == "__main__":
    sys.exit(main())
