"""The renderer's driver (``scanline.render``): the pipeline as a short sequence of named stages.

    prepare -> light table -> cull -> shade (flat faces, Gouraud corners) -> clip & project
            -> edge table -> scan (visibility + per-pixel shading) -> frame

Each stage is a module named after it and exchanges plain data with the next. The
:class:`RenderPlan` decides once per render what the scan has to carry, from the scene's
content, so a scene pays only for what it uses.
"""

from __future__ import annotations

import dataclasses
import math
import time
import weakref
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from . import kernel_cache  # noqa: F401  (first: the kernels' cache stamp, scanline/kernel_cache.py)
from .allocator import keep_freed_buffers
from .camera import View, make_view
from .clip import RasterPolygons, clip_and_project
from .cull import CHUNK, PARALLEL_MIN_ITEMS, cull_faces
from .edges import EDGE_ATTR, EdgeTable, build_edge_table
from .errors import InputError
from .frame import AOV_NAMES, Frame
from .illumination import KAY_GREENBERG, M_TRANSPARENCY, OPAQUE, LightTable, build_light_table
from .interpolation import InterpolationTable, interpolation_table
from .prepare import SHADING_CODES, PreparedScene, prepared_for
from .scan import SHADOW_MAP, SHADOW_VOLUMES, FrameBuffers, ScanParams, ShadowState, Surfaces, scan
from .scene.limits import (
    AA_SHADINGS,
    INTERPOLATIONS,
    MAX_AA_SAMPLES,
    MAX_AA_SIDE,
    MAX_PIXELS,
    MAX_SHADOW_MAP_RESOLUTION,
    MAX_SIDE_PX,
    MIN_SHADOW_MAP_RESOLUTION,
    SHADING_TECHNIQUES,
    SHADOW_TECHNIQUES,
    SPECULAR_MODELS,
    TRANSPARENT_CASTERS,
)
from .scene.model import Scene
from .shade import shade_faces_and_corners, shade_slots
from .shadow_map import ShadowMaps, ShadowMapSettings, build_shadow_maps
from .shadow_volumes import build_shadow_volumes, camera_signs, shadow_light_rows

keep_freed_buffers()  # a frame's large arrays are reused by the next, not faulted in anew

MAX_BAND_HEIGHT = 64  # edges are re-seeded exactly at least this often (bounds drift)
PARALLEL_MIN_PIXELS = 256 * 256  # below this the scan runs on the calling thread


@dataclass(frozen=True)
class RenderOptions:
    """How to render, on top of what the scene file says (None: keep the scene's).

    Attributes
    ----------
    width_px, height_px : int or None
        Image size (the scene camera's when None; the other side keeps the scene's).
    shading : {"flat", "gouraud", "phong"} or None
        Shade every object with this technique.
    specular : {"blinn", "phong"} or None
        Specular model of the whole scene.
    aovs : tuple of str
        Any of ``"depth"``, ``"normal"``, ``"object"``, ``"face"``, and the diagnostic
        ``"coverage"`` (spans covering each pixel centre, all depths).
    threads : int or None
        Threads for the parallel kernels (all cores when None).
    band_height : int or None
        Scanlines per band (from the image height alone when None, so that the thread count
        never changes a pixel).
    transparency : {"on", "off"}
        ``"off"`` renders transparent materials as opaque (for comparison and timing).
    interpolation : {"scanline", "perspective", "mean-value"} or None
        Interpolate every object's attributes so (None: each object's own, see
        :mod:`scanline.interpolation`).
    antialias : (int, int) or None
        ``(m, n)`` subpixels per pixel, m columns by n rows (``(1, 1)``: off; None: the
        scene's ``[render] antialias``).
    antialias_shading : {"centre", "centroid", "per-sample"} or None
        Where an edge pixel's surfaces are shaded (None: the scene's).
    shadows : {"none", "volumes", "map"} or None
        The shadow technique (None: the scene's ``[render] shadows``).
    transparent_casters : {"per-face", "silhouette"} or None
        How transparent casters' volumes are built (None: the scene's).
    shadow_map_resolution : int or None
        Texels per side of each shadow map face (None: the scene's ``[render] shadow_map``).
    """

    width_px: int | None = None
    height_px: int | None = None
    shading: str | None = None
    specular: str | None = None
    aovs: tuple[str, ...] = ()
    threads: int | None = None
    band_height: int | None = None
    transparency: str = "on"
    interpolation: str | None = None
    antialias: tuple[int, int] | None = None
    antialias_shading: str | None = None
    shadows: str | None = None
    transparent_casters: str | None = None
    shadow_map_resolution: int | None = None

    def __post_init__(self) -> None:
        where = "<options>"
        for name in ("width_px", "height_px", "threads", "band_height", "shadow_map_resolution"):
            value = getattr(self, name)  # bool is an int to Python, not to a user
            if value is not None and (isinstance(value, bool) or not isinstance(value, int | np.integer)):
                raise InputError(where, name, f"expected an integer, got {value!r}")
        if isinstance(self.aovs, str):  # "depth" or "depth,normal": one name, or a comma list
            object.__setattr__(self, "aovs", tuple(a.strip() for a in self.aovs.split(",") if a.strip()))
        elif not isinstance(self.aovs, tuple):
            object.__setattr__(self, "aovs", tuple(self.aovs))
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if value is not None and not (1 <= value <= MAX_SIDE_PX):
                raise InputError(where, name, f"expected 1..{MAX_SIDE_PX} pixels, got {value}")
        if self.shading is not None and self.shading not in SHADING_TECHNIQUES:
            raise InputError(where, "shading", f"expected one of {', '.join(SHADING_TECHNIQUES)}, got {self.shading!r}")
        if self.specular is not None and self.specular not in SPECULAR_MODELS:
            raise InputError(where, "specular", f"expected blinn or phong, got {self.specular!r}")
        for aov in self.aovs:
            if aov not in AOV_NAMES:
                raise InputError(where, "aov", f"expected any of {', '.join(AOV_NAMES)}, got {aov!r}")
        if self.threads is not None and self.threads < 1:
            raise InputError(where, "threads", f"expected at least 1, got {self.threads}")
        if self.band_height is not None and self.band_height < 1:
            raise InputError(where, "band_height", f"expected at least 1, got {self.band_height}")
        if self.transparency not in ("on", "off"):
            raise InputError(where, "transparency", f"expected on or off, got {self.transparency!r}")
        if self.antialias is not None:
            aa = tuple(self.antialias) if isinstance(self.antialias, list | tuple) else ()
            sides = len(aa) == 2 and all(_whole(v) and 1 <= v <= MAX_AA_SIDE for v in aa)
            if not sides or aa[0] * aa[1] > MAX_AA_SAMPLES:
                expected = f"expected m x n subpixels, each 1..{MAX_AA_SIDE}, at most {MAX_AA_SAMPLES} in all"
                raise InputError(where, "antialias", f"{expected}, got {self.antialias!r}")
            object.__setattr__(self, "antialias", (int(aa[0]), int(aa[1])))
        if self.antialias_shading is not None and self.antialias_shading not in AA_SHADINGS:
            raise InputError(
                where, "antialias_shading", f"expected one of {', '.join(AA_SHADINGS)}, got {self.antialias_shading!r}"
            )
        if self.shadows is not None and self.shadows not in SHADOW_TECHNIQUES:
            raise InputError(where, "shadows", f"expected one of {', '.join(SHADOW_TECHNIQUES)}, got {self.shadows!r}")
        if self.transparent_casters is not None and self.transparent_casters not in TRANSPARENT_CASTERS:
            raise InputError(
                where, "transparent_casters",
                f"expected one of {', '.join(TRANSPARENT_CASTERS)}, got {self.transparent_casters!r}",
            )  # fmt: skip
        resolution = self.shadow_map_resolution
        if resolution is not None and not (MIN_SHADOW_MAP_RESOLUTION <= resolution <= MAX_SHADOW_MAP_RESOLUTION):
            raise InputError(
                where, "shadow_map_resolution",
                f"expected {MIN_SHADOW_MAP_RESOLUTION}..{MAX_SHADOW_MAP_RESOLUTION} texels, got {resolution}",
            )  # fmt: skip
        if self.interpolation is not None and self.interpolation not in INTERPOLATIONS:
            raise InputError(
                where, "interpolation", f"expected one of {', '.join(INTERPOLATIONS)}, got {self.interpolation!r}"
            )


def _whole(value) -> bool:
    """An integer, and not a bool (which Python counts as one)."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


@dataclass(frozen=True)
class AttributeLayout:
    """The named attribute slots a polygon vertex carries into the scan, 3 columns each.

    ``"rgb"`` is the Gouraud colour (linear RGB), ``"normal"`` the side-flipped world normal
    (Phong objects, and Gouraud objects when the normal AOV is asked for). A polygon reads only
    the slots of its own technique, so slots no polygon reads together share columns: with
    Gouraud and Phong objects and no normal AOV, ``rgb`` and ``normal`` are both columns 0-2.

    Attributes
    ----------
    columns : tuple of (str, int)
        Each slot's name and first attribute column; attribute column ``c`` is edge-row column
        ``EDGE_ATTR + c`` (see :mod:`scanline.edges`).
    width : int
        Attribute columns in all, ``A``.
    """

    columns: tuple[tuple[str, int], ...] = ()
    width: int = 0

    def __post_init__(self) -> None:
        # the scan reads the Gouraud colour at a constant column (scan.RGB_COLUMN)
        assert self.column("rgb") in (-1, 0), "the rgb slot must take the first attribute columns"

    @property
    def slots(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.columns)

    def column(self, name: str) -> int:
        """First attribute column of slot ``name``, or -1 when it is not carried."""
        return dict(self.columns).get(name, -1)

    def edge_column(self, name: str) -> int:
        """First edge-row column of slot ``name``, or -1 when it is not carried."""
        column = self.column(name)
        return EDGE_ATTR + column if column >= 0 else -1


@dataclass(frozen=True)
class RenderPlan:
    """What one render runs, decided from the scene's content before any pixel is touched.

    Attributes
    ----------
    kernel : str
        The scan kernel: ``"opaque"`` (a fragment buffer of one fragment per pixel with a
        full coverage mask) or ``"layers"`` (the nearest opaque fragment and the transparent
        layers in front of it, composited). Either runs the antialiasing pass when
        ``antialias`` is not ``(1, 1)`` (:func:`scanline.scan.antialias_row`), and the shadow
        state when ``shadows`` is not ``"none"``.
    transparent_objects : tuple of int
        The objects whose faces are transparent layers (empty in the opaque kernel).
    layout : AttributeLayout
        What each polygon vertex carries into the scan, interpolated in screen space.
    techniques : tuple of str
        Shading techniques present.
    lights_per_object : tuple of int
        Direct lights evaluated for each object (those that cannot reach it are skipped).
    antialias : (int, int)
        ``(m, n)`` subpixels of the edge pixels; ``(1, 1)``: no antialiasing pass.
    antialias_shading : str
        Where an edge pixel's surfaces are shaded (``"centre"``, ``"centroid"``, ``"per-sample"``).
    antialias_smooth : bool
        Whether an edge across which a mesh's shading is continuous (two faces of one smooth
        object with the same normals at both ends, :func:`~scanline.prepare.smooth_twins`)
        leaves its pixels interior: antialiased, not per-sample, in the opaque kernel
        (docs/design.md, "Smooth edges").
    shadows : str
        The shadow technique that runs: ``"volumes"``, ``"map"``, or ``"none"`` (also when no
        light casts shadows or no object casts or receives them).
    shadow_rows : tuple of int
        The light-table rows of the lights that cast shadows.
    transparent_casters : str
        ``"per-face"`` or ``"silhouette"`` (see :mod:`scanline.shadow_volumes`).
    interpolation : tuple of str
        How each object's attributes are interpolated inside its faces, as the scan runs it:
        ``"scanline"`` for flat objects (nothing to interpolate) and for ``"perspective"``
        under a parallel view (screen-space interpolation is exact there).
    reasons : tuple of str
        One line per decision.
    """

    width_px: int
    height_px: int
    kernel: str
    transparent_objects: tuple[int, ...]
    layout: AttributeLayout
    techniques: tuple[str, ...]
    lights_per_object: tuple[int, ...]
    aovs: tuple[str, ...]
    threads: int
    band_height: int
    interpolation: tuple[str, ...] = ()
    antialias: tuple[int, int] = (1, 1)
    antialias_shading: str = "centroid"
    antialias_smooth: bool = False
    shadows: str = "none"
    shadow_rows: tuple[int, ...] = ()
    transparent_casters: str = "per-face"
    reasons: tuple[str, ...] = field(default=())

    @property
    def mean_value_objects(self) -> tuple[int, ...]:
        return tuple(o for o, mode in enumerate(self.interpolation) if mode == "mean-value")

    @property
    def attributes(self) -> tuple[str, ...]:
        """The layout's slot names."""
        return self.layout.slots

    def explain(self) -> str:
        lines = [
            f"image {self.width_px} x {self.height_px}, kernel {self.kernel!r}, shadows {self.shadows!r}, "
            f"{self.threads} threads, bands of {self.band_height} scanlines",
            "attributes per vertex: " + (", ".join(self.layout.slots) or "none"),
            "AOVs: " + (", ".join(self.aovs) or "none"),
        ]
        return "\n".join(lines + [f"- {reason}" for reason in self.reasons])


def make_plan(scene: Scene, prepared: PreparedScene, options: RenderOptions, lights: LightTable) -> RenderPlan:
    """Decide what the scan carries and which work is skipped, and say why."""
    width = options.width_px or scene.camera.width_px
    height = options.height_px or scene.camera.height_px
    if width * height > MAX_PIXELS:
        raise InputError("<options>", "resolution", f"expected at most {MAX_PIXELS} pixels, got {width * height}")
    names = {code: name for name, code in SHADING_CODES.items()}
    techniques = tuple(sorted({names[int(c)] for c in prepared.object_shading}, key=SHADING_TECHNIQUES.index))
    reasons = []
    columns: list[tuple[str, int]] = []
    how = lights.materials[:, M_TRANSPARENCY]
    layered = tuple(int(o) for o in np.flatnonzero(how != OPAQUE))
    gouraud_code = SHADING_CODES["gouraud"]
    slanted_gouraud = any(how[o] == KAY_GREENBERG and prepared.object_shading[o] == gouraud_code for o in layered)
    gouraud_normal = "gouraud" in techniques and ("normal" in options.aovs or slanted_gouraud)
    if "gouraud" in techniques:
        columns.append(("rgb", 0))
        reasons.append("gouraud objects: the corner colours (rgb) are interpolated along edges and spans")
    if "phong" in techniques or gouraud_normal:
        # a Phong polygon never reads rgb: share its columns unless a Gouraud one reads both
        columns.append(("normal", 3 if gouraud_normal else 0))
        if "phong" in techniques:
            reasons.append("phong objects: the corner normals are interpolated and the model runs per pixel")
        if gouraud_normal:
            why = "normal AOV" if "normal" in options.aovs else "kay-greenberg transparency"
            reasons.append(f"{why} with gouraud objects: their corner normals are interpolated too")
    technique, shadow_rows, shadow_reasons = _shadow_plan(scene, options)
    reasons += shadow_reasons
    if shadow_rows and "gouraud" in techniques:
        columns.append(("shadow", max((c + 3 for _, c in columns), default=0)))
        reasons.append(
            f"shadows with gouraud objects: each shadow light's own corner colour is interpolated too "
            f"({3 * len(shadow_rows)} columns)"
        )
    if not columns:
        reasons.append("only flat objects: no attribute is interpolated along edges or spans")
    if "phong" not in techniques:
        reasons.append("no phong object: the illumination model never runs per pixel")
    interpolation = object_interpolation(scene, prepared, options)
    reasons += _interpolation_reasons(scene, interpolation, options)
    antialias = options.antialias or scene.antialias
    aa_shading = options.antialias_shading or scene.antialias_shading
    aa_smooth = False
    if antialias != (1, 1):
        m, n = antialias
        reasons.append(
            f"antialiasing {m} x {n}: the polygons are also scanned {n} sub-lines per scanline on {m} samples per "
            f"pixel (visibility per sample); a pixel whose samples all see what its centre sees keeps its one "
            f"sample, the others blend their surfaces by their share of the samples, each shaded once "
            f"({aa_shading})"
        )
        smooth_objects = any(t != "flat" for t in techniques)
        aa_smooth = smooth_objects and aa_shading != "per-sample" and not layered
        if aa_smooth:
            reasons.append(
                "antialiasing: a mesh edge whose two faces share their normals (a smooth object's) is not "
                "subdivided: the shading is continuous across it"
            )
        elif smooth_objects:
            why = "per-sample shading" if aa_shading == "per-sample" else "transparent layers"
            reasons.append(f"antialiasing: smooth mesh edges are subdivided too ({why})")
    starts = lights.object_light_start
    per_object = tuple(int(starts[o + 1] - starts[o]) for o in range(len(starts) - 1))
    direct = len(lights.rows)
    for o, count in enumerate(per_object):
        if count < direct:
            reasons.append(
                f"object {scene.objects[o].name!r}: {direct - count} of {direct} lights cannot reach it (skipped)"
            )
    see_through = [obj.name for obj in scene.objects if obj.material.transparent]
    if layered:
        names_list = ", ".join(repr(scene.objects[o].name) for o in layered)
        reasons.append(
            f"transparent objects {names_list}: layers kernel (per pixel the nearest opaque fragment and the "
            "transparent layers in front of it, composited; back faces of these objects are layers, not culled)"
        )
    else:
        if see_through:
            reasons.append(f"transparency off: {', '.join(repr(n) for n in see_through)} rendered opaque")
        reasons.append("opaque kernel: one fragment per pixel with a full coverage mask (no layers, no subpixels)")
    threads = options.threads or nb.config.NUMBA_NUM_THREADS
    if options.threads is None and width * height < PARALLEL_MIN_PIXELS:
        threads = 1
        reasons.append(f"fewer than {PARALLEL_MIN_PIXELS} pixels: one thread (waking another costs more)")
    # from the image alone, so that the thread count never changes a pixel
    band = options.band_height or min(MAX_BAND_HEIGHT, max(4, math.ceil(height / 16)))
    return RenderPlan(
        width_px=width,
        height_px=height,
        kernel="layers" if layered else "opaque",
        transparent_objects=layered,
        layout=AttributeLayout(
            tuple(columns),
            width=max((c + (3 * len(shadow_rows) if name == "shadow" else 3) for name, c in columns), default=0),
        ),
        techniques=techniques,
        lights_per_object=per_object,
        aovs=tuple(a for a in AOV_NAMES if a in options.aovs),
        threads=threads,
        band_height=band,
        interpolation=interpolation,
        antialias=antialias,
        antialias_shading=aa_shading,
        antialias_smooth=aa_smooth,
        shadows=technique,
        shadow_rows=shadow_rows,
        transparent_casters=options.transparent_casters or scene.transparent_casters,
        reasons=tuple(reasons),
    )


def _shadow_plan(scene: Scene, options: RenderOptions) -> tuple[str, tuple[int, ...], list[str]]:
    """The shadow technique that runs, the light-table rows that cast shadows, and why."""
    technique = options.shadows or scene.shadows
    if technique == "none":
        return "none", (), ["shadows none: no shadow pass"]
    reasons = []
    rows = tuple(int(r) for r in shadow_light_rows(scene))
    direct = [light for light in scene.lights if light.kind != "ambient"]
    for r, light in enumerate(direct):
        if not light.shadows:
            why = "no shadow pass (its shadows = false)"
        elif r not in rows:
            why = "no shadow pass (black: it lights nothing)"
        else:
            how = "shadow volumes scanned with the surfaces" if technique == "volumes" else "a shadow map"
            why = f"shadow pass: {how}"
        reasons.append(f"light {r} ({light.kind}): {why}")
    ambient = sum(light.kind == "ambient" for light in scene.lights)
    if ambient:
        reasons.append(f"{ambient} ambient light(s): no shadows (ambient light comes from nowhere)")
    if not any(obj.casts_shadows for obj in scene.objects):
        rows = ()
        reasons.append("no object casts shadows: no shadow pass")
    elif not any(obj.receives_shadows for obj in scene.objects):
        rows = ()
        reasons.append("no object receives shadows: no shadow pass")
    if not rows:
        return "none", (), reasons
    return technique, rows, reasons


def object_interpolation(scene: Scene, prepared: PreparedScene, options: RenderOptions) -> tuple[str, ...]:
    """Each object's interpolation as the scan runs it (see :attr:`RenderPlan.interpolation`)."""
    modes = []
    for o, obj in enumerate(scene.objects):
        mode = options.interpolation or obj.interpolation
        if prepared.object_shading[o] == SHADING_CODES["flat"]:
            mode = "scanline"
        if mode == "perspective" and scene.camera.projection != "perspective":
            mode = "scanline"
        modes.append(mode)
    return tuple(modes)


def _interpolation_reasons(scene: Scene, interpolation: tuple[str, ...], options: RenderOptions) -> list[str]:
    asked = [options.interpolation or obj.interpolation for obj in scene.objects]
    reasons = []
    for mode in ("perspective", "mean-value"):
        names = [repr(scene.objects[o].name) for o, m in enumerate(interpolation) if m == mode]
        if names:
            how = {
                "perspective": "attributes divided by depth at the corners, multiplied back per pixel",
                "mean-value": "mean value coordinates of the face's corners at each pixel's surface point",
            }[mode]
            reasons.append(f"{mode} interpolation for {', '.join(names)}: {how}")
    dropped = [
        repr(scene.objects[o].name) for o, m in enumerate(interpolation) if m == "scanline" and asked[o] != "scanline"
    ]
    if dropped:
        reasons.append(
            f"scanline interpolation kept for {', '.join(dropped)}: flat shading, or perspective under a "
            "parallel view (screen-space interpolation is exact there)"
        )
    return reasons


class _Stopwatch:
    def __init__(self) -> None:
        self.laps: dict[str, float] = {}
        self._last = self._start = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps[name] = (now - self._last) * 1e3
        self._last = now

    def total(self) -> dict[str, float]:
        return {**self.laps, "total": (time.perf_counter() - self._start) * 1e3}


def corner_attributes(
    prepared: PreparedScene, face_side, corner_rgb, layout: AttributeLayout, slot_rgb=None
) -> np.ndarray:
    """What every face corner carries into the scan: (C, A) float64, by the plan's layout.

    The ``"rgb"`` slot holds the Gouraud colour of Gouraud faces, the ``"normal"`` slot the
    side-flipped world normal of Phong faces (and of Gouraud faces when it has columns of its
    own). Corners of dropped and flat faces are zero. The Gouraud colours come from
    ``corner_rgb`` (C, 3), or, given ``slot_rgb`` (:func:`~scanline.shade.shade_slots`), from
    the corners' slots directly: the same values without a per-corner colour array.
    """
    attr = np.empty((len(prepared.n_corner_world), layout.width))
    if layout.width == 0:
        return attr
    by_slot = slot_rgb is not None
    args = (
        prepared.face_start, face_side, prepared.face_object, prepared.object_shading, corner_rgb,
        prepared.corner_slot if by_slot else np.zeros(0, np.int64), slot_rgb if by_slot else np.zeros((0, 2, 3)),
        by_slot, prepared.n_corner_world, layout.column("rgb"), layout.column("normal"), attr,
    )  # fmt: skip
    if len(face_side) < PARALLEL_MIN_ITEMS:
        _corner_attribute_range(0, len(face_side), *args)
    else:
        _corner_attributes_parallel(*args)
    return attr


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _corner_attributes_parallel(
    face_start, face_side, face_object, object_shading, corner_rgb, corner_slot, slot_rgb, by_slot, n_corner, rgb,
    normal, attr,
):  # fmt: skip
    n_faces = len(face_side)
    for chunk in nb.prange((n_faces + CHUNK - 1) // CHUNK):
        _corner_attribute_range(
            chunk * CHUNK, min(n_faces, (chunk + 1) * CHUNK), face_start, face_side, face_object, object_shading,
            corner_rgb, corner_slot, slot_rgb, by_slot, n_corner, rgb, normal, attr,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _corner_attribute_range(
    f0, f1, face_start, face_side, face_object, object_shading, corner_rgb, corner_slot, slot_rgb, by_slot, n_corner,
    rgb, normal, attr,
):  # fmt: skip
    """Every column of the corners of faces ``[f0, f1)`` (``attr`` comes uninitialised)."""
    width = attr.shape[1]
    for f in range(f0, f1):
        side = face_side[f]
        technique = object_shading[face_object[f]] if side != 0 else 0
        back = 1 if side < 0 else 0
        for c in range(face_start[f], face_start[f + 1]):
            for q in range(width):
                attr[c, q] = 0.0
            if technique == 1 and rgb >= 0:
                if by_slot:
                    s = corner_slot[c]
                    r, g, b = slot_rgb[s, back, 0], slot_rgb[s, back, 1], slot_rgb[s, back, 2]
                else:
                    r, g, b = corner_rgb[c, 0], corner_rgb[c, 1], corner_rgb[c, 2]
                attr[c, rgb], attr[c, rgb + 1], attr[c, rgb + 2] = r, g, b
            if (technique == 2 or (technique == 1 and normal != rgb)) and normal >= 0:
                nx, ny, nz = side * n_corner[c, 0], side * n_corner[c, 1], side * n_corner[c, 2]
                attr[c, normal], attr[c, normal + 1], attr[c, normal + 2] = nx, ny, nz


def _frame_buffers(out: Frame | None, plan: RenderPlan) -> FrameBuffers:
    """The scan's output arrays: ``out``'s, or new uninitialised ones (coverage zeroed)."""
    height, width = plan.height_px, plan.width_px
    want = set(plan.aovs)
    ids = bool({"object", "face"} & want)
    shapes = {
        "rgb": (height, width, 3),
        "depth": (height, width) if "depth" in want else (0, 0),
        "normal": (height, width, 3) if "normal" in want else (0, 0, 3),
        "object": (height, width) if ids else (0, 0),
        "face": (height, width) if ids else (0, 0),
    }
    coverage = np.zeros((height, width) if "coverage" in want else (0, 0), np.int32)
    if out is not None:
        reuse = out.buffers if out.buffers is not None else {}
        if {k: v.shape for k, v in reuse.items()} != shapes:
            raise InputError("<options>", "out", "expected a frame of the same size and AOVs to reuse")
        return FrameBuffers(**reuse, coverage=coverage)
    dtypes = {"rgb": np.float32, "depth": np.float32, "normal": np.float32, "object": np.int32, "face": np.int32}
    return FrameBuffers(**{k: np.empty(shape, dtypes[k]) for k, shape in shapes.items()}, coverage=coverage)


@dataclass(frozen=True)
class Geometry:
    """What the stages before the scan produce (plain data, see :func:`build_geometry`)."""

    prepared: PreparedScene
    lights: LightTable
    plan: RenderPlan
    view: View
    object_layered: np.ndarray  # (O,) bool: the objects whose faces are transparent layers
    face_side: np.ndarray
    face_rgb: np.ndarray
    polygons: RasterPolygons
    edges: EdgeTable
    interpolation: InterpolationTable
    subsamples: EdgeTable | None  # antialiasing's finer edge table (None without antialiasing)
    shadow_edges: EdgeTable | None = None  # the shadow volumes' edge table (None without volumes)
    shadows: ShadowState | None = None  # what shading needs to shadow (None without shadows)
    shadow_polygons: int = 0  # shadow polygons after clipping (volumes)


KEEP_PLANS = 8  # the most recent (scene, prepared geometry, options) whose light table, plan and view are kept
_PLANS: list = []  # (weak scene, weak prepared, options, (lights, plan, view)), most recent first


def planned_for(scene: Scene, prepared: PreparedScene, options: RenderOptions) -> tuple[LightTable, RenderPlan, View]:
    """The light table, the plan and the view of a render, made once per scene object, prepared
    geometry and options: a frame loop (the same scene again, as an animation's frames or a
    benchmark's) does not pay the Python work of packing lights and planning every frame (0.3 ms,
    a tenth of a 400 x 400 Phong frame). All three are functions of those three values alone,
    which cannot change under the cache: the scene and the prepared geometry are frozen, with
    read-only arrays (a changed scene is a new object), the options a frozen record compared by
    value; entries go with their scene or prepared geometry (weak references).
    """
    for i, (scene_ref, prepared_ref, kept_options, planned) in enumerate(_PLANS):
        if scene_ref() is scene and prepared_ref() is prepared and kept_options == options:
            if i:
                _PLANS.insert(0, _PLANS.pop(i))
            return planned
    lights = build_light_table(
        scene, prepared, specular=options.specular or scene.specular, transparency=options.transparency == "on"
    )
    plan = make_plan(scene, prepared, options, lights)
    view = make_view(scene.camera, width_px=plan.width_px, height_px=plan.height_px)
    _PLANS[:] = [entry for entry in _PLANS if entry[0]() is not None and entry[1]() is not None][: KEEP_PLANS - 1]
    _PLANS.insert(0, (weakref.ref(scene), weakref.ref(prepared), options, (lights, plan, view)))
    return lights, plan, view


def build_geometry(
    scene: Scene,
    options: RenderOptions,
    *,
    prepared: PreparedScene | None = None,
    shade: bool = True,
    clock: _Stopwatch | None = None,
) -> Geometry:
    """Every stage up to the scan: prepare, light table, plan, cull, shade, clip, edge table.

    ``shade=False`` (what ``scanline info`` needs: counts) evaluates no colour and carries no
    attribute: the same polygons and edges, none of the illumination work.
    """
    clock = clock or _Stopwatch()
    # prepare: objects to world space, face and corner normals
    if prepared is None:
        prepared = prepared_for(scene, shading=options.shading)
    clock.lap("prepare")
    lights, plan, view = planned_for(scene, prepared, options)
    clock.lap("plan")

    # cull: back faces of closed objects
    object_layered = np.zeros(len(prepared.object_shading), bool)
    object_layered[list(plan.transparent_objects)] = True
    face_side = cull_faces(prepared, view, two_sided=object_layered)
    clock.lap("cull")

    # shade what is evaluated before the scan: flat faces, Gouraud corners
    layout = plan.layout if shade else AttributeLayout()
    any_gouraud = shade and "gouraud" in plan.techniques
    # a Gouraud slot (a vertex and its normal) is evaluated once and read by its corners
    by_slot = any_gouraud and len(prepared.corner_slot) == len(prepared.corner_vertex)
    face_rgb, corner_rgb = shade_faces_and_corners(
        face_side, prepared.face_object, prepared.object_shading, prepared.face_start,
        prepared.corner_vertex, prepared.p_world, prepared.n_face_world,
        prepared.p_centroid_world, prepared.n_corner_world, view.eye_world, view.forward_world,
        view.perspective, lights, flat=shade and "flat" in plan.techniques, gouraud=any_gouraud and not by_slot,
    )  # fmt: skip
    slot_rgb = None
    if by_slot:
        slot_rgb = shade_slots(
            face_side, prepared.face_object, prepared.object_shading, prepared.face_start, prepared.corner_vertex,
            prepared.p_world, prepared.n_corner_world, prepared.corner_slot, prepared.slot_corner,
            prepared.slot_face, view.eye_world, view.forward_world, view.perspective, lights,
            parallel=len(face_side) >= PARALLEL_MIN_ITEMS,
        )  # fmt: skip
    attr = corner_attributes(prepared, face_side, corner_rgb, layout, slot_rgb)
    n_shadow = len(plan.shadow_rows)
    face_light_rgb = np.zeros((0, 3 * n_shadow))
    if plan.shadow_rows and shade:
        # shadows: each shadow light's own term, which the scan removes where the light is blocked
        face_light_rgb, corner_light_rgb = _shadow_light_terms(prepared, face_side, view, lights, plan)
        column = layout.column("shadow")
        if column >= 0:
            gouraud = (face_side != 0) & (prepared.object_shading[prepared.face_object] == SHADING_CODES["gouraud"])
            corners = np.repeat(gouraud, np.diff(prepared.face_start))
            attr[corners, column : column + 3 * n_shadow] = corner_light_rgb[corners]
    clock.lap("shade vertices")

    # clip against the view volume, project to raster space
    modes = plan.interpolation if shade else ("scanline",) * len(plan.interpolation)
    interpolation = interpolation_table(
        modes, prepared.face_object, prepared.face_start, prepared.corner_vertex, prepared.p_world,
        prepared.n_face_world, attr,
    )  # fmt: skip
    polygons = clip_and_project(
        face_side, prepared.face_start, prepared.corner_vertex, prepared.p_world, attr, view,
        interpolation.face_over_depth(prepared.face_object), sub_rows=plan.antialias[1],
    )  # fmt: skip
    clock.lap("clip")

    # the Y-bucket of edges, split into bands
    edges = build_edge_table(polygons, height_px=plan.height_px, band_height=plan.band_height)
    subsamples = None
    if plan.antialias != (1, 1) and shade:
        # antialiasing: the same polygons in a raster m x n times finer, bands on the same lines
        m, n = plan.antialias
        finer = dataclasses.replace(polygons, x_raster=polygons.x_raster * m, y_raster=polygons.y_raster * n)
        flag = smooth_edge_flags(prepared, face_side, polygons) if plan.antialias_smooth else None
        subsamples = build_edge_table(
            finer, height_px=plan.height_px * n, band_height=plan.band_height * n, edge_flag=flag
        )  # fmt: skip
    clock.lap("edge table")
    shadow_edges, shadows, shadow_polygons = None, None, 0
    if plan.shadows != "none":
        shadow_edges, shadows, shadow_polygons = _shadow_stage(
            scene, prepared, lights, plan, view, options, face_light_rgb
        )
        clock.lap("shadows")
    return Geometry(
        prepared, lights, plan, view, object_layered, face_side, face_rgb, polygons, edges, interpolation, subsamples,
        shadow_edges, shadows, shadow_polygons,
    )  # fmt: skip


def smooth_edge_flags(prepared: PreparedScene, face_side: np.ndarray, polygons: RasterPolygons) -> np.ndarray:
    """Per raster polygon vertex, 1.0 where the polygon's edge from it to its next vertex is
    smooth this frame, else 0.0 (``build_edge_table``'s ``edge_flag``).

    Smooth: a corner edge with a twin face (:attr:`~scanline.prepare.PreparedScene.corner_twin`)
    that is seen from the same side and has a polygon this frame. A culled twin makes the edge
    a silhouette; a twin dropped by the clip stage (no area, or no sub-line) leaves a smooth
    edge nothing to continue into. A clipped polygon's vertices are no longer its face's
    corners: its edges count as not smooth (its pixels are subdivided as before, only slower).
    """
    flag = np.empty(polygons.poly_start[-1])  # (one per polygon vertex)
    _smooth_flags(
        polygons.poly_start, polygons.poly_face, polygons.poly_clipped, prepared.face_start, prepared.corner_twin,
        face_side, flag,
    )  # fmt: skip
    return flag


@nb.njit(cache=True, error_model="numpy")
def _smooth_flags(poly_start, poly_face, poly_clipped, face_start, corner_twin, face_side, flag):
    """:func:`smooth_edge_flags` into ``flag`` (one pass over the polygons' vertices, after one
    that marks the faces with a polygon this frame)."""
    present = np.zeros(len(face_side), np.bool_)
    for p in range(len(poly_face)):
        present[poly_face[p]] = True
    for p in range(len(poly_face)):
        face = poly_face[p]
        first, corner = poly_start[p], face_start[face]
        side = face_side[face]
        # the polygon is its whole face: its vertices are the face's corners, in order
        whole = not poly_clipped[p] and poly_start[p + 1] - first == face_start[face + 1] - corner and side != 0
        for v in range(first, poly_start[p + 1]):
            twin = corner_twin[corner + v - first] if whole else -1
            flag[v] = 1.0 if twin >= 0 and face_side[twin] == side and present[twin] else 0.0


def _shadow_light_terms(prepared: PreparedScene, face_side, view: View, lights: LightTable, plan: RenderPlan):
    """Each shadow light's own term: at flat faces' barycentres (F, 3 S) and at Gouraud corners
    (C, 3 S), evaluated as the shade stage evaluates the whole model (a light table with that
    light alone and no ambient light)."""
    n_faces, n_corners = len(face_side), len(prepared.corner_vertex)
    flat, gouraud = "flat" in plan.techniques, "gouraud" in plan.techniques
    face_terms = np.zeros((n_faces if flat else 0, 3 * len(plan.shadow_rows)))
    corner_terms = np.zeros((n_corners if gouraud else 0, 3 * len(plan.shadow_rows)))
    if not (flat or gouraud):
        return face_terms, corner_terms
    starts = lights.object_light_start
    for s, row in enumerate(plan.shadow_rows):
        reach = [row in lights.object_light[starts[o] : starts[o + 1]] for o in range(len(starts) - 1)]
        alone = lights._replace(
            ambient=np.zeros(3),
            object_light_start=np.concatenate([[0], np.cumsum(reach)]).astype(np.int64),
            object_light=np.full(int(sum(reach)), row, np.int64),
        )
        face_rgb, corner_rgb = shade_faces_and_corners(
            face_side, prepared.face_object, prepared.object_shading, prepared.face_start,
            prepared.corner_vertex, prepared.p_world, prepared.n_face_world,
            prepared.p_centroid_world, prepared.n_corner_world, view.eye_world, view.forward_world,
            view.perspective, alone, flat=flat, gouraud=gouraud, corner_slot=prepared.corner_slot,
            slot_corner=prepared.slot_corner, slot_face=prepared.slot_face,
        )  # fmt: skip
        if flat:
            face_terms[:, 3 * s : 3 * s + 3] = face_rgb
        if gouraud:
            corner_terms[:, 3 * s : 3 * s + 3] = corner_rgb
    return face_terms, corner_terms


def _shadow_stage(
    scene: Scene, prepared: PreparedScene, lights: LightTable, plan: RenderPlan, view: View, options, face_light_rgb
):
    """The shadow state of the scan: for volumes, the shadow polygons clipped, projected and put
    in their own edge table (:mod:`scanline.shadow_volumes`); for maps, the maps."""
    rows = np.array(plan.shadow_rows, np.int64)
    receives = np.array([obj.receives_shadows for obj in scene.objects], np.bool_)
    gouraud_column = plan.layout.edge_column("shadow")
    empty_maps = ShadowMaps.empty()
    if plan.shadows == "volumes":
        volumes = build_shadow_volumes(scene, prepared, lights, rows, transparent_casters=plan.transparent_casters)
        raster = clip_and_project(
            np.ones(volumes.count, np.int8), volumes.poly_start, volumes.poly_vertex, volumes.points,
            np.zeros((len(volumes.poly_vertex), 0)), view,
        )  # fmt: skip
        source = raster.poly_face
        signs = camera_signs(volumes, view.eye_world, view.forward_world, view.perspective)[source]
        edges = build_edge_table(raster, height_px=plan.height_px, band_height=plan.band_height)
        state = ShadowState(
            SHADOW_VOLUMES, rows, receives, face_light_rgb, gouraud_column, volumes.light[source].copy(),
            np.ascontiguousarray(volumes.weight[source] * signs[:, None]), volumes.cap_face[source].copy(),
            signs < 0, *empty_maps,
        )  # fmt: skip
        return edges, state, raster.count
    direct = [light for light in scene.lights if light.kind != "ambient"]
    settings = ShadowMapSettings(
        resolution=options.shadow_map_resolution or scene.shadow_map.resolution, bias=scene.shadow_map.bias,
        filter=scene.shadow_map.filter, pcf_taps=scene.shadow_map.pcf_taps,
    )  # fmt: skip
    maps = build_shadow_maps(
        scene, [direct[r] for r in rows], settings, casters=[obj.casts_shadows for obj in scene.objects]
    )
    no_polygons = (np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0, np.int64), np.zeros(0, np.bool_))
    state = ShadowState(SHADOW_MAP, rows, receives, face_light_rgb, gouraud_column, *no_polygons, *maps)
    return None, state, 0


def render(
    scene: Scene,
    options: RenderOptions | None = None,
    *,
    prepared: PreparedScene | None = None,
    out: Frame | None = None,
) -> Frame:
    """Render a scene with the scanline Z-buffer.

    Parameters
    ----------
    scene : Scene
        From :func:`scanline.load_scene`.
    options : RenderOptions, optional
    prepared : PreparedScene, optional
        The output of :func:`~scanline.prepare.prepare_scene` for this scene and shading
        override. Without it the prepare stage runs once per scene object and shading
        (:func:`~scanline.prepare.prepared_for`): rendering the same scene again skips it.
    out : Frame, optional
        A frame of an earlier render with the same size and AOVs: its arrays are overwritten
        (every pixel) instead of allocating new ones, as a real-time loop reuses its
        framebuffer. The returned frame shares them.

    Returns
    -------
    Frame
        Linear RGB (H, W, 3) float32 and the AOVs asked for.
    """
    options = options or RenderOptions()
    clock = _Stopwatch()
    if options.threads is not None:
        nb.set_num_threads(min(options.threads, nb.config.NUMBA_NUM_THREADS))
    else:
        nb.set_num_threads(nb.config.NUMBA_NUM_THREADS)
    g = build_geometry(scene, options, prepared=prepared, clock=clock)
    plan, prepared = g.plan, g.prepared

    # scan: visibility and per-pixel shading, band by band
    buffers = _frame_buffers(out, plan)  # the scan writes every pixel
    surfaces = Surfaces(
        poly_face=g.polygons.poly_face, face_object=prepared.face_object, face_side=g.face_side,
        n_face=prepared.n_face_world, face_rgb=g.face_rgb, object_shading=prepared.object_shading,
        object_layered=g.object_layered,
        **({"face_start": prepared.face_start, "corner_twin": prepared.corner_twin} if plan.antialias_smooth else {}),
    )  # fmt: skip
    params = ScanParams(
        band_height=plan.band_height, n_threads=plan.threads, n_polys=max(g.polygons.count, 1),
        normal_column=plan.layout.edge_column("normal"), fragments_per_pixel=1,
        layer_pool=4 * plan.width_px if plan.transparent_objects else None, samples_per_pixel=1,
        background=scene.camera.background_linear, aa_columns=plan.antialias[0], aa_rows=plan.antialias[1],
        aa_shading=AA_SHADINGS.index(plan.antialias_shading),
        aa_smooth_column=EDGE_ATTR + plan.layout.width if plan.antialias_smooth else -1,
    )  # fmt: skip
    scan(
        g.edges, surfaces, g.lights, g.view.as_array(), params, buffers,
        g.interpolation.object_mode, g.interpolation.corners, g.subsamples, g.shadow_edges, g.shadows,
    )  # fmt: skip
    clock.lap("scan")

    want = set(plan.aovs)
    aovs = {name: getattr(buffers, name) for name in ("depth", "normal", "object", "coverage") if name in want}
    if "face" in want:
        face = buffers.face
        local = prepared.face_local if len(prepared.face_local) else np.full(1, -1)  # no faces: -1 everywhere
        aovs["face"] = np.where(face >= 0, local[np.maximum(face, 0)], -1).astype(np.int32)
    reuse = {name: getattr(buffers, name) for name in ("rgb", "depth", "normal", "object", "face")}
    return Frame(rgb=buffers.rgb, aovs=aovs, plan=plan, timings_ms=clock.total(), buffers=reuse)


def describe(scene: Scene, options: RenderOptions | None = None) -> str:
    """What ``scanline info`` prints: the scene's contents and the plan of a render.

    Runs the stages before the scan (:func:`build_geometry`) to count what the scan would
    see; shades and scans nothing.
    """
    options = options or RenderOptions()
    g = build_geometry(scene, options, shade=False)
    prepared, plan, polygons, edges = g.prepared, g.plan, g.polygons, g.edges

    camera = scene.camera
    lens = (
        f"fov {camera.fov_deg:g} deg" if camera.projection == "perspective" else f"view height {camera.view_height:g}"
    )
    lines = [
        f"scene {scene.path}",
        f"camera {camera.projection}, {lens}, eye {camera.eye.tolist()} -> {camera.look_at.tolist()}",
        f"objects {len(scene.objects)}:",
    ]
    for o, obj in enumerate(scene.objects):
        source = obj.primitive["kind"] if obj.primitive else "mesh"
        technique = options.shading or obj.shading
        lines.append(
            f"  [{o}] {obj.name!r}: {source}, {len(obj.mesh.points)} points, {obj.mesh.face_count} faces, "
            f"{obj.mesh.edge_count} edges, {technique}, {plan.interpolation[o]} interpolation, "
            f"{'closed' if obj.closed else 'open'}"
        )
    lines.append(f"lights {len(scene.lights)}:")
    for light in scene.lights:
        extra = ""
        if light.kind in ("point", "spot"):
            extra = f" at {light.position.tolist()}, attenuation {light.attenuation.tolist()}"
        if light.kind == "spot":
            flaps = "yes" if light.has_flaps else "no"
            extra += f", exponent {light.exponent:g}, cutoff {light.cutoff_deg} deg, flaps {flaps}"
        if light.kind == "directional":
            extra = f" along {light.direction.tolist()}"
        lines.append(f"  {light.kind}: intensity {light.intensity.tolist()}{extra}")
    kept = int(np.count_nonzero(g.face_side))
    lines += [
        f"faces {prepared.face_count}, kept after culling {kept}, polygons after clipping {polygons.count} "
        f"(those that cross a scanline{' or sub-line' if plan.antialias[1] > 1 else ''} centre)",
        f"scan edges {edges.count} (bucket entries {len(edges.line_edge)})",
        *(
            [f"shadow polygons after clipping {g.shadow_polygons}, shadow edges {g.shadow_edges.count}"]
            if g.shadow_edges is not None
            else []
        ),
        "plan:",
        *("  " + line for line in plan.explain().splitlines()),
    ]
    return "\n".join(lines)
