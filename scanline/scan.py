"""Scan stage: Myers' scanline Z-buffer over bands of scanlines, with per-pixel shading.

For every scanline of a band (thesis figs. 3.6, 5.9, 5.12), one phase each:

1. :func:`enter_edges`: edges entering the line join the active edge list (LAA), seeded
   exactly, in the x order their bucket was sorted in;
2. :func:`sort_active`: the list is kept sorted by x: the carried-over edges by insertion sort
   (one pass when coherence holds; only edges that crossed move), then the entering ones
   merged in;
3. :func:`pair_spans`: walking the list, each polygon's crossings pair up into spans
   (even-odd: concave polygons give several spans on one line);
4. :func:`resolve_visibility`: the spans are resolved into the line's fragment buffer; pixel
   ``i`` belongs to a span ``[x_l, x_r)`` when ``x_l <= i + 0.5 < x_r`` (the left half of the
   top-left fill rule). The opaque buffer keeps the nearest fragment; depths equal to within
   ``DEPTH_TIE`` (relative) go to the lower face index, so z-fighting of coplanar faces is
   deterministic and independent of thread count and band height;
5. :func:`shade_line`: each pixel's fragments are shaded once: flat colour, Gouraud colour
   interpolated along the span, or the Phong normal interpolated and the model evaluated at
   the pixel's exact surface point (on the pixel's camera ray, at its depth);
6. :func:`advance_active`: active edges step to the next line by their increments
   (coherence), and ended edges drop.

The kernels take a few records (NamedTuples of arrays, built in Python, passed whole and
unpacked once per band or scanline, never inside a pixel loop): the :class:`EdgeTable`, the
:class:`Surfaces` the polygons are made of, the :class:`~scanline.illumination.LightTable`,
the packed view (``camera.V_*`` offsets), the :class:`ScanParams` and the
:class:`FrameBuffers` they write. Per band they own the :class:`ActiveEdges`, the line's
:class:`Spans` and its :class:`Fragments`: the one visibility record per pixel (depth, span,
coverage mask), in the spirit of Carpenter's A-buffer. ``docs/design.md`` says how layers,
subpixel coverage and shadow volumes use it.

References
----------
Myers, A. J. (1975). An efficient visible surface program. Ohio State University, CGRG.
Carpenter, L. (1984). The A-buffer, an antialiased hidden surface method. SIGGRAPH.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

from . import kernel_cache  # noqa: F401  (first: the kernels' cache stamp, scanline/kernel_cache.py)
from .camera import (
    V_CAMERA_FROM_WORLD,
    V_EYE,
    V_FORWARD,
    V_HEIGHT,
    V_INV_X_SCALE,
    V_INV_Y_SCALE,
    V_PERSPECTIVE,
    V_WIDTH,
    V_WORLD_FROM_CAMERA,
)
from .edges import EDGE_ATTR, EDGE_FIRST, EDGE_LAST, EDGE_POLY, EDGE_X, EDGE_Z, EdgeTable
from .illumination import (
    KAY_GREENBERG,
    M_KT_MAX,
    M_KT_MIN,
    M_KT_POWER,
    M_TRANSPARENCY,
    RUN_B,
    RUN_CHUNK,
    RUN_DEPTH,
    RUN_G,
    RUN_NX,
    RUN_NY,
    RUN_NZ,
    RUN_PX,
    RUN_PY,
    RUN_PZ,
    RUN_R,
    RUN_SCRATCH,
    RUN_VX,
    RUN_VY,
    RUN_VZ,
    illuminate,
    illuminate_run,
    light_term,
    power,
)
from .shadow_map import map_visibility

DEPTH_TIE = 1e-10  # relative depth-key difference below which two surfaces tie
RGB_COLUMN = EDGE_ATTR  # the Gouraud colour's edge-row column: always the first attribute slot
# (a constant: read at a runtime column, the colour costs 5% more per Gouraud frame)
FLAT, GOURAUD, PHONG = 0, 1, 2  # object_shading codes (prepare.SHADING_CODES)
AA_CENTRE, AA_CENTROID, AA_PER_SAMPLE = 0, 1, 2  # ScanParams.aa_shading (scene.limits.AA_SHADINGS' order)
MAX_SAMPLES = 64  # m x n subpixels at most
SCANLINE, PERSPECTIVE, MEAN_VALUE = 0, 1, 2  # object_mode codes (scene.limits.INTERPOLATIONS' order)
SHADOW_VOLUMES, SHADOW_MAP = 1, 2  # ShadowState.technique
BLOCKED = 0.5  # an opaque depth-fail count beyond this (it is a whole number) blocks the light


class CornerFrames(NamedTuple):
    """The faces of mean-value objects, for interpolating at a pixel from their corners.

    Each face gets an orthonormal frame in its plane (origin at its first corner), in which
    its corners have 2D coordinates; a pixel's surface point is expressed in the same frame
    and the corner attributes are weighted by its mean value coordinates. A similarity of the
    face's own geometry: nothing of the screen enters, so the result does not move when the
    camera rolls.

    Attributes
    ----------
    face_start : (F + 1,) int64
        Face ``f`` has corners ``face_start[f]:face_start[f + 1]`` (the prepared faces').
    face_frame : (F, 9) float64
        World origin, then unit axes u and w of the face's plane; all zero where the face is
        not interpolated so (or is degenerate): its span values are kept.
    corner_uv : (C, 2) float64
        Every corner in its face's frame.
    corner_attr : (C, A) float64
        The attributes at every corner (attribute column ``c`` is edge-row column
        ``EDGE_ATTR + c``), as the clip stage receives them.
    max_corners : int
        The most corners of one face (sizes the scratch).
    weight : (max_corners, MV_COLUMNS) float64
        Scratch of :func:`mean_value_weights`; each band of the scan takes a copy of the record
        with a scratch of its own (:func:`band_corners`), so the shading kernels, which run
        without reference counting, allocate nothing.
    """

    face_start: np.ndarray
    face_frame: np.ndarray
    corner_uv: np.ndarray
    corner_attr: np.ndarray
    max_corners: int
    weight: np.ndarray


class Surfaces(NamedTuple):
    """What the scanned polygons are: their faces, objects and pre-scan shading.

    Attributes
    ----------
    poly_face : (P,) int64
        The prepared face of every raster polygon.
    face_object : (F,) int64
    face_side : (F,) int8
        +1 front, -1 seen from behind (open objects), 0 dropped.
    n_face : (F, 3) float64
        Newell face normals, world space.
    face_rgb : (F, 3) or (0, 3) float64
        Flat colours, linear RGB (empty when no object is flat).
    object_shading : (O,) int64
        FLAT, GOURAUD or PHONG.
    object_layered : (O,) bool
        True where the object's faces are transparent layers (the ``"layers"`` kernel); all
        False in the opaque kernel.
    face_start : (F + 1,) int64, corner_twin : (C,) int64
        Antialiasing's smooth edges (``ScanParams.aa_smooth_column`` >= 0): each face's corners,
        and per corner the face that continues the surface smoothly across the edge to the next
        corner, or -1 (:attr:`scanline.prepare.PreparedScene.corner_twin`). Empty otherwise.
    """

    poly_face: np.ndarray
    face_object: np.ndarray
    face_side: np.ndarray
    n_face: np.ndarray
    face_rgb: np.ndarray
    object_shading: np.ndarray
    object_layered: np.ndarray
    face_start: np.ndarray = np.zeros(1, np.int64)
    corner_twin: np.ndarray = np.zeros(0, np.int64)


class ShadowState(NamedTuple):
    """What the shading step needs to shadow a fragment (``scan``'s ``shadows``; None without shadows).

    ``S`` shadow lights. The volumes technique scans the shadow polygons of
    :mod:`scanline.shadow_volumes` (``scan``'s ``shadow_edges``; per raster polygon its light,
    its camera-signed weight, and whether it is a front cap, of which face); the map technique
    looks the point up in :mod:`scanline.shadow_map`'s maps (``map_*``; zero-length for volumes).

    Attributes
    ----------
    technique : int
        SHADOW_VOLUMES or SHADOW_MAP.
    light_row : (S,) int64
        The light-table row of each shadow light.
    receives : (O,) bool
        Objects that shadows fall on.
    face_light_rgb : (F, 3 S) float64
        Flat faces: each shadow light's own term at the barycentre ((0, 3 S) with no flat object).
    gouraud_column : int
        Edge-row column of shadow light 0's own Gouraud colour (light ``s`` at ``+ 3 s``); -1
        with no Gouraud object.
    poly_light : (P,) int64
    poly_weight : (P, 4) float64
        What the polygon adds behind a point: its sign from the camera (+1 facing away, -1
        facing it) times its count and its ``log kt`` (r, g, b).
    poly_cap_face : (P,) int64
        The face a front cap is (-1: a side or a back cap).
    poly_cap_front : (P,) bool
        The polygon faces the camera.
    map_depth, map_camera, map_light_first, map_light_kind, map_params
        The map technique's arrays (:func:`scanline.shadow_map.map_visibility`).
    """

    technique: int
    light_row: np.ndarray
    receives: np.ndarray
    face_light_rgb: np.ndarray
    gouraud_column: int
    poly_light: np.ndarray
    poly_weight: np.ndarray
    poly_cap_face: np.ndarray
    poly_cap_front: np.ndarray
    map_depth: np.ndarray
    map_camera: np.ndarray
    map_light_first: np.ndarray
    map_light_kind: np.ndarray
    map_params: np.ndarray


class ScanParams(NamedTuple):
    """How the scan runs and where the attributes sit in an edge row.

    Attributes
    ----------
    band_height : int
        Scanlines per band (the unit of parallel work and of exact re-seeding).
    n_threads : int
    n_polys : int
        Raster polygons (at least 1: sizes the open-crossing table).
    normal_column : int
        Edge-row column of the interpolated normal (Phong objects, and Gouraud objects when
        the normal AOV is asked for); -1 when not carried. (The Gouraud colour, when carried,
        is always at ``RGB_COLUMN``.)
    fragments_per_pixel : int
        ``K``, the depth of the fragment buffer's base (opaque) layer: 1.
    layer_pool : int or None
        The layers kernel: the pool entries each band starts with (grown when a line needs
        more). None: the opaque kernel, compiled without any layer code (its type, not its
        value, selects the kernel: see :func:`new_layers`).
    samples_per_pixel : int
        Coverage masks per fragment: 1 (the pixel centre) keeps none, every fragment covers its
        whole pixel; up to 64 would give each fragment a mask of that many bits. The renderer
        passes 1: antialiasing resolves its samples on a finer raster instead (``aa_*``).
    background : (3,) float64
        Linear RGB where nothing is seen.
    aa_columns, aa_rows : int
        Antialiasing's ``m`` x ``n`` subpixel samples (1, 1: off; the scan's ``subsamples``
        edge table is then None).
    aa_shading : int
        AA_CENTRE, AA_CENTROID or AA_PER_SAMPLE: where an edge pixel's surfaces are shaded.
    aa_smooth_column : int
        The ``subsamples`` edge rows' column that is 1.0 on a smooth edge (the shading continuous
        across it: :func:`_mark_and_represent` does not subdivide its pixels), or -1: every
        edge subdivides.
    """

    band_height: int
    n_threads: int
    n_polys: int
    normal_column: int
    fragments_per_pixel: int
    layer_pool: int | None
    samples_per_pixel: int
    background: np.ndarray
    aa_columns: int = 1
    aa_rows: int = 1
    aa_shading: int = 1
    aa_smooth_column: int = -1


class FrameBuffers(NamedTuple):
    """What the scan writes, (H, W, ...) each; an AOV not asked for is a zero-length array.

    Attributes
    ----------
    rgb : (H, W, 3) float32
        Linear RGB; every pixel written.
    depth : (H, W) or (0, 0) float32
        Camera-space depth, 0 on background.
    normal : (H, W, 3) or (0, 0, 3) float32
        Unit shading normal in camera space, 0 on background.
    object, face : (H, W) or (0, 0) int32
        Object and prepared-face index, -1 on background.
    coverage : (H, W) or (0, 0) int32
        Diagnostic, accumulated (must come zeroed): spans covering each pixel centre, all depths.
    """

    rgb: np.ndarray
    depth: np.ndarray
    normal: np.ndarray
    object: np.ndarray
    face: np.ndarray
    coverage: np.ndarray


class ActiveEdges(NamedTuple):
    """The active edge list of a band (capacity: the band's bucket entries).

    ``edge[a]`` is the edge in slot ``a``, ``row[a]`` its current x, depth key and attributes
    (the columns of :class:`~scanline.edges.EdgeTable` rows); ``tmp_*`` are merge scratch.
    """

    edge: np.ndarray
    row: np.ndarray
    tmp_edge: np.ndarray
    tmp_row: np.ndarray


class Spans(NamedTuple):
    """The spans of one scanline: polygon, left and right edge rows, 1 / width (0 if empty).

    ``layer`` (S,) int64 and ``layer_key`` (S,) float64 are the layered kernel's scratch: the
    transparent spans of the line and their depth keys at mid-span (zero-length otherwise).
    """

    poly: np.ndarray
    left: np.ndarray
    right: np.ndarray
    inv_width: np.ndarray
    layer: np.ndarray
    layer_key: np.ndarray


class Fragments(NamedTuple):
    """The line's visibility record: per pixel a base fragment and the layers in front of it.

    Attributes
    ----------
    depth : (K, W) float64
        Depth key of the base (nearest opaque) fragment (fragment ``k`` of pixel ``i`` at
        ``[k, i]``: with K = 1 the buffer is one contiguous line, as fast as a plain line
        buffer).
    span : (K, W) int64
        The span (of :class:`Spans`) it comes from.
    mask : (K, W) or (0, W) uint64
        Subpixel coverage, one bit per sample; (0, W) with one sample per pixel: every
        fragment covers its whole pixel.
    count : (W,) int64
        Base fragments held per pixel (0: nothing opaque, the background is the base).
    run : (RUN_SCRATCH,) float64, run_index : (2, RUN_CHUNK) int64
        The band's scratch for :func:`shade_phong_line`: a chunk of pixels in structure of
        arrays (rows ``RUN_*``), and their pixel and face.
    """

    depth: np.ndarray
    span: np.ndarray
    mask: np.ndarray
    count: np.ndarray
    run: np.ndarray
    run_index: np.ndarray


class Layers(NamedTuple):
    """The layers kernel's part of the visibility record: transparent layers in front of the
    base, per pixel a list sorted nearest first, drawn from the band's pool.

    Attributes
    ----------
    head : (W,) int64
        Per pixel the nearest layer, an index into the pool (-1: none).
    depth, span, next : (P,) float64, int64, int64
        The pool: depth key, span (of :class:`Spans`), and the next layer behind (-1: the
        last).
    """

    head: np.ndarray
    depth: np.ndarray
    span: np.ndarray
    next: np.ndarray


class ShadowLine(NamedTuple):
    """A band's shadow scratch (the volumes technique's active edges and spans, per line).

    Attributes
    ----------
    active : ActiveEdges
        The shadow polygons' active edge list.
    open_slot : (P,) int64
        :func:`pair_spans`' scratch for the shadow polygons.
    spans : Spans
        The line's shadow spans; ``n_spans[0]`` of them.
    acc : (S, 4, W) float64
        Per light and pixel, the base fragment's: volumes, the depth-fail sums behind it (count,
        log kt r, g, b; zero where no shadow span lies); maps, its transmission (columns 0-2).
    total : (S, 4) float64, through : (S, 3) float64
        One fragment's sums and transmission (layers, antialiasing samples).
    x_scale : float
        Raster x of the shadow spans per shaded pixel's x (1; ``1 / m`` for antialiasing samples).
    buffered : bool
        The bases' transmission is in ``acc`` (the main pass); False: every fragment is looked up.
    touched : (2,) int64
        The pixels ``[touched[0], touched[1])`` of ``acc`` the line's shadow spans wrote (zeroed
        again at the next line: a line pays for its shadow spans' pixels, not for its width).
    held : (W,) float64
        The bases' depth keys, +inf where nothing is seen.
    marked : (W,) bool
        The pixels a shadow span covers (the others are lit by every shadow light).
    """

    active: ActiveEdges
    open_slot: np.ndarray
    spans: Spans
    n_spans: np.ndarray
    acc: np.ndarray
    total: np.ndarray
    through: np.ndarray
    x_scale: float
    buffered: bool
    touched: np.ndarray
    held: np.ndarray
    marked: np.ndarray


def new_layers(width, pool, old=None):
    """A band's :class:`Layers` of ``pool`` entries (None when ``pool`` is None: the opaque
    kernel). Numba picks the implementation by the type of ``pool``, so the opaque kernel's
    functions receive None and compile without the layer code."""
    raise NotImplementedError  # only called from compiled code: see _new_layers


@overload(new_layers, jit_options={"cache": True})
def _new_layers(width, pool, old=None):
    if isinstance(pool, types.NoneType):
        return lambda width, pool, old=None: None

    def make(width, pool, old=None):
        head = np.full(width, -1, np.int64) if old is None else old.head
        return Layers(head, np.empty(pool), np.empty(pool, np.int64), np.empty(pool, np.int64))

    return make


def band_corners(corners):
    """A band's :class:`CornerFrames`: the same faces with a scratch of its own (None stays None)."""
    raise NotImplementedError  # only called from compiled code: see _band_corners


@overload(band_corners, jit_options={"cache": True})
def _band_corners(corners):
    if isinstance(corners, types.NoneType):
        return lambda corners: None

    def make(corners):
        return CornerFrames(
            corners.face_start, corners.face_frame, corners.corner_uv, corners.corner_attr, corners.max_corners,
            np.empty_like(corners.weight),
        )  # fmt: skip

    return make


def scan(
    edges: EdgeTable,
    surfaces: Surfaces,
    lights,
    view: np.ndarray,
    params: ScanParams,
    out: FrameBuffers,
    object_mode: np.ndarray | None = None,
    corners: CornerFrames | None = None,
    subsamples: EdgeTable | None = None,
    shadow_edges: EdgeTable | None = None,
    shadows: ShadowState | None = None,
):
    """Resolve visibility and shade every pixel of the image, band by band.

    ``object_mode`` (O,) int64: each object's SCANLINE, PERSPECTIVE (its polygons' attributes
    arrive divided by depth: the Gouraud colour is multiplied back) or MEAN_VALUE (its faces in
    ``corners``, a :class:`CornerFrames`). Each is None when no object needs it: the kernel then
    compiles without that code, the argument's type selecting it as for the layers (two
    arguments, not one record: a record nested in another cannot cross Numba's parallel loop,
    and the perspective-only kernel stays free of the mean-value code).

    ``subsamples``: antialiasing's edge table, the same polygons in a raster ``m`` x ``n`` times
    finer (``params.aa_columns``, ``aa_rows``), walked alongside (:func:`antialias_row`); None
    without antialiasing.

    ``shadows``: a :class:`ShadowState` (None without shadows: the kernel compiles without any
    shadow code); ``shadow_edges`` the shadow polygons' edge table for the volumes technique,
    walked on the same scanlines by the same phases (None for shadow maps).

    Every pixel of ``out.rgb`` and of the AOVs asked for is written, so they may come
    uninitialised or hold a previous frame; ``out.coverage`` accumulates and must come
    zeroed. Runs on ``params.n_threads`` threads (on the calling thread alone when 1: no
    thread wake-up for small images).
    """
    kernel = scan_bands if params.n_threads > 1 else scan_bands_serial
    kernel(edges, surfaces, lights, view, params, out, object_mode, corners, subsamples, shadow_edges, shadows)


@nb.njit(cache=True, error_model="numpy", parallel=True)
def scan_bands(edges, surfaces, lights, view, params, out, object_mode, corners, subsamples, shadow_edges, shadows):
    """:func:`scan` on ``params.n_threads`` threads: worker ``w`` takes every ``n``-th band."""
    n_workers = min(params.n_threads, _band_count(out.rgb.shape[0], params.band_height))
    for worker in nb.prange(n_workers):
        _scan_worker(
            worker, n_workers, edges, surfaces, lights, view, params, out, object_mode, corners, subsamples,
            shadow_edges, shadows,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def scan_bands_serial(
    edges, surfaces, lights, view, params, out, object_mode, corners, subsamples, shadow_edges, shadows
):
    """:func:`scan` on the calling thread."""
    n_workers = min(params.n_threads, _band_count(out.rgb.shape[0], params.band_height))
    for worker in range(n_workers):
        _scan_worker(
            worker, n_workers, edges, surfaces, lights, view, params, out, object_mode, corners, subsamples,
            shadow_edges, shadows,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy", inline="always")
def _band_count(height, band_height):
    return (height + band_height - 1) // band_height


@nb.njit(cache=True, error_model="numpy")
def _scan_worker(
    worker,
    n_workers,
    edges,
    surfaces,
    lights,
    view,
    params,
    out,
    object_mode,
    corners,
    subsamples,
    shadow_edges,
    shadows,
):
    """Worker ``worker`` of ``n_workers`` scans every ``n_workers``-th band."""
    height = out.rgb.shape[0]
    band_height = params.band_height
    # the open-crossing table is reused from band to band: every line closes all it opens
    open_slot = np.full(params.n_polys, -1, np.int64)
    for band in range(worker, _band_count(height, band_height), n_workers):
        line_begin = band * band_height
        line_end = min(height, line_begin + band_height)
        _scan_band(
            line_begin,
            line_end,
            open_slot,
            edges,
            surfaces,
            lights,
            view,
            params,
            out,
            object_mode,
            corners,
            subsamples,
            shadow_edges,
            shadows,
        )


@nb.njit(cache=True, error_model="numpy")
def _scan_band(
    line_begin, line_end, open_slot, edges, surfaces, lights, view, params, out, object_mode, corners, subsamples,
    shadow_edges, shadows,
):  # fmt: skip
    """Scanlines ``[line_begin, line_end)``: the band's scratch, then its lines (:func:`band_lines`)."""
    width = out.rgb.shape[1]
    n_columns = edges.rows.shape[1] // 2  # (start | step)
    capacity = edges.line_start[line_end] - edges.line_start[line_begin]
    active = ActiveEdges(
        np.empty(capacity, np.int64), np.empty((capacity, n_columns)),
        np.empty(capacity, np.int64), np.empty((capacity, n_columns)),
    )  # fmt: skip
    span_cap = capacity // 2 + 1
    layer_cap = span_cap if params.layer_pool is not None else 0
    spans = Spans(
        np.empty(span_cap, np.int64), np.empty((span_cap, n_columns)), np.empty((span_cap, n_columns)),
        np.empty(span_cap), np.empty(layer_cap, np.int64), np.empty(layer_cap),
    )  # fmt: skip
    k = params.fragments_per_pixel
    mask_rows = k if params.samples_per_pixel > 1 else 0
    fragments = Fragments(
        np.empty((k, width)), np.empty((k, width), np.int64), np.empty((mask_rows, width), np.uint64),
        np.zeros(width, np.int64), np.empty(RUN_SCRATCH), np.empty((2, RUN_CHUNK), np.int64),
    )  # fmt: skip
    layers = new_layers(width, params.layer_pool)
    shadow = new_shadow_line(shadows, shadow_edges, line_begin, line_end, width)
    corners = band_corners(corners)  # (the shading kernels allocate nothing: a scratch per band)
    if subsamples is None:
        rows = None
    else:
        n_sub_columns = subsamples.rows.shape[1] // 2  # (with antialiasing's smooth-edge column)
        rows = sample_rows(line_begin, line_end, width, n_sub_columns, subsamples, layers, view, params, out)
    band_lines(
        line_begin, line_end, open_slot, edges, surfaces, lights, view, params, out, object_mode, corners,
        subsamples, shadow_edges, shadows, active, spans, fragments, layers, shadow, rows,
    )  # fmt: skip


def band_lines(
    line_begin, line_end, open_slot, edges, surfaces, lights, view, params, out, object_mode, corners, subsamples,
    shadow_edges, shadows, active, spans, fragments, layers, shadow, rows,
):  # fmt: skip
    """The six phases on each line of a band, on its scratch: :func:`_opaque_band_lines` (no
    reference counting) in the opaque kernel, ``layers`` None, chosen by its type as
    :func:`new_layers` is; else :func:`_layered_band_lines`."""
    raise NotImplementedError  # only called from compiled code: see _band_lines


@overload(band_lines, jit_options={"cache": True})
def _band_lines(
    line_begin, line_end, open_slot, edges, surfaces, lights, view, params, out, object_mode, corners, subsamples,
    shadow_edges, shadows, active, spans, fragments, layers, shadow, rows,
):  # fmt: skip
    if isinstance(layers, types.NoneType):

        def opaque(
            line_begin, line_end, open_slot, edges, surfaces, lights, view, params, out, object_mode, corners,
            subsamples, shadow_edges, shadows, active, spans, fragments, layers, shadow, rows,
        ):  # fmt: skip
            _opaque_band_lines(
                line_begin, line_end, open_slot, edges, surfaces, lights, view, params, out, object_mode, corners,
                subsamples, shadow_edges, shadows, active, spans, fragments, layers, shadow, rows,
            )  # fmt: skip

        return opaque

    def layered(
        line_begin, line_end, open_slot, edges, surfaces, lights, view, params, out, object_mode, corners,
        subsamples, shadow_edges, shadows, active, spans, fragments, layers, shadow, rows,
    ):  # fmt: skip
        _layered_band_lines(
            line_begin, line_end, open_slot, edges, surfaces, lights, view, params, out, object_mode, corners,
            subsamples, shadow_edges, shadows, active, spans, fragments, layers, shadow, rows,
        )  # fmt: skip

    return layered


def _band_lines_kernel(counted):
    """The line loop of a band, with reference counting (``counted`` True: the layers kernel,
    whose layer pools and antialiasing rows may grow) or without (the opaque kernel, which
    allocates nothing per line).

    Why two: a kernel with reference counting counts every array it takes out of a record, or
    hands to a call, up and down (an atomic add each) inside its loop, at every line. Measured
    on the timing sphere (Phong, 400 x 400, 4x4 antialiasing, one thread), some 15 such atomics
    per line were 6.5% of the frame: each waits for the line's stores to drain (the aliased
    frame's time did not move).
    """

    @nb.njit(cache=True, error_model="numpy", _nrt=counted)
    def band_lines_kernel(
        line_begin, line_end, open_slot, edges, surfaces, lights, view, params, out, object_mode, corners,
        subsamples, shadow_edges, shadows, active, spans, fragments, layers, shadow, rows,
    ):  # fmt: skip
        width = out.rgb.shape[1]
        n_active = 0
        n_sub = 0
        n_shadow = 0
        for j in range(line_begin, line_end):
            n_old = n_active
            n_active = enter_edges(j, edges, active, n_active)  # 1.
            n_active_before = n_active
            if shadow_edges is not None:  # the shadow polygons' edges: the same phases 1 and 2
                n_shadow_old = n_shadow
                n_shadow = enter_edges(j, shadow_edges, shadow.active, n_shadow)
                sort_active(shadow.active, n_shadow_old, n_shadow)
            if n_active == 0:
                _clear_line(j, params.background, out)
            else:
                sort_active(active, n_old, n_active)  # 2.
                n_spans = pair_spans(edges.ints[:, EDGE_POLY], active, n_active, open_slot, spans)  # 3.
                resolve_visibility(j, spans, n_spans, surfaces, fragments, out.coverage)  # 4. the bases
                if counted:  # 4. the layers (none in the opaque kernel)
                    n_layers, needed = layer_spans(spans, n_spans, surfaces, width, layers)
                    layers = _grown(width, layers, needed)
                    place_layers(spans, n_layers, surfaces.poly_face, fragments, layers)
                if shadows is not None:  # 4. the bases' shadow state
                    count_shadows(
                        j, shadow_edges, shadow, n_shadow, spans, fragments, surfaces.poly_face, shadows, view
                    )  # fmt: skip
                shade_line(  # 5.
                    j, j, spans, fragments, layers, object_mode, corners, surfaces, lights, view, params, out, 0,
                    width, True, shadows, shadow,
                )  # fmt: skip
            n_active = advance_active(j, edges, active, n_active)  # 6.
            if shadow_edges is not None:
                n_shadow = advance_active(j, shadow_edges, shadow.active, n_shadow)
            if subsamples is not None:  # antialiasing: the line's edge pixels from its subpixel samples
                if layers is None:
                    n_sub = opaque_antialias_row(
                        j, n_active_before > 0, n_sub, subsamples, rows, spans, fragments, object_mode, corners,
                        surfaces, lights, params, out, shadows, shadow,
                    )  # fmt: skip
                else:
                    rows, n_sub = antialias_row(
                        j, n_active_before > 0, n_sub, subsamples, rows, spans, fragments, layers, object_mode,
                        corners, surfaces, lights, params, out, shadows, shadow,
                    )  # fmt: skip

    return band_lines_kernel


_layered_band_lines = _band_lines_kernel(True)
_opaque_band_lines = _band_lines_kernel(False)


@nb.njit(cache=True, error_model="numpy", inline="always")
def enter_edges(j, edges, active, n_active):
    """Append the edges of line ``j``'s bucket to the active list; return its new length.

    An edge entering at a band start is seeded from its exact start values, not stepped.
    """
    line_start, line_edge, rows, ints = edges.line_start, edges.line_edge, edges.rows, edges.ints
    act_edge, act_row = active.edge, active.row
    n_columns = act_row.shape[1]
    to_step = rows.shape[1] // 2  # (an edge's row: its start, then its step)
    for k in range(line_start[j], line_start[j + 1]):
        e = line_edge[k]
        steps = j - ints[e, EDGE_FIRST]
        act_edge[n_active] = e
        # x and the depth key spelled out, the attributes in a loop (none in a flat scene)
        act_row[n_active, EDGE_X] = rows[e, EDGE_X] + steps * rows[e, to_step + EDGE_X]
        act_row[n_active, EDGE_Z] = rows[e, EDGE_Z] + steps * rows[e, to_step + EDGE_Z]
        for q in range(EDGE_ATTR, n_columns):
            act_row[n_active, q] = rows[e, q] + steps * rows[e, to_step + q]
        n_active += 1
    return n_active


@nb.njit(cache=True, error_model="numpy", inline="always")
def _insertion_sort(act_edge, act_row, begin, end):
    """Insertion sort of slots [begin, end) by x: one pass when they are already in order."""
    n_columns = act_row.shape[1]
    for a in range(begin + 1, end):
        x = act_row[a, EDGE_X]
        if x < act_row[a - 1, EDGE_X]:
            b = a
            while b > begin and act_row[b - 1, EDGE_X] > x:
                b -= 1
            # rotate slots b..a right by one, the whole row
            e = act_edge[a]
            for c in range(a, b, -1):
                act_edge[c] = act_edge[c - 1]
            act_edge[b] = e
            for q in range(n_columns):
                value = act_row[a, q]
                for c in range(a, b, -1):
                    act_row[c, q] = act_row[c - 1, q]
                act_row[b, q] = value


@nb.njit(cache=True, error_model="numpy", inline="always")
def sort_active(active, n_old, n_active):
    """Sort the active list by x after slots ``n_old:n_active`` entered.

    The edges carried over from the last line are nearly sorted (coherence: only crossing
    edges move), so they get an insertion sort; the entering ones arrive sorted from their
    bucket; the two runs are then merged through the ``tmp_*`` scratch. Cost: one pass plus
    the crossings, instead of moving every entering edge past the whole list.
    """
    act_edge, act_row, tmp_edge, tmp_row = active.edge, active.row, active.tmp_edge, active.tmp_row
    _insertion_sort(act_edge, act_row, 0, n_old)
    _insertion_sort(act_edge, act_row, n_old, n_active)
    if 0 < n_old < n_active and act_row[n_old, EDGE_X] < act_row[n_old - 1, EDGE_X]:
        n_columns = act_row.shape[1]
        a, b = 0, n_old
        for k in range(n_active):
            take_old = b >= n_active or (a < n_old and act_row[a, EDGE_X] <= act_row[b, EDGE_X])
            src = a if take_old else b
            tmp_edge[k] = act_edge[src]
            for q in range(n_columns):
                tmp_row[k, q] = act_row[src, q]
            if take_old:
                a += 1
            else:
                b += 1
        for k in range(n_active):
            act_edge[k] = tmp_edge[k]
            for q in range(n_columns):
                act_row[k, q] = tmp_row[k, q]


@nb.njit(cache=True, error_model="numpy", inline="always")
def pair_spans(edge_poly, active, n_active, open_slot, spans):
    """Pair each polygon's crossings on the sorted active list into spans (even-odd rule).

    ``open_slot`` (P,) int64 comes all -1 and is left all -1. Returns the span count.
    """
    act_edge, act_row = active.edge, active.row
    span_poly, left, right, inv_width = spans.poly, spans.left, spans.right, spans.inv_width
    n_columns = act_row.shape[1]
    n_spans = 0
    for a in range(n_active):
        p = edge_poly[act_edge[a]]
        o = open_slot[p]
        open_slot[p] = a if o < 0 else -1
        if o >= 0:  # the span of polygon p between active slots o and a
            span_poly[n_spans] = p
            left[n_spans, EDGE_X], right[n_spans, EDGE_X] = act_row[o, EDGE_X], act_row[a, EDGE_X]
            left[n_spans, EDGE_Z], right[n_spans, EDGE_Z] = act_row[o, EDGE_Z], act_row[a, EDGE_Z]
            for q in range(EDGE_ATTR, n_columns):
                left[n_spans, q] = act_row[o, q]
                right[n_spans, q] = act_row[a, q]
            width_x = act_row[a, EDGE_X] - act_row[o, EDGE_X]
            inv_width[n_spans] = 1.0 / width_x if width_x > 0.0 else 0.0
            n_spans += 1
    for a in range(n_active):  # an odd crossing count cannot happen; never carry one over
        open_slot[edge_poly[act_edge[a]]] = -1
    return n_spans


@nb.njit(cache=True, error_model="numpy", inline="always")
def span_pixels(s, left, right, inv_width, width):
    """Span ``s``'s pixels and depth: ``(x_l, i0, i1, z_l, dz/dx)``.

    Pixel ``i`` belongs to the span when ``x_l <= i + 0.5 < x_r``: ``i0 <= i < i1``, clipped to
    the line; its depth key is ``z_l + (i + 0.5 - x_l) * dz/dx``.
    """
    xl = left[s, EDGE_X]
    i0 = max(math.ceil(xl - 0.5), 0)
    i1 = min(math.ceil(right[s, EDGE_X] - 0.5), width)
    zl = left[s, EDGE_Z]
    return xl, i0, i1, zl, (right[s, EDGE_Z] - zl) * inv_width[s]


def new_shadow_line(shadows, shadow_edges, line_begin, line_end, width):
    """A band's :class:`ShadowLine` (None without shadows: ``shadows`` None, chosen by its type
    as :func:`new_layers` is, so the kernel compiles without any shadow code)."""
    raise NotImplementedError  # only called from compiled code: see _new_shadow_line


@overload(new_shadow_line, jit_options={"cache": True})
def _new_shadow_line(shadows, shadow_edges, line_begin, line_end, width):
    if isinstance(shadows, types.NoneType):
        return lambda shadows, shadow_edges, line_begin, line_end, width: None

    def make(shadows, shadow_edges, line_begin, line_end, width):
        n_lights = shadows.light_row.shape[0]
        capacity = 0
        n_polys = 1
        if shadow_edges is not None:
            capacity = shadow_edges.line_start[line_end] - shadow_edges.line_start[line_begin]
            n_polys = max(shadows.poly_light.shape[0], 1)
        n_columns = 2  # x and the depth key: shadow polygons carry no attribute
        active = ActiveEdges(
            np.empty(capacity, np.int64), np.empty((capacity, n_columns)),
            np.empty(capacity, np.int64), np.empty((capacity, n_columns)),
        )  # fmt: skip
        span_cap = capacity // 2 + 1
        shadow_spans = Spans(
            np.empty(span_cap, np.int64), np.empty((span_cap, n_columns)), np.empty((span_cap, n_columns)),
            np.empty(span_cap), np.empty(0, np.int64), np.empty(0),
        )  # fmt: skip
        return ShadowLine(
            active, np.full(n_polys, -1, np.int64), shadow_spans, np.zeros(1, np.int64),
            np.zeros((n_lights, 4, width)), np.zeros((n_lights, 4)), np.ones((n_lights, 3)), 1.0, True,
            np.zeros(2, np.int64), np.empty(width), np.zeros(width, np.bool_),
        )  # fmt: skip

    return make


def sample_shadow_line(shadow, m):
    """The main line's :class:`ShadowLine` as the antialiasing pass's samples read it: every
    fragment looked up at its sample's x (``1 / m`` of the finer raster's) on the line's shadow
    spans (None without shadows)."""
    raise NotImplementedError  # only called from compiled code: see _sample_shadow_line


@overload(sample_shadow_line, jit_options={"cache": True}, inline="always")
def _sample_shadow_line(shadow, m):
    if isinstance(shadow, types.NoneType):
        return lambda shadow, m: None
    return lambda shadow, m: ShadowLine(
        shadow.active,
        shadow.open_slot,
        shadow.spans,
        shadow.n_spans,
        shadow.acc,
        shadow.total,
        shadow.through,
        1.0 / m,
        False,
        shadow.touched,
        shadow.held,
        shadow.marked,
    )


@nb.njit(cache=True, error_model="numpy")
def count_shadows(j, shadow_edges, shadow, n_active, spans, fragments, poly_face, shadows, view):
    """Step 4 for shadows: each base fragment's state per shadow light, into ``shadow.acc``.

    Volumes: the line's shadow spans (its active shadow edges paired, :func:`pair_spans`) add
    their weights at every pixel where they lie behind the base (depth-fail): the sums are the
    winding numbers of the visible point in each light's volumes, weighted (the opaque count,
    ``log kt``). A front cap of the base's own face counts as behind when it faces the camera
    (the point is on its light side: its own face does not shadow it), never by depth.
    :func:`shade_line` turns the sums into a transmission (:func:`_transmission`).

    Maps: the base's surface point looked up in each light's map, its transmission.
    """
    acc = shadow.acc
    n_lights, width = acc.shape[0], acc.shape[2]
    frag_depth, frag_span, frag_count = fragments.depth, fragments.span, fragments.count
    main_poly = spans.poly
    if shadows.technique == SHADOW_VOLUMES and shadow_edges is not None:
        touched, marked = shadow.touched, shadow.marked
        for s in range(n_lights):  # what the previous line wrote (element loops: a 3D slice is slow)
            for c in range(4):
                for i in range(touched[0], touched[1]):
                    acc[s, c, i] = 0.0
        for i in range(touched[0], touched[1]):
            marked[i] = False
        sp = shadow.spans
        n_spans = 0
        if n_active > 0:
            n_spans = pair_spans(shadow_edges.ints[:, EDGE_POLY], shadow.active, n_active, shadow.open_slot, sp)
        shadow.n_spans[0] = n_spans
        sp_poly, left, right, inv_width = sp.poly, sp.left, sp.right, sp.inv_width
        poly_light, poly_weight = shadows.poly_light, shadows.poly_weight
        cap_face, cap_front = shadows.poly_cap_face, shadows.poly_cap_front
        lo, hi = width, 0
        for q in range(n_spans):
            _, i0, i1, _, _ = span_pixels(q, left, right, inv_width, width)
            if i1 > i0:
                lo, hi = min(lo, i0), max(hi, i1)
                for i in range(i0, i1):
                    marked[i] = True  # (a hint for shading: the sums there may not be all zero)
        hi = max(lo, hi)
        # a pixel with nothing seen has nothing to shadow: its key (stale) becomes +inf, so that
        # no shadow span lies behind it and the loops below need no test of the count
        held = shadow.held
        for i in range(lo, hi):
            held[i] = frag_depth[0, i] if frag_count[i] > 0 else math.inf
        for q in range(n_spans):
            xl, i0, i1, zl, dzdx = span_pixels(q, left, right, inv_width, width)
            p = sp_poly[q]
            s = poly_light[p]
            own, front = cap_face[p], cap_front[p]
            w0, w1, w2, w3 = poly_weight[p, 0], poly_weight[p, 1], poly_weight[p, 2], poly_weight[p, 3]
            if own >= 0:  # a front cap: behind by depth, but on its own face by its facing
                for i in range(i0, i1):
                    behind = (i + 0.5 - xl) * dzdx + zl > held[i]
                    if held[i] != math.inf:
                        if poly_face[main_poly[frag_span[0, i]]] == own:
                            behind = front
                    if behind:
                        acc[s, 0, i] += w0
                        acc[s, 1, i] += w1
                        acc[s, 2, i] += w2
                        acc[s, 3, i] += w3
            elif w1 == 0.0 and w2 == 0.0 and w3 == 0.0:  # an opaque caster's side or back cap: the count
                for i in range(i0, i1):  # (branch-free: the loop vectorises)
                    acc[s, 0, i] += w0 if (i + 0.5 - xl) * dzdx + zl > held[i] else 0.0
            else:
                for i in range(i0, i1):
                    if (i + 0.5 - xl) * dzdx + zl > held[i]:
                        acc[s, 0, i] += w0
                        acc[s, 1, i] += w1
                        acc[s, 2, i] += w2
                        acc[s, 3, i] += w3
        touched[0], touched[1] = lo, hi
    elif shadows.technique == SHADOW_MAP:
        m_depth, m_camera, m_first, m_kind, m_params = (
            shadows.map_depth, shadows.map_camera, shadows.map_light_first, shadows.map_light_kind, shadows.map_params,
        )  # fmt: skip
        marked = shadow.marked
        for i in range(width):
            if frag_count[i] > 0:
                px, py, pz = _surface_point(i, j, frag_depth[0, i], view)
                dark = False
                for s in range(n_lights):
                    visible = map_visibility(m_depth, m_camera, m_first, m_kind, m_params, s, px, py, pz)
                    acc[s, 0, i] = acc[s, 1, i] = acc[s, 2, i] = visible
                    dark = dark or visible < 1.0
                marked[i] = dark


@nb.njit(cache=True, error_model="numpy", inline="always")
def _transmission(count, log_r, log_g, log_b):
    """A light's transmission from its depth-fail sums: none through an opaque caster, else the
    product of the ``kt`` crossed (1 where nothing is: no ``exp`` on the common path)."""
    if abs(count) > BLOCKED:
        return 0.0, 0.0, 0.0
    if log_r == 0.0 and log_g == 0.0 and log_b == 0.0:
        return 1.0, 1.0, 1.0
    return math.exp(log_r), math.exp(log_g), math.exp(log_b)


@nb.njit(cache=True, error_model="numpy")
def _surface_point(i, j, z_key, view):
    """The world point pixel ``(i, j)``'s centre sees at depth key ``z_key`` (as :func:`shade_line`
    computes it for Phong shading)."""
    perspective = view[V_PERSPECTIVE] != 0.0
    depth = -1.0 / z_key if perspective else z_key
    rx = ((i + 0.5) * (2.0 / view[V_WIDTH]) - 1.0) * view[V_INV_X_SCALE]
    ry = (1.0 - (j + 0.5) * (2.0 / view[V_HEIGHT])) * view[V_INV_Y_SCALE]
    w = V_WORLD_FROM_CAMERA
    if perspective:
        dx = view[w] * rx + view[w + 1] * ry - view[w + 2]
        dy = view[w + 4] * rx + view[w + 5] * ry - view[w + 6]
        dz = view[w + 8] * rx + view[w + 9] * ry - view[w + 10]
        return view[V_EYE] + depth * dx, view[V_EYE + 1] + depth * dy, view[V_EYE + 2] + depth * dz
    return (
        view[w] * rx + view[w + 1] * ry - view[w + 2] * depth + view[w + 3],
        view[w + 4] * rx + view[w + 5] * ry - view[w + 6] * depth + view[w + 7],
        view[w + 8] * rx + view[w + 9] * ry - view[w + 10] * depth + view[w + 11],
    )


@nb.njit(cache=True, error_model="numpy")
def _through_at(x, z, face, shadow, shadows):
    """One fragment's transmission per shadow light into ``shadow.through``: the depth-fail sums
    of the line's shadow spans at raster x ``x`` (a pixel centre) behind depth key ``z``, as
    :func:`count_shadows` makes them for the bases."""
    total, through = shadow.total, shadow.through
    n_lights = through.shape[0]
    total[:, :] = 0.0
    sp = shadow.spans
    sp_poly, left, right, inv_width = sp.poly, sp.left, sp.right, sp.inv_width
    poly_light, poly_weight = shadows.poly_light, shadows.poly_weight
    cap_face, cap_front = shadows.poly_cap_face, shadows.poly_cap_front
    for q in range(shadow.n_spans[0]):
        xl, xr = left[q, EDGE_X], right[q, EDGE_X]
        if xl <= x < xr:
            p = sp_poly[q]
            zq = left[q, EDGE_Z] + (x - xl) * ((right[q, EDGE_Z] - left[q, EDGE_Z]) * inv_width[q])
            behind = cap_front[p] if face == cap_face[p] else zq > z
            if behind:
                s = poly_light[p]
                for c in range(4):
                    total[s, c] += poly_weight[p, c]
    for s in range(n_lights):
        through[s, 0], through[s, 1], through[s, 2] = _transmission(total[s, 0], total[s, 1], total[s, 2], total[s, 3])


@nb.njit(cache=True, error_model="numpy")
def _grown(width, layers, needed):
    """``layers``, or new ones with a pool of at least ``needed`` entries when it has fewer
    (twice the old size at least, so a band regrows a few times at most)."""
    if layers is None:
        return layers
    if needed <= layers.depth.shape[0]:
        return layers
    return new_layers(width, max(needed, 2 * layers.depth.shape[0]), layers)


@nb.njit(cache=True, error_model="numpy", inline="always")
def resolve_visibility(j, spans, n_spans, surfaces, fragments, out_coverage):
    """Resolve line ``j``'s opaque spans into the fragment buffer's base.

    Each pixel keeps the nearest opaque fragment, covering the whole pixel (with masks, all
    bits set); a depth within ``DEPTH_TIE`` of the held one goes to the lower face index. The
    spans of transparent objects (``surfaces.object_layered``) are left to
    :func:`place_layers`, which needs every base first. When ``out_coverage`` is not empty it
    counts, per pixel centre, the spans covering it at any depth.
    """
    span_poly, left, right, inv_width = spans.poly, spans.left, spans.right, spans.inv_width
    frag_depth, frag_span, frag_mask, frag_count = fragments.depth, fragments.span, fragments.mask, fragments.count
    poly_face, face_object, object_layered = surfaces.poly_face, surfaces.face_object, surfaces.object_layered
    width = frag_count.shape[0]
    want_coverage = out_coverage.shape[0] > 0
    want_mask = frag_mask.shape[0] > 0  # (no masks: one sample per pixel, all covered)
    full = np.uint64(0xFFFFFFFFFFFFFFFF)
    frag_count[:] = 0
    for s in range(n_spans):
        # (an empty span runs the loops below zero times: no early exit needed)
        xl, i0, i1, zl, dzdx = span_pixels(s, left, right, inv_width, width)
        face = poly_face[span_poly[s]]
        if want_coverage:
            for i in range(i0, i1):
                out_coverage[j, i] += 1
        if object_layered[face_object[face]]:
            i1 = i0  # a transparent layer: placed once every base is known
        for i in range(i0, i1):
            z = zl + (i + 0.5 - xl) * dzdx
            nearer = frag_count[i] == 0
            if not nearer:
                # depths within DEPTH_TIE of each other are a tie: coplanar faces reach the
                # same plane through different edges, a few ulps apart
                held = frag_depth[0, i]
                tie = DEPTH_TIE * abs(held)
                nearer = z < held - tie or (z <= held + tie and face < poly_face[span_poly[frag_span[0, i]]])
            if nearer:
                frag_depth[0, i] = z
                frag_span[0, i] = s
                frag_count[i] = 1
    if want_mask:  # one sample per pixel: every fragment held covers its whole pixel
        for i in range(width):
            if frag_count[i] > 0:
                frag_mask[0, i] = full


@nb.njit(cache=True, error_model="numpy")
def layer_spans(spans, n_spans, surfaces, width, layers):
    """List the line's transparent spans (``spans.layer``, with their mid-span depth keys) and
    return how many there are and the pool entries they may need: ``(count, entries)``.
    ``(0, 0)`` in the opaque kernel (``layers`` None)."""
    if layers is None:
        return 0, 0
    span_poly, left, right = spans.poly, spans.left, spans.right
    poly_face, face_object, object_layered = surfaces.poly_face, surfaces.face_object, surfaces.object_layered
    n_layers = 0
    needed = 0
    for s in range(n_spans):
        if object_layered[face_object[poly_face[span_poly[s]]]]:
            _, i0, i1, _, _ = span_pixels(s, left, right, spans.inv_width, width)
            needed += max(i1 - i0, 0)
            spans.layer[n_layers] = s
            spans.layer_key[n_layers] = 0.5 * (left[s, EDGE_Z] + right[s, EDGE_Z])
            n_layers += 1
    return n_layers, needed


@nb.njit(cache=True, error_model="numpy")
def place_layers(spans, n_layers, poly_face, fragments, layers):
    """The line's ``n_layers`` transparent spans (listed by :func:`layer_spans`) into each
    pixel's layer list, sorted nearest first and cut at its base: only what can be seen is
    kept. Returns the pool entries used (0 in the opaque kernel: ``layers`` None).

    Spans go in from the farthest to the nearest (by their mid-span depth), so a layer usually
    lands at the head of its pixel's list (nearest first) in one step: the cost grows with the
    layers, not with their square, unless the layers cross each other in depth.
    """
    if layers is None:
        return 0
    span_poly, left, right, inv_width = spans.poly, spans.left, spans.right, spans.inv_width
    frag_depth, frag_span, frag_count = fragments.depth, fragments.span, fragments.count
    head, pool_depth, pool_span, pool_next = layers.head, layers.depth, layers.span, layers.next
    width = frag_count.shape[0]
    head[:] = -1
    used = 0
    order = np.argsort(spans.layer_key[:n_layers], kind="mergesort")
    for rank in range(n_layers - 1, -1, -1):  # farthest first
        s = spans.layer[order[rank]]
        xl, i0, i1, zl, dzdx = span_pixels(s, left, right, inv_width, width)
        face = poly_face[span_poly[s]]
        for i in range(i0, i1):
            z = zl + (i + 0.5 - xl) * dzdx
            visible = frag_count[i] == 0
            if not visible:  # in front of the base, ties to the lower face (as between bases)
                held = frag_depth[0, i]
                tie = DEPTH_TIE * abs(held)
                visible = z < held - tie or (z <= held + tie and face < poly_face[span_poly[frag_span[0, i]]])
            if visible:
                # walk past the layers nearer than this one (usually none)
                before = -1
                node = head[i]
                walking = node >= 0
                while walking:
                    held = pool_depth[node]
                    tie = DEPTH_TIE * abs(held)
                    ahead = held < z - tie or (held <= z + tie and poly_face[span_poly[pool_span[node]]] < face)
                    if ahead:
                        before = node
                        node = pool_next[node]
                        walking = node >= 0
                    else:
                        walking = False
                pool_depth[used], pool_span[used], pool_next[used] = z, s, node
                if before < 0:
                    head[i] = used
                else:
                    pool_next[before] = used
                used += 1
    return used


MV_COLUMNS = 5  # mean_value_weights' scratch per corner: s_x, s_y, |s|, tan(alpha / 2), weight


@nb.njit(cache=True, error_model="numpy")
def mean_value_weights(face, px, py, pz, corners, scratch):
    """Mean value coordinates (Floater 2003) of the world point P in face ``face``'s plane.

    With ``s_k`` the corner ``k`` seen from P in the face's frame, ``r_k = |s_k|`` and
    ``alpha_k`` the signed angle at P from corner ``k`` to ``k + 1``, the weight of corner ``k``
    is ``(tan(alpha_(k-1) / 2) + tan(alpha_k / 2)) / r_k``, normalised to sum to 1. Defined for
    concave polygons too; P on a corner takes its value, P on an edge the linear blend of its
    two ends. ``tan(alpha / 2)`` is ``A / (r r' + D)`` where ``D = s . s' > 0`` and
    ``(r r' - D) / A`` elsewhere (``A = s x s'``): neither cancels (Hormann and Floater 2006).

    Returns ``(first corner, n)`` with the weights in ``scratch[:n, 4]``; ``n = 0`` where the
    face has no frame (not a mean-value face, or degenerate): keep the span's values.
    """
    s = corners.face_start[face]
    n = corners.face_start[face + 1] - s
    frame, uv = corners.face_frame, corners.corner_uv
    ox, oy, oz = px - frame[face, 0], py - frame[face, 1], pz - frame[face, 2]
    x = ox * frame[face, 3] + oy * frame[face, 4] + oz * frame[face, 5]
    y = ox * frame[face, 6] + oy * frame[face, 7] + oz * frame[face, 8]
    if frame[face, 3] == 0.0 and frame[face, 4] == 0.0 and frame[face, 5] == 0.0:
        return s, 0
    for k in range(n):
        sx, sy = uv[s + k, 0] - x, uv[s + k, 1] - y
        r = math.sqrt(sx * sx + sy * sy)
        scratch[k, 0], scratch[k, 1], scratch[k, 2] = sx, sy, r
        scratch[k, 4] = 0.0
    for k in range(n):
        if scratch[k, 2] == 0.0:  # on corner k
            scratch[k, 4] = 1.0
            return s, n
    for k in range(n):
        k1 = k + 1 if k + 1 < n else 0
        ax, ay, ra = scratch[k, 0], scratch[k, 1], scratch[k, 2]
        bx, by, rb = scratch[k1, 0], scratch[k1, 1], scratch[k1, 2]
        area = ax * by - ay * bx
        dot = ax * bx + ay * by
        if dot > 0.0:
            scratch[k, 3] = area / (ra * rb + dot)
        elif area != 0.0:
            scratch[k, 3] = (ra * rb - dot) / area
        else:  # on the edge from corner k to k1
            scratch[k, 4], scratch[k1, 4] = rb / (ra + rb), ra / (ra + rb)
            return s, n
    total = 0.0
    for k in range(n):
        weight = (scratch[k - 1 if k > 0 else n - 1, 3] + scratch[k, 3]) / scratch[k, 2]
        scratch[k, 4] = weight
        total += weight
    if total == 0.0 or not math.isfinite(total):
        return s, 0
    for k in range(n):
        scratch[k, 4] /= total
    return s, n


@nb.njit(cache=True, error_model="numpy", inline="always")
def _weighted(corner_attr, scratch, first, n, column):
    """The three attribute columns from ``column`` weighted by ``scratch[:n, 4]``."""
    a = b = c = 0.0
    for k in range(n):
        weight = scratch[k, 4]
        a += weight * corner_attr[first + k, column]
        b += weight * corner_attr[first + k, column + 1]
        c += weight * corner_attr[first + k, column + 2]
    return a, b, c


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def shade_line_plain(
    j, row, spans, fragments, layers, object_mode, corners, surfaces, lights, view, params, out, i0, i1, background
):
    """Shade line ``j`` from its fragment buffer into row ``row`` of the frame buffers, every pixel once
    (renders without shadows: :func:`shade_line` picks it, see :func:`_shade_line_kernel`).

    ``row`` is ``j`` but for the antialiasing pass, which shades chosen samples of a
    supersampled line ``j`` (a view ``m`` x ``n`` times the image's) into its own scratch rows,
    and pixels ``[i0, i1)`` only (the main pass: the whole line); ``background`` False leaves
    the pixels that hold nothing untouched (the antialiasing pass reads only what it shaded).

    Background where a pixel holds no fragment (colour ``params.background``, depth 0, normal
    0, ids -1). ``layers``, ``object_mode`` and ``corners`` are None when the scene has no
    transparent layer, when every object interpolates as the thesis did, and when no object
    uses mean values: the kernel then compiles without their code (see :func:`scan`).
    """
    # every array out of its record once, here: inside the pixel loop a tuple access or an
    # array handed to a helper costs reference counting per pixel (docs/design.md)
    span_poly, left, right, inv_width = spans.poly, spans.left, spans.right, spans.inv_width
    frag_depth, frag_span, frag_count = fragments.depth, fragments.span, fragments.count
    poly_face, face_object, face_side = surfaces.poly_face, surfaces.face_object, surfaces.face_side
    n_face, face_rgb, object_shading = surfaces.n_face, surfaces.face_rgb, surfaces.object_shading
    light_rows, materials, ambient = lights.rows, lights.materials, lights.ambient
    object_lights, light_index, specular_phong = lights.object_light_start, lights.object_light, lights.specular_phong
    out_rgb, out_depth, out_normal = out.rgb, out.depth, out.normal
    out_object, out_face = out.object, out.face
    want_depth = out_depth.shape[0] > 0
    want_normal = out_normal.shape[0] > 0
    want_ids = out_object.shape[0] > 0
    normal_col = params.normal_column
    bg_r, bg_g, bg_b = params.background[0], params.background[1], params.background[2]
    # the view as scalars, once: an array handed to an inlined helper inside the pixel loop
    # costs reference counting per pixel (10x on a Gouraud frame)
    perspective = view[V_PERSPECTIVE] != 0.0
    two_over_width, two_over_height = 2.0 / view[V_WIDTH], 2.0 / view[V_HEIGHT]
    inv_x_scale, inv_y_scale = view[V_INV_X_SCALE], view[V_INV_Y_SCALE]
    w = V_WORLD_FROM_CAMERA
    w00, w01, w02, w03 = view[w], view[w + 1], view[w + 2], view[w + 3]
    w10, w11, w12, w13 = view[w + 4], view[w + 5], view[w + 6], view[w + 7]
    w20, w21, w22, w23 = view[w + 8], view[w + 9], view[w + 10], view[w + 11]
    ex, ey, ez = view[V_EYE], view[V_EYE + 1], view[V_EYE + 2]
    fx, fy, fz = view[V_FORWARD], view[V_FORWARD + 1], view[V_FORWARD + 2]
    c = V_CAMERA_FROM_WORLD
    c00, c01, c02 = view[c], view[c + 1], view[c + 2]
    c10, c11, c12 = view[c + 3], view[c + 4], view[c + 5]
    c20, c21, c22 = view[c + 6], view[c + 7], view[c + 8]

    if layers is not None:  # (the opaque kernel compiles without this: layers is None)
        layer_head, layer_depth, layer_span, layer_next = layers.head, layers.depth, layers.span, layers.next
    if corners is not None:  # (compiled only when an object interpolates by mean values)
        corner_attr = corners.corner_attr
        corner_weight = corners.weight

    # the pixels that show an opaque Phong surface alone went by runs (shade_line: without mean
    # values, in a scene with a Phong object, which carries the normal column)
    by_run = False
    if corners is None:
        by_run = normal_col >= 0
    object_run = lights.object_run

    # (no `continue` in the per-pixel loop: an early exit makes Numba keep reference
    # counting of the kernel's arrays inside the loop)
    for i in range(i0, i1):
        layer = -1
        if layers is not None:
            layer = layer_head[i]
        has_base = frag_count[i] > 0
        shaded = False  # by shade_phong_line
        if by_run and has_base and layer < 0:
            run_obj = face_object[poly_face[span_poly[frag_span[0, i]]]]
            shaded = object_shading[run_obj] == PHONG and object_run[run_obj]
        if shaded:
            pass
        elif has_base or layer >= 0:
            # the pixel's fragments nearest first, the layers then the base, composited front to
            # back: I = sum_n T_n (1 - kt_n) R_n + T_base R_base, T_n the product of the kt in
            # front of layer n (the thesis' back-to-front I_n = (1 - kt_n) R_n + kt_n I_(n-1)).
            # Without layers this is the base alone: 0 + 1 * R, exactly R.
            acc_r = acc_g = acc_b = 0.0
            through_r = through_g = through_b = 1.0
            nearest = True
            more = True
            while more:
                is_layer = layer >= 0
                s, z_key = frag_span[0, i], frag_depth[0, i]  # the base, unless a layer comes first
                if layers is not None:  # (the opaque kernel compiles without this: layers is None)
                    if is_layer:
                        s, z_key = layer_span[layer], layer_depth[layer]
                face = poly_face[span_poly[s]]
                obj = face_object[face]
                technique = object_shading[obj]
                depth = -1.0 / z_key if perspective else z_key
                # where the pixel centre lies along its span: screen-space interpolation
                t = (i + 0.5 - left[s, EDGE_X]) * inv_width[s]
                mode = SCANLINE
                if object_mode is not None:
                    mode = object_mode[obj]
                mean_value = False
                if corners is not None:
                    mean_value = mode == MEAN_VALUE and technique != FLAT
                nx = ny = nz = 0.0
                px = py = pz = vx = vy = vz = 0.0
                if technique == PHONG or mean_value:
                    # the pixel's camera ray (z = -1) and its surface point at the pixel's depth
                    rx = ((i + 0.5) * two_over_width - 1.0) * inv_x_scale
                    ry = (1.0 - (j + 0.5) * two_over_height) * inv_y_scale
                    if perspective:
                        # world ray direction; the viewer lies straight back along it
                        dx = w00 * rx + w01 * ry - w02
                        dy = w10 * rx + w11 * ry - w12
                        dz = w20 * rx + w21 * ry - w22
                        px, py, pz = ex + depth * dx, ey + depth * dy, ez + depth * dz
                        inv = -1.0 / math.sqrt(rx * rx + ry * ry + 1.0)  # |R d| = |d|
                        vx, vy, vz = dx * inv, dy * inv, dz * inv
                    else:
                        px = w00 * rx + w01 * ry - w02 * depth + w03
                        py = w10 * rx + w11 * ry - w12 * depth + w13
                        pz = w20 * rx + w21 * ry - w22 * depth + w23
                        vx, vy, vz = -fx, -fy, -fz
                first_corner = n_corners = 0
                if corners is not None:
                    if mean_value:
                        first_corner, n_corners = mean_value_weights(face, px, py, pz, corners, corner_weight)
                if technique == FLAT:
                    r, g, b = face_rgb[face, 0], face_rgb[face, 1], face_rgb[face, 2]
                    side = face_side[face]
                    nx, ny, nz = side * n_face[face, 0], side * n_face[face, 1], side * n_face[face, 2]
                elif technique == GOURAUD:
                    q = RGB_COLUMN
                    r = left[s, q] + t * (right[s, q] - left[s, q])
                    g = left[s, q + 1] + t * (right[s, q + 1] - left[s, q + 1])
                    b = left[s, q + 2] + t * (right[s, q + 2] - left[s, q + 2])
                    if object_mode is not None:
                        if mode == PERSPECTIVE:
                            # colour / depth was interpolated: times the depth is the colour (a
                            # normal needs no restoring: it is only read normalised)
                            r, g, b = r * depth, g * depth, b * depth
                    if normal_col >= 0:
                        q = normal_col
                        nx = left[s, q] + t * (right[s, q] - left[s, q])
                        ny = left[s, q + 1] + t * (right[s, q + 1] - left[s, q + 1])
                        nz = left[s, q + 2] + t * (right[s, q + 2] - left[s, q + 2])
                    if corners is not None:
                        if n_corners > 0:
                            r, g, b = _weighted(corner_attr, corner_weight, first_corner, n_corners, 0)
                            if normal_col >= 0:
                                nx, ny, nz = _weighted(
                                    corner_attr, corner_weight, first_corner, n_corners, normal_col - EDGE_ATTR
                                )  # fmt: skip
                else:
                    q = normal_col
                    nx = left[s, q] + t * (right[s, q] - left[s, q])
                    ny = left[s, q + 1] + t * (right[s, q + 1] - left[s, q + 1])
                    nz = left[s, q + 2] + t * (right[s, q + 2] - left[s, q + 2])
                    if corners is not None:
                        if n_corners > 0:
                            nx, ny, nz = _weighted(
                                corner_attr, corner_weight, first_corner, n_corners, normal_col - EDGE_ATTR
                            )  # fmt: skip
                    length2 = nx * nx + ny * ny + nz * nz
                    if length2 > 0.0:
                        inv = 1.0 / math.sqrt(length2)
                        nx, ny, nz = nx * inv, ny * inv, nz * inv
                    r, g, b = illuminate(
                        px, py, pz, nx, ny, nz, vx, vy, vz, obj, light_rows, materials, ambient,
                        object_lights, light_index, specular_phong,
                    )  # fmt: skip
                if nearest:  # the AOVs are the nearest surface's
                    nearest = False
                    if want_depth:
                        out_depth[row, i] = depth
                    if want_ids:
                        out_object[row, i] = obj
                        out_face[row, i] = face
                    if want_normal:
                        # the shading normal in camera space
                        vnx = c00 * nx + c01 * ny + c02 * nz
                        vny = c10 * nx + c11 * ny + c12 * nz
                        vnz = c20 * nx + c21 * ny + c22 * nz
                        length2 = vnx * vnx + vny * vny + vnz * vnz
                        inv = 1.0 / math.sqrt(length2) if length2 > 0.0 else 0.0
                        out_normal[row, i, 0], out_normal[row, i, 1], out_normal[row, i, 2] = (
                            vnx * inv, vny * inv, vnz * inv,
                        )  # fmt: skip
                if layers is not None and is_layer:
                    kr, kg, kb = materials[obj, M_KT_MAX], materials[obj, M_KT_MAX + 1], materials[obj, M_KT_MAX + 2]
                    if materials[obj, M_TRANSPARENCY] == KAY_GREENBERG:
                        # Kay-Greenberg: kt from the slant of the unit shading normal to the view axis
                        length2 = nx * nx + ny * ny + nz * nz
                        cos_view = abs(c20 * nx + c21 * ny + c22 * nz)
                        cos_view = min(cos_view / math.sqrt(length2), 1.0) if length2 > 0.0 else 0.0
                        slant = 1.0 - power(1.0 - cos_view, materials[obj, M_KT_POWER])
                        m = M_KT_MIN
                        k0, k1, k2 = materials[obj, m], materials[obj, m + 1], materials[obj, m + 2]
                        kr, kg, kb = (kr - k0) * slant + k0, (kg - k1) * slant + k1, (kb - k2) * slant + k2
                    acc_r += through_r * (1.0 - kr) * r
                    acc_g += through_g * (1.0 - kg) * g
                    acc_b += through_b * (1.0 - kb) * b
                    through_r, through_g, through_b = through_r * kr, through_g * kg, through_b * kb
                    layer = layer_next[layer]
                    if layer < 0 and not has_base:
                        # behind the last layer lies the background
                        acc_r += through_r * bg_r
                        acc_g += through_g * bg_g
                        acc_b += through_b * bg_b
                        more = False
                else:
                    acc_r += through_r * r
                    acc_g += through_g * g
                    acc_b += through_b * b
                    more = False
            out_rgb[row, i, 0], out_rgb[row, i, 1], out_rgb[row, i, 2] = acc_r, acc_g, acc_b
        elif background:
            # nothing seen: background colour, depth 0, normal 0, ids -1
            out_rgb[row, i, 0], out_rgb[row, i, 1], out_rgb[row, i, 2] = bg_r, bg_g, bg_b
            if want_depth:
                out_depth[row, i] = 0.0
            if want_ids:
                out_object[row, i] = -1
                out_face[row, i] = -1
            if want_normal:
                out_normal[row, i, 0], out_normal[row, i, 1], out_normal[row, i, 2] = 0.0, 0.0, 0.0


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def shade_phong_line(j, row, i0, i1, spans, fragments, layers, surfaces, lights, view, normal_col, out, background,
                     background_rgb):  # fmt: skip
    """Shade the pixels ``[i0, i1)`` of line ``j`` that show one opaque Phong surface alone, into
    row ``row`` of ``out``: the per-pixel path's fast lane (:func:`shade_line` calls it first;
    :func:`shade_line_plain` leaves these pixels to it).

    The pixels go in runs of one span, gathered into chunks of up to ``RUN_CHUNK`` pixels of one
    object in the structure-of-arrays scratch ``fragments.run``: per run a pixel loop writes the
    interpolated unit normal, the surface point on the pixel's ray and the direction to the
    viewer; per chunk :func:`~scanline.illumination.illuminate_run` evaluates the model with
    the light loop outside the pixel loops, and the colours and AOVs are written. Bit for bit the
    per-pixel path's values (the same operations in the same order), several pixels per
    instruction (illumination.py, "the model over a run").

    With ``background`` True the pixels that hold nothing get the background as in
    :func:`shade_line_plain` (colour ``background_rgb``, depth 0, normal 0, ids -1). Returns
    how many pixels are left to the per-pixel path (0: :func:`shade_line` skips it).
    """
    span_poly, left, right, inv_width = spans.poly, spans.left, spans.right, spans.inv_width
    out_rgb, out_depth, out_normal, out_object, out_face = out.rgb, out.depth, out.normal, out.object, out.face
    want_depth, want_normal, want_ids = out_depth.shape[0] > 0, out_normal.shape[0] > 0, out_object.shape[0] > 0
    bg_r, bg_g, bg_b = background_rgb[0], background_rgb[1], background_rgb[2]
    others = 0
    frag_depth, frag_span, frag_count = fragments.depth, fragments.span, fragments.count
    run, run_index = fragments.run, fragments.run_index
    poly_face, face_object, object_shading = surfaces.poly_face, surfaces.face_object, surfaces.object_shading
    object_run = lights.object_run
    if layers is not None:  # (the opaque kernel compiles without this: layers is None)
        layer_head = layers.head
    perspective = view[V_PERSPECTIVE] != 0.0
    two_over_width, two_over_height = 2.0 / view[V_WIDTH], 2.0 / view[V_HEIGHT]
    inv_x_scale, inv_y_scale = view[V_INV_X_SCALE], view[V_INV_Y_SCALE]
    w = V_WORLD_FROM_CAMERA
    w00, w01, w02, w03 = view[w], view[w + 1], view[w + 2], view[w + 3]
    w10, w11, w12, w13 = view[w + 4], view[w + 5], view[w + 6], view[w + 7]
    w20, w21, w22, w23 = view[w + 8], view[w + 9], view[w + 10], view[w + 11]
    ex, ey, ez = view[V_EYE], view[V_EYE + 1], view[V_EYE + 2]
    fx, fy, fz = view[V_FORWARD], view[V_FORWARD + 1], view[V_FORWARD + 2]
    ry = (1.0 - (j + 0.5) * two_over_height) * inv_y_scale
    q = normal_col
    fill = 0  # pixels in the chunk
    chunk_obj = -1
    i = i0
    # (no helper taking arrays in these loops: reference counting per call, and no vectorising)
    while i < i1:
        if not background:  # (antialiasing's samples: few hold anything, and nothing is written to the others)
            more = True
            while more:
                more = frag_count[i] <= 0
                if layers is not None:
                    more = more and layer_head[i] < 0
                if more:
                    i += 1
                    more = i < i1
            if i >= i1:
                break
        end = i + 1
        # the pixels this pass shades: the base alone (no layer in front) on an opaque Phong
        # object whose model illuminate_run evaluates (LightTable.object_run)
        alone = frag_count[i] > 0
        empty = not alone
        if layers is not None:
            alone = alone and layer_head[i] < 0
            empty = empty and layer_head[i] < 0
        s = face = obj = -1
        if alone:
            s = frag_span[0, i]
            face = poly_face[span_poly[s]]
            obj = face_object[face]
        if alone and object_shading[obj] == PHONG and object_run[obj]:
            if fill > 0 and obj != chunk_obj:
                _flush_chunk(row, fill, chunk_obj, run, run_index, lights, view, out)
                fill = 0
            chunk_obj = obj
            last = min(i1, i + RUN_CHUNK - fill)
            more = end < last
            while more:
                more = frag_count[end] > 0 and frag_span[0, end] == s
                if layers is not None:
                    more = more and layer_head[end] < 0
                if more:
                    end += 1
                    more = end < last
            left_x, inv_w = left[s, EDGE_X], inv_width[s]
            l_nx, l_ny, l_nz = left[s, q], left[s, q + 1], left[s, q + 2]
            d_nx, d_ny, d_nz = right[s, q] - l_nx, right[s, q + 1] - l_ny, right[s, q + 2] - l_nz
            # views from the run's first pixel and chunk slot: indices p >= 0 that LLVM can see
            # are not negative (a possibly negative index is wrapped, and the loop stays scalar)
            z_keys, at = frag_depth[0, i:end], run[fill:]
            for p in range(end - i):
                x = i + p
                z_key = z_keys[p]
                depth = -1.0 / z_key if perspective else z_key
                t = (x + 0.5 - left_x) * inv_w
                rx = ((x + 0.5) * two_over_width - 1.0) * inv_x_scale
                if perspective:
                    # world ray direction; the viewer lies straight back along it
                    dx = w00 * rx + w01 * ry - w02
                    dy = w10 * rx + w11 * ry - w12
                    dz = w20 * rx + w21 * ry - w22
                    inv = -1.0 / math.sqrt(rx * rx + ry * ry + 1.0)  # |R d| = |d|
                    at[RUN_PX + p], at[RUN_PY + p], at[RUN_PZ + p] = ex + depth * dx, ey + depth * dy, ez + depth * dz
                    at[RUN_VX + p], at[RUN_VY + p], at[RUN_VZ + p] = dx * inv, dy * inv, dz * inv
                else:
                    at[RUN_PX + p] = w00 * rx + w01 * ry - w02 * depth + w03
                    at[RUN_PY + p] = w10 * rx + w11 * ry - w12 * depth + w13
                    at[RUN_PZ + p] = w20 * rx + w21 * ry - w22 * depth + w23
                    at[RUN_VX + p], at[RUN_VY + p], at[RUN_VZ + p] = -fx, -fy, -fz
                nx, ny, nz = l_nx + t * d_nx, l_ny + t * d_ny, l_nz + t * d_nz
                length2 = nx * nx + ny * ny + nz * nz
                inv = 1.0 / math.sqrt(length2)
                unit = length2 > 0.0
                at[RUN_NX + p] = nx * inv if unit else nx
                at[RUN_NY + p] = ny * inv if unit else ny
                at[RUN_NZ + p] = nz * inv if unit else nz
                at[RUN_DEPTH + p] = depth
            for p in range(end - i):
                run_index[0, fill + p] = i + p
                run_index[1, fill + p] = face
            fill += end - i
            if fill == RUN_CHUNK:
                _flush_chunk(row, fill, chunk_obj, run, run_index, lights, view, out)
                fill = 0
        elif not empty:
            others += 1
        elif background:
            # nothing seen: background colour, depth 0, normal 0, ids -1 (as shade_line_plain)
            out_rgb[row, i, 0], out_rgb[row, i, 1], out_rgb[row, i, 2] = bg_r, bg_g, bg_b
            if want_depth:
                out_depth[row, i] = 0.0
            if want_ids:
                out_object[row, i] = -1
                out_face[row, i] = -1
            if want_normal:
                out_normal[row, i, 0], out_normal[row, i, 1], out_normal[row, i, 2] = 0.0, 0.0, 0.0
        i = end
    if fill > 0:
        _flush_chunk(row, fill, chunk_obj, run, run_index, lights, view, out)
    return others


@nb.njit(cache=True, error_model="numpy", inline="always")
def _flush_chunk(row, n, obj, run, run_index, lights, view, out):
    """The model at the chunk's ``n`` pixels (of object ``obj``), and their colours and AOVs written."""
    illuminate_run(
        run, n, obj, lights.rows, lights.materials, lights.ambient, lights.object_light_start, lights.object_light,
        lights.specular_phong,
    )  # fmt: skip
    out_rgb = out.rgb
    for p in range(n):
        # (the per-pixel path composites the base alone: 0 + 1 * r, exactly r)
        i = run_index[0, p]
        out_rgb[row, i, 0], out_rgb[row, i, 1], out_rgb[row, i, 2] = run[RUN_R + p], run[RUN_G + p], run[RUN_B + p]
    if out.depth.shape[0] > 0:
        out_depth = out.depth
        for p in range(n):
            out_depth[row, run_index[0, p]] = run[RUN_DEPTH + p]
    if out.object.shape[0] > 0:
        out_object, out_face = out.object, out.face
        for p in range(n):
            out_object[row, run_index[0, p]] = obj
            out_face[row, run_index[0, p]] = run_index[1, p]
    if out.normal.shape[0] > 0:
        # the shading normal in camera space
        c = V_CAMERA_FROM_WORLD
        c00, c01, c02 = view[c], view[c + 1], view[c + 2]
        c10, c11, c12 = view[c + 3], view[c + 4], view[c + 5]
        c20, c21, c22 = view[c + 6], view[c + 7], view[c + 8]
        out_normal = out.normal
        for p in range(n):
            nx, ny, nz = run[RUN_NX + p], run[RUN_NY + p], run[RUN_NZ + p]
            vnx = c00 * nx + c01 * ny + c02 * nz
            vny = c10 * nx + c11 * ny + c12 * nz
            vnz = c20 * nx + c21 * ny + c22 * nz
            length2 = vnx * vnx + vny * vny + vnz * vnz
            inv = 1.0 / math.sqrt(length2) if length2 > 0.0 else 0.0
            i = run_index[0, p]
            out_normal[row, i, 0], out_normal[row, i, 1], out_normal[row, i, 2] = vnx * inv, vny * inv, vnz * inv


def _shade_line_kernel(shadowed):
    """:func:`shade_line_plain` with the shadows' loss (each shadow light's own term, less what
    passes) taken from every fragment: the kernel of shadowed renders (``shadowed`` True).

    The shading code is written twice on purpose, measured on the timing sphere (Phong,
    400 x 400, one thread, fresh Numba caches; 3.1-3.3 ms before shadows): this kernel with its
    shadow code pruned (by ``shadows is None``, or by ``shadowed`` False) scanned the
    unshadowed image in 5.3-5.8 ms (Numba kept reference counting of the light table's arrays in
    the pixel loop); a kernel calling a separate shadow function scanned it in 3.2-3.4 ms but
    its shadowed renders took 10x longer. Keep the two in step: every test of an unshadowed
    technique runs the plain kernel, every shadow test this one, and a scene whose shadows fall
    nowhere renders the same image with both (tests/test_shadows.py)."""

    @nb.njit(cache=True, error_model="numpy", _nrt=False)
    def shade_line_kernel(
        j, row, spans, fragments, layers, object_mode, corners, surfaces, lights, view, params, out, i0, i1, background,
        shadows, shadow,
    ):  # fmt: skip
        """Shade line ``j`` from its fragment buffer into row ``row`` of the frame buffers, every pixel once.

        ``row`` is ``j`` but for the antialiasing pass, which shades chosen samples of a
        supersampled line ``j`` (a view ``m`` x ``n`` times the image's) into its own scratch rows,
        and pixels ``[i0, i1)`` only (the main pass: the whole line); ``background`` False leaves
        the pixels that hold nothing untouched (the antialiasing pass reads only what it shaded).

        Background where a pixel holds no fragment (colour ``params.background``, depth 0, normal
        0, ids -1). ``layers``, ``object_mode`` and ``corners`` are None when the scene has no
        transparent layer, when every object interpolates as the thesis did, and when no object
        uses mean values: the kernel then compiles without their code (see :func:`scan`).

        ``shadows`` / ``shadow`` (a :class:`ShadowState` and the band's :class:`ShadowLine`, None
        without shadows): a fragment of an object that receives shadows loses, per shadow light, the
        part of that light's own term (flat: at the barycentre; Gouraud: interpolated, light by
        light; Phong: at the point) that the light's transmission there does not pass.
        """
        # every array out of its record once, here: inside the pixel loop a tuple access or an
        # array handed to a helper costs reference counting per pixel (docs/design.md)
        span_poly, left, right, inv_width = spans.poly, spans.left, spans.right, spans.inv_width
        frag_depth, frag_span, frag_count = fragments.depth, fragments.span, fragments.count
        poly_face, face_object, face_side = surfaces.poly_face, surfaces.face_object, surfaces.face_side
        n_face, face_rgb, object_shading = surfaces.n_face, surfaces.face_rgb, surfaces.object_shading
        light_rows, materials, ambient = lights.rows, lights.materials, lights.ambient
        object_lights, light_index, specular_phong = (
            lights.object_light_start,
            lights.object_light,
            lights.specular_phong,
        )
        out_rgb, out_depth, out_normal = out.rgb, out.depth, out.normal
        out_object, out_face = out.object, out.face
        want_depth = out_depth.shape[0] > 0
        want_normal = out_normal.shape[0] > 0
        want_ids = out_object.shape[0] > 0
        normal_col = params.normal_column
        bg_r, bg_g, bg_b = params.background[0], params.background[1], params.background[2]
        # the view as scalars, once: an array handed to an inlined helper inside the pixel loop
        # costs reference counting per pixel (10x on a Gouraud frame)
        perspective = view[V_PERSPECTIVE] != 0.0
        two_over_width, two_over_height = 2.0 / view[V_WIDTH], 2.0 / view[V_HEIGHT]
        inv_x_scale, inv_y_scale = view[V_INV_X_SCALE], view[V_INV_Y_SCALE]
        w = V_WORLD_FROM_CAMERA
        w00, w01, w02, w03 = view[w], view[w + 1], view[w + 2], view[w + 3]
        w10, w11, w12, w13 = view[w + 4], view[w + 5], view[w + 6], view[w + 7]
        w20, w21, w22, w23 = view[w + 8], view[w + 9], view[w + 10], view[w + 11]
        ex, ey, ez = view[V_EYE], view[V_EYE + 1], view[V_EYE + 2]
        fx, fy, fz = view[V_FORWARD], view[V_FORWARD + 1], view[V_FORWARD + 2]
        c = V_CAMERA_FROM_WORLD
        c00, c01, c02 = view[c], view[c + 1], view[c + 2]
        c10, c11, c12 = view[c + 3], view[c + 4], view[c + 5]
        c20, c21, c22 = view[c + 6], view[c + 7], view[c + 8]

        if layers is not None:  # (the opaque kernel compiles without this: layers is None)
            layer_head, layer_depth, layer_span, layer_next = layers.head, layers.depth, layers.span, layers.next
        if corners is not None:  # (compiled only when an object interpolates by mean values)
            corner_attr = corners.corner_attr
            corner_weight = corners.weight
        if shadowed:  # (a constant: the kernel without shadows has none of this)
            receives, face_light_rgb, gouraud_col = shadows.receives, shadows.face_light_rgb, shadows.gouraud_column
            shadow_row, shadow_technique = shadows.light_row, shadows.technique
            through, shadow_acc, buffered, x_scale = shadow.through, shadow.acc, shadow.buffered, shadow.x_scale
            shadow_marked = shadow.marked
            n_shadow_lights = through.shape[0]
            m_depth, m_camera, m_first = shadows.map_depth, shadows.map_camera, shadows.map_light_first
            m_kind, m_params = shadows.map_light_kind, shadows.map_params

        # (no `continue` in the per-pixel loop: an early exit makes Numba keep reference
        # counting of the kernel's arrays inside the loop)
        for i in range(i0, i1):
            layer = -1
            if layers is not None:
                layer = layer_head[i]
            has_base = frag_count[i] > 0
            if has_base or layer >= 0:
                # the pixel's fragments nearest first, the layers then the base, composited front to
                # back: I = sum_n T_n (1 - kt_n) R_n + T_base R_base, T_n the product of the kt in
                # front of layer n (the thesis' back-to-front I_n = (1 - kt_n) R_n + kt_n I_(n-1)).
                # Without layers this is the base alone: 0 + 1 * R, exactly R.
                acc_r = acc_g = acc_b = 0.0
                through_r = through_g = through_b = 1.0
                nearest = True
                more = True
                while more:
                    is_layer = layer >= 0
                    s, z_key = frag_span[0, i], frag_depth[0, i]  # the base, unless a layer comes first
                    if layers is not None:  # (the opaque kernel compiles without this: layers is None)
                        if is_layer:
                            s, z_key = layer_span[layer], layer_depth[layer]
                    face = poly_face[span_poly[s]]
                    obj = face_object[face]
                    technique = object_shading[obj]
                    depth = -1.0 / z_key if perspective else z_key
                    # where the pixel centre lies along its span: screen-space interpolation
                    t = (i + 0.5 - left[s, EDGE_X]) * inv_width[s]
                    mode = SCANLINE
                    if object_mode is not None:
                        mode = object_mode[obj]
                    mean_value = False
                    if corners is not None:
                        mean_value = mode == MEAN_VALUE and technique != FLAT
                    nx = ny = nz = 0.0
                    px = py = pz = vx = vy = vz = 0.0
                    if technique == PHONG or mean_value:
                        # the pixel's camera ray (z = -1) and its surface point at the pixel's depth
                        rx = ((i + 0.5) * two_over_width - 1.0) * inv_x_scale
                        ry = (1.0 - (j + 0.5) * two_over_height) * inv_y_scale
                        if perspective:
                            # world ray direction; the viewer lies straight back along it
                            dx = w00 * rx + w01 * ry - w02
                            dy = w10 * rx + w11 * ry - w12
                            dz = w20 * rx + w21 * ry - w22
                            px, py, pz = ex + depth * dx, ey + depth * dy, ez + depth * dz
                            inv = -1.0 / math.sqrt(rx * rx + ry * ry + 1.0)  # |R d| = |d|
                            vx, vy, vz = dx * inv, dy * inv, dz * inv
                        else:
                            px = w00 * rx + w01 * ry - w02 * depth + w03
                            py = w10 * rx + w11 * ry - w12 * depth + w13
                            pz = w20 * rx + w21 * ry - w22 * depth + w23
                            vx, vy, vz = -fx, -fy, -fz
                    first_corner = n_corners = 0
                    if corners is not None:
                        if mean_value:
                            first_corner, n_corners = mean_value_weights(face, px, py, pz, corners, corner_weight)
                    if technique == FLAT:
                        r, g, b = face_rgb[face, 0], face_rgb[face, 1], face_rgb[face, 2]
                        side = face_side[face]
                        nx, ny, nz = side * n_face[face, 0], side * n_face[face, 1], side * n_face[face, 2]
                    elif technique == GOURAUD:
                        q = RGB_COLUMN
                        r = left[s, q] + t * (right[s, q] - left[s, q])
                        g = left[s, q + 1] + t * (right[s, q + 1] - left[s, q + 1])
                        b = left[s, q + 2] + t * (right[s, q + 2] - left[s, q + 2])
                        if object_mode is not None:
                            if mode == PERSPECTIVE:
                                # colour / depth was interpolated: times the depth is the colour (a
                                # normal needs no restoring: it is only read normalised)
                                r, g, b = r * depth, g * depth, b * depth
                        if normal_col >= 0:
                            q = normal_col
                            nx = left[s, q] + t * (right[s, q] - left[s, q])
                            ny = left[s, q + 1] + t * (right[s, q + 1] - left[s, q + 1])
                            nz = left[s, q + 2] + t * (right[s, q + 2] - left[s, q + 2])
                        if corners is not None:
                            if n_corners > 0:
                                r, g, b = _weighted(corner_attr, corner_weight, first_corner, n_corners, 0)
                                if normal_col >= 0:
                                    nx, ny, nz = _weighted(
                                        corner_attr, corner_weight, first_corner, n_corners, normal_col - EDGE_ATTR
                                    )  # fmt: skip
                    else:
                        q = normal_col
                        nx = left[s, q] + t * (right[s, q] - left[s, q])
                        ny = left[s, q + 1] + t * (right[s, q + 1] - left[s, q + 1])
                        nz = left[s, q + 2] + t * (right[s, q + 2] - left[s, q + 2])
                        if corners is not None:
                            if n_corners > 0:
                                nx, ny, nz = _weighted(
                                    corner_attr, corner_weight, first_corner, n_corners, normal_col - EDGE_ATTR
                                )  # fmt: skip
                        length2 = nx * nx + ny * ny + nz * nz
                        if length2 > 0.0:
                            inv = 1.0 / math.sqrt(length2)
                            nx, ny, nz = nx * inv, ny * inv, nz * inv
                        r, g, b = illuminate(
                            px, py, pz, nx, ny, nz, vx, vy, vz, obj, light_rows, materials, ambient,
                            object_lights, light_index, specular_phong,
                        )  # fmt: skip
                    if shadowed:  # (a constant: the kernel without shadows has none of this)
                        if receives[obj]:
                            if buffered and not is_layer:  # the base's, from count_shadows (marked: not all lit)
                                for sl in range(n_shadow_lights if shadow_marked[i] else 0):
                                    a0, a1, a2 = shadow_acc[sl, 0, i], shadow_acc[sl, 1, i], shadow_acc[sl, 2, i]
                                    if shadow_technique == SHADOW_VOLUMES:
                                        a0, a1, a2 = _transmission(a0, a1, a2, shadow_acc[sl, 3, i])
                                    through[sl, 0], through[sl, 1], through[sl, 2] = a0, a1, a2
                            elif shadow_technique == SHADOW_VOLUMES:
                                _through_at((i + 0.5) * x_scale, z_key, face, shadow, shadows)
                            else:  # a map lookup at the fragment's own point
                                qx, qy, qz = _surface_point(i, j, z_key, view)
                                for sl in range(n_shadow_lights):
                                    visible = map_visibility(
                                        m_depth, m_camera, m_first, m_kind, m_params, sl, qx, qy, qz
                                    )
                                    through[sl, 0] = through[sl, 1] = through[sl, 2] = visible
                            lit = buffered and not is_layer and not shadow_marked[i]
                            for sl in range(0 if lit else n_shadow_lights):
                                tr, tg, tb = through[sl, 0], through[sl, 1], through[sl, 2]
                                if tr < 1.0 or tg < 1.0 or tb < 1.0:  # the light's own term, less what passes
                                    if technique == FLAT:
                                        q = 3 * sl
                                        cr, cg, cb = (
                                            face_light_rgb[face, q],
                                            face_light_rgb[face, q + 1],
                                            face_light_rgb[face, q + 2],
                                        )
                                    elif technique == GOURAUD:
                                        q = gouraud_col + 3 * sl
                                        cr = left[s, q] + t * (right[s, q] - left[s, q])
                                        cg = left[s, q + 1] + t * (right[s, q + 1] - left[s, q + 1])
                                        cb = left[s, q + 2] + t * (right[s, q + 2] - left[s, q + 2])
                                        if object_mode is not None:
                                            if mode == PERSPECTIVE:
                                                cr, cg, cb = cr * depth, cg * depth, cb * depth
                                        if corners is not None:
                                            if n_corners > 0:
                                                cr, cg, cb = _weighted(
                                                    corner_attr, corner_weight, first_corner, n_corners, q - EDGE_ATTR
                                                )  # fmt: skip
                                    else:
                                        cr, cg, cb = light_term(
                                            shadow_row[sl], px, py, pz, nx, ny, nz, vx, vy, vz, obj, light_rows,
                                            materials, specular_phong,
                                        )  # fmt: skip
                                    r -= (1.0 - tr) * cr
                                    g -= (1.0 - tg) * cg
                                    b -= (1.0 - tb) * cb
                    if nearest:  # the AOVs are the nearest surface's
                        nearest = False
                        if want_depth:
                            out_depth[row, i] = depth
                        if want_ids:
                            out_object[row, i] = obj
                            out_face[row, i] = face
                        if want_normal:
                            # the shading normal in camera space
                            vnx = c00 * nx + c01 * ny + c02 * nz
                            vny = c10 * nx + c11 * ny + c12 * nz
                            vnz = c20 * nx + c21 * ny + c22 * nz
                            length2 = vnx * vnx + vny * vny + vnz * vnz
                            inv = 1.0 / math.sqrt(length2) if length2 > 0.0 else 0.0
                            out_normal[row, i, 0], out_normal[row, i, 1], out_normal[row, i, 2] = (
                                vnx * inv, vny * inv, vnz * inv,
                            )  # fmt: skip
                    if layers is not None and is_layer:
                        kr, kg, kb = (
                            materials[obj, M_KT_MAX],
                            materials[obj, M_KT_MAX + 1],
                            materials[obj, M_KT_MAX + 2],
                        )
                        if materials[obj, M_TRANSPARENCY] == KAY_GREENBERG:
                            # Kay-Greenberg: kt from the slant of the unit shading normal to the view axis
                            length2 = nx * nx + ny * ny + nz * nz
                            cos_view = abs(c20 * nx + c21 * ny + c22 * nz)
                            cos_view = min(cos_view / math.sqrt(length2), 1.0) if length2 > 0.0 else 0.0
                            slant = 1.0 - power(1.0 - cos_view, materials[obj, M_KT_POWER])
                            m = M_KT_MIN
                            k0, k1, k2 = materials[obj, m], materials[obj, m + 1], materials[obj, m + 2]
                            kr, kg, kb = (kr - k0) * slant + k0, (kg - k1) * slant + k1, (kb - k2) * slant + k2
                        acc_r += through_r * (1.0 - kr) * r
                        acc_g += through_g * (1.0 - kg) * g
                        acc_b += through_b * (1.0 - kb) * b
                        through_r, through_g, through_b = through_r * kr, through_g * kg, through_b * kb
                        layer = layer_next[layer]
                        if layer < 0 and not has_base:
                            # behind the last layer lies the background
                            acc_r += through_r * bg_r
                            acc_g += through_g * bg_g
                            acc_b += through_b * bg_b
                            more = False
                    else:
                        acc_r += through_r * r
                        acc_g += through_g * g
                        acc_b += through_b * b
                        more = False
                out_rgb[row, i, 0], out_rgb[row, i, 1], out_rgb[row, i, 2] = acc_r, acc_g, acc_b
            elif background:
                # nothing seen: background colour, depth 0, normal 0, ids -1
                out_rgb[row, i, 0], out_rgb[row, i, 1], out_rgb[row, i, 2] = bg_r, bg_g, bg_b
                if want_depth:
                    out_depth[row, i] = 0.0
                if want_ids:
                    out_object[row, i] = -1
                    out_face[row, i] = -1
                if want_normal:
                    out_normal[row, i, 0], out_normal[row, i, 1], out_normal[row, i, 2] = 0.0, 0.0, 0.0

    return shade_line_kernel


shade_line_shadowed = _shade_line_kernel(True)


@nb.njit(cache=True, error_model="numpy", inline="always")
def shade_line(
    j, row, spans, fragments, layers, object_mode, corners, surfaces, lights, view, params, out, i0, i1, background,
    shadows, shadow,
):  # fmt: skip
    """Shade line ``j`` from its fragment buffer into row ``row`` of the frame buffers, every
    pixel once: :func:`shade_line_plain` when ``shadows`` is None (after
    :func:`shade_phong_line`, which shades the opaque Phong pixels by runs, where no object
    interpolates by mean values, and the background: the per-pixel loop runs only where it
    left pixels), else :func:`shade_line_shadowed` (see :func:`_shade_line_kernel`)."""
    if shadows is None:
        others = 1
        if corners is None:
            if params.normal_column >= 0:  # first the pixels that show an opaque Phong surface alone
                others = shade_phong_line(
                    j, row, i0, i1, spans, fragments, layers, surfaces, lights, view, params.normal_column, out,
                    background, params.background,
                )  # fmt: skip
        if others > 0:  # (none left: a line of Phong surfaces and background)
            shade_line_plain(
                j, row, spans, fragments, layers, object_mode, corners, surfaces, lights, view, params, out, i0, i1,
                background,
            )  # fmt: skip
    else:
        shade_line_shadowed(
            j, row, spans, fragments, layers, object_mode, corners, surfaces, lights, view, params, out, i0, i1,
            background, shadows, shadow,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def _clear_line(j, background, out):
    """Line ``j`` with nothing on it: background colour, depth 0, normal 0, ids -1."""
    out_rgb = out.rgb
    out_rgb[j, :, 0], out_rgb[j, :, 1], out_rgb[j, :, 2] = background[0], background[1], background[2]
    if out.depth.shape[0] > 0:
        out.depth[j, :] = 0.0
    if out.object.shape[0] > 0:
        out.object[j, :] = -1
        out.face[j, :] = -1
    if out.normal.shape[0] > 0:
        out.normal[j, :, :] = 0.0


class SampleRows(NamedTuple):
    """Antialiasing's per-band scratch: the ``n`` sub-lines of one pixel row, ``m * W`` samples each.

    The sub-lines are scanlines of the polygons in a raster ``m`` x ``n`` times finer (the scan's
    ``subsamples`` edge table): sample ``(k, u)`` of pixel row ``j`` sits at ``x = (u + 0.5) / m``,
    ``y = j + (k + 0.5) / n`` (CONVENTIONS.md), and the main scan's phases apply to it unchanged:
    the same fill rule at subpixel level, the same depth ties, the same shading.
    """

    active: ActiveEdges
    open_slot: np.ndarray  # (P,) int64
    span_poly: np.ndarray  # (n, S) int64: each sub-line's spans, as Spans
    span_left: np.ndarray  # (n, S, C)
    span_right: np.ndarray  # (n, S, C)
    span_inv_width: np.ndarray  # (n, S)
    span_layer: np.ndarray  # (n, S) int64, (n, 0) in the opaque kernel
    span_layer_key: np.ndarray  # (n, S) or (n, 0)
    depth: np.ndarray  # (n, 1, mW): each sample's nearest opaque fragment, as Fragments
    span: np.ndarray  # (n, 1, mW) int64
    count: np.ndarray  # (n, mW) int64
    coverage: np.ndarray  # (n, mW) int32, or (0, 0) without the coverage AOV
    layer_head: np.ndarray  # (n, mW) int64, (n, 0) in the opaque kernel
    layer_depth: np.ndarray  # (n, pool)
    layer_span: np.ndarray  # (n, pool) int64
    layer_next: np.ndarray  # (n, pool) int64
    shaded: FrameBuffers  # rgb (n, mW, 3): the chosen samples' colours; no AOVs
    fine_view: np.ndarray  # the view of the finer raster
    shade_count: np.ndarray  # (n, mW) int64: the samples to shade, their base count (else 0)
    shade_head: np.ndarray  # (n, mW) int64: their layers (else -1); (n, 0) in the opaque kernel
    groups: np.ndarray  # (W,) int64: per pixel its groups of samples; 0: an interior pixel
    group_sample: np.ndarray  # (W, MAX_SAMPLES) int64: the sample shaded for each group (k * m + q),
    # GROUP_CENTRE: the main pass's value, GROUP_BACKGROUND: nothing seen
    group_count: np.ndarray  # (W, MAX_SAMPLES) int64: the group's samples
    sample_group: np.ndarray  # (MAX_SAMPLES,) int64: scratch, the group of each sample of a pixel
    group_x: np.ndarray  # (MAX_SAMPLES,) float64: scratch, a group's summed sample positions
    group_y: np.ndarray  # (MAX_SAMPLES,) float64
    reps: Representatives  # the opaque kernel's adaptive pass
    n_spans: np.ndarray  # (n,) int64: each sub-line's span count
    group_face: np.ndarray  # (MAX_SAMPLES,) int64: scratch, each group's base face
    chosen: np.ndarray  # (2, n) int64: each sub-line's chosen samples not shaded yet, in [chosen[0, k], chosen[1, k])
    no_masks: np.ndarray  # (0, mW) uint64: the sub-lines' Fragments carry no coverage mask


class Representatives(NamedTuple):
    """The opaque kernel's adaptive antialiasing: one sample per pixel and sub-line, and the edge pixels."""

    depth: np.ndarray  # (n, W)
    face: np.ndarray  # (n, W) int64: the face it sees, -1 none
    cover: np.ndarray  # (n, W) int32: spans covering it (the coverage AOV)
    edge: np.ndarray  # (W,) bool: the row's edge pixels
    next_edge: np.ndarray  # (W + 1,) int64: the first edge pixel at or after each pixel (W: none)
    centre: np.ndarray  # (W,) int64: the face the main pass saw at each pixel centre, -1 none
    differ: np.ndarray  # (W,) bool: some sub-line's representative sees another face than the centre


GROUP_CENTRE, GROUP_BACKGROUND = -2, -1


@nb.njit(cache=True, error_model="numpy")
def sample_rows(line_begin, line_end, width, n_columns, subsamples, layers, view, params, out):
    """A band's :class:`SampleRows` (lines ``[line_begin, line_end)``)."""
    m, n = params.aa_columns, params.aa_rows
    sub_width = width * m
    capacity = subsamples.line_start[line_end * n] - subsamples.line_start[line_begin * n]
    active = ActiveEdges(
        np.empty(capacity, np.int64), np.empty((capacity, n_columns)),
        np.empty(capacity, np.int64), np.empty((capacity, n_columns)),
    )  # fmt: skip
    span_cap = capacity // 2 + 1
    layered = layers is not None
    layer_cap = span_cap if layered else 0
    pool = 4 * sub_width if layered else 0
    shaded = FrameBuffers(
        np.zeros((n, sub_width, 3), np.float32), np.empty((0, 0), np.float32), np.empty((0, 0, 3), np.float32),
        np.empty((0, 0), np.int32), np.empty((0, 0), np.int32), np.empty((0, 0), np.int32),
    )  # fmt: skip
    fine = view.copy()
    fine[V_WIDTH] *= m
    fine[V_HEIGHT] *= n
    coverage_shape = (n, sub_width) if out.coverage.shape[0] > 0 else (0, 0)
    layer_width = sub_width if layered else 0
    reps = Representatives(
        np.empty((n, width)), np.full((n, width), -1, np.int64), np.zeros((n, width), np.int32),
        np.zeros(width, np.bool_), np.full(width + 1, width, np.int64), np.full(width, -1, np.int64),
        np.zeros(width, np.bool_),
    )  # fmt: skip
    return SampleRows(
        active, np.full(params.n_polys, -1, np.int64),
        np.empty((n, span_cap), np.int64), np.empty((n, span_cap, n_columns)), np.empty((n, span_cap, n_columns)),
        np.empty((n, span_cap)), np.empty((n, layer_cap), np.int64), np.empty((n, layer_cap)),
        np.empty((n, 1, sub_width)), np.empty((n, 1, sub_width), np.int64), np.zeros((n, sub_width), np.int64),
        np.zeros(coverage_shape, np.int32),
        np.full((n, layer_width), -1, np.int64), np.empty((n, pool)), np.empty((n, pool), np.int64),
        np.empty((n, pool), np.int64), shaded, fine, np.zeros((n, sub_width), np.int64),
        np.full((n, layer_width), -1, np.int64),
        np.zeros(width, np.int64), np.empty((width, MAX_SAMPLES), np.int64), np.empty((width, MAX_SAMPLES), np.int64),
        np.empty(MAX_SAMPLES, np.int64), np.empty(MAX_SAMPLES), np.empty(MAX_SAMPLES),
        reps, np.zeros(n, np.int64), np.empty(MAX_SAMPLES, np.int64), np.empty((2, n), np.int64),
        np.empty((0, sub_width), np.uint64),
    )  # fmt: skip


def row_layers(rows, k, layers):
    """Sub-line ``k``'s :class:`Layers` from the :class:`SampleRows` (None in the opaque kernel:
    ``layers`` None, chosen by its type as :func:`new_layers` is)."""
    raise NotImplementedError  # only called from compiled code: see _row_layers


@overload(row_layers, jit_options={"cache": True})
def _row_layers(rows, k, layers):
    if isinstance(layers, types.NoneType):
        return lambda rows, k, layers: None
    return lambda rows, k, layers: Layers(
        rows.layer_head[k], rows.layer_depth[k], rows.layer_span[k], rows.layer_next[k]
    )


def shade_layers(rows, k, layers):
    """Sub-line ``k``'s layers of the samples chosen for shading (None in the opaque kernel)."""
    raise NotImplementedError  # only called from compiled code: see _shade_layers


@overload(shade_layers, jit_options={"cache": True}, inline="always")
def _shade_layers(rows, k, layers):
    if isinstance(layers, types.NoneType):
        return lambda rows, k, layers: None

    def make(rows, k, layers):
        return Layers(rows.shade_head[k], rows.layer_depth[k], rows.layer_span[k], rows.layer_next[k])

    return make


@nb.njit(cache=True, error_model="numpy", inline="always")
def _nearer(z, face, held, held_face, empty):
    """Whether a fragment at depth key ``z`` of ``face`` beats the held one (the scan's tie rule)."""
    if empty:
        return True
    tie = DEPTH_TIE * abs(held)
    return z < held - tie or (z <= held + tie and face < held_face)


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def _mark_and_represent(spans, n_spans, poly_face, rep_depth, rep_face, rep_cover, edge, m, smooth_column):
    """One sub-line (opaque kernel): mark the pixels a span boundary falls inside (between two of
    their samples), and resolve one sample per pixel (its ``m // 2``-th) into ``rep_depth`` and
    ``rep_face`` (-1: nothing), counting the spans over it in ``rep_cover`` (empty: no coverage
    AOV): where no boundary falls, every span covering it covers the pixel's ``m`` samples, so it
    sees what they all see (but for two surfaces crossing in depth inside the pixel, which is not
    subdivided). The arrays are the sub-line's own, not the :class:`SampleRows` record: a record
    of some thirty arrays passed to a call costs a reference count on each.

    ``smooth_column`` >= 0: a span end on a smooth edge (that column of its edge row 1.0) marks
    nothing. Its twin face's span starts at the very same x (the two faces' edges are one edge,
    stepped from the same ends), so the samples on either side are covered once, and the
    shading is continuous across it; a silhouette (the twin culled), a crease (other normals)
    or another object's edge still marks its pixel, also at the end of a span that covers no
    sample (a sliver between a smooth edge and the silhouette: the samples beyond it see the
    background)."""
    span_poly, left, right, inv_width = spans.poly, spans.left, spans.right, spans.inv_width
    width = edge.shape[0]
    want_coverage = rep_cover.shape[0] > 0
    rep_face[:] = -1
    if want_coverage:
        rep_cover[:] = 0
    r0 = m // 2
    for s in range(n_spans):
        xl, u0, u1, zl, dzdx = span_pixels(s, left, right, inv_width, width * m)
        if smooth_column >= 0 and u1 == u0:
            # a span between two samples: where it is a sliver between a smooth edge and a
            # silhouette (or a crease), the silhouette is inside the pixel even though the span
            # covers nothing
            if u0 % m != 0 and (left[s, smooth_column] == 0.0 or right[s, smooth_column] == 0.0):
                edge[u0 // m] = True
        if u1 > u0:
            smooth_left = smooth_column >= 0 and left[s, smooth_column] != 0.0
            smooth_right = smooth_column >= 0 and right[s, smooth_column] != 0.0
            if u0 % m != 0 and not smooth_left:
                edge[u0 // m] = True
            if u1 % m != 0 and not smooth_right:
                edge[u1 // m] = True
            face = poly_face[span_poly[s]]
            p0 = max(-((r0 - u0) // m), 0)  # ceil((u0 - r0) / m): the first pixel whose sample is in
            p1 = min(-((r0 - u1) // m), width)
            if p1 > p0:
                # views from the span's first pixel: indices LLVM can see are not negative, so that
                # the loops over pixels nothing holds yet (most, on a mesh) vectorise
                depth_v, face_v, cover_v = rep_depth[p0:p1], rep_face[p0:p1], rep_cover[p0:p1]
                free = True
                for q in range(p1 - p0):
                    free &= face_v[q] < 0
                if free:
                    for q in range(p1 - p0):
                        depth_v[q] = zl + ((p0 + q) * m + r0 + 0.5 - xl) * dzdx
                        face_v[q] = face
                else:
                    for q in range(p1 - p0):
                        z = zl + ((p0 + q) * m + r0 + 0.5 - xl) * dzdx
                        held_face = face_v[q]
                        if _nearer(z, face, depth_v[q], held_face, held_face < 0):
                            depth_v[q], face_v[q] = z, face
                if want_coverage:
                    for q in range(p1 - p0):
                        cover_v[q] += 1


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def _resolve_edge_samples(spans, n_spans, poly_face, depth, span, count, coverage, next_edge, m):
    """One sub-line's samples in the row's edge pixels (opaque kernel): the nearest fragment of
    each (``depth``, ``span``, ``count`` of the sub-line's samples; ``coverage`` its coverage row,
    or empty), as :func:`resolve_visibility` resolves pixels, walking only the edge pixels a span
    crosses (``next_edge``: the first edge pixel at or after each pixel)."""
    span_poly, left, right, inv_width = spans.poly, spans.left, spans.right, spans.inv_width
    width = next_edge.shape[0] - 1
    want_coverage = coverage.shape[0] > 0
    p = next_edge[0]
    while p < width:  # the edge pixels' samples start empty
        for u in range(p * m, (p + 1) * m):
            count[u] = 0
            if want_coverage:
                coverage[u] = 0
        p = next_edge[p + 1]
    for s in range(n_spans):
        xl, u0, u1, zl, dzdx = span_pixels(s, left, right, inv_width, width * m)
        if u1 > u0:
            face = poly_face[span_poly[s]]
            p = next_edge[u0 // m]
            while p * m < u1:
                for u in range(max(u0, p * m), min(u1, (p + 1) * m)):
                    if want_coverage:
                        coverage[u] += 1
                    z = zl + (u + 0.5 - xl) * dzdx
                    held_face = poly_face[span_poly[span[u]]] if count[u] > 0 else -1
                    if _nearer(z, face, depth[u], held_face, count[u] == 0):
                        depth[u], span[u], count[u] = z, s, 1
                p = next_edge[p + 1]


@nb.njit(cache=True, error_model="numpy")
def _pools_grown(rows, pool):
    """``rows`` with layer pools of ``pool`` entries per sub-line, the lists already made kept."""
    n, old = rows.layer_depth.shape
    depth, span, nxt = np.empty((n, pool)), np.empty((n, pool), np.int64), np.empty((n, pool), np.int64)
    depth[:, :old], span[:, :old], nxt[:, :old] = rows.layer_depth, rows.layer_span, rows.layer_next
    r = rows
    return SampleRows(
        r.active, r.open_slot, r.span_poly, r.span_left, r.span_right, r.span_inv_width, r.span_layer,
        r.span_layer_key, r.depth, r.span, r.count, r.coverage, r.layer_head, depth, span, nxt, r.shaded, r.fine_view,
        r.shade_count, r.shade_head, r.groups, r.group_sample, r.group_count, r.sample_group, r.group_x, r.group_y,
        r.reps, r.n_spans, r.group_face, r.chosen, r.no_masks,
    )  # fmt: skip


@nb.njit(cache=True, error_model="numpy", inline="always")
def _same_layers(a, b, span_a, next_a, poly_a, span_b, next_b, poly_b, poly_face):
    """Whether two layer lists (heads ``a`` and ``b`` in their pools) hold the same faces in order."""
    same = True
    while same and a >= 0 and b >= 0:
        same = poly_face[poly_a[span_a[a]]] == poly_face[poly_b[span_b[b]]]
        a, b = next_a[a], next_b[b]
    return same and a < 0 and b < 0


@nb.njit(cache=True, error_model="numpy")
def _sees_centre(sample_poly, sample_span, sample_count, sample_head, sample_layer_span, sample_layer_next, layers,
                 spans, k, u, centre_face, centre_head, poly_face):  # fmt: skip
    """Whether sample ``(k, u)`` sees what the pixel centre sees: its base face and (layers
    kernel) its layers' faces, in order (``layers`` None: the opaque kernel, faces only). The
    ``sample_*`` arrays are the :class:`SampleRows`' spans' polygons, bases and layer lists."""
    face = poly_face[sample_poly[k, sample_span[k, 0, u]]] if sample_count[k, u] > 0 else -1
    same = face == centre_face
    if layers is not None:
        same = same and _same_layers(
            centre_head, sample_head[k, u], layers.span, layers.next, spans.poly, sample_layer_span[k],
            sample_layer_next[k], sample_poly[k], poly_face,
        )  # fmt: skip
    return same


@nb.njit(cache=True, error_model="numpy", inline="always")
def _smooth_twins(a, b, surfaces):
    """Whether faces ``a`` and ``b`` (-1: nothing) meet at a smooth edge this frame: ``b`` is
    ``a``'s twin across one of its edges (:class:`Surfaces`' ``corner_twin``), seen from the
    same side."""
    if a < 0 or b < 0:
        return False
    side = surfaces.face_side
    twin = False
    if side[a] != 0 and side[a] == side[b]:
        for c in range(surfaces.face_start[a], surfaces.face_start[a + 1]):
            twin = twin or surfaces.corner_twin[c] == b
    return twin


@nb.njit(cache=True, error_model="numpy", inline="always")
def _sub_line_spans(rows, k):
    """Sub-line ``k``'s :class:`Spans`, the :class:`SampleRows`' arrays of it."""
    return Spans(
        rows.span_poly[k], rows.span_left[k], rows.span_right[k], rows.span_inv_width[k], rows.span_layer[k],
        rows.span_layer_key[k],
    )  # fmt: skip


@nb.njit(cache=True, error_model="numpy", inline="always")
def _pair_sub_line(line, k, n_sub, subsamples, rows):
    """Sub-line ``k`` (finer scanline ``line``): enter, sort and pair its edges, the main scan's
    phases 1-3; returns ``(spans, n_sub, n_spans)``: its spans, the active edge count and the
    span count (also in ``rows.n_spans``)."""
    spans_k = _sub_line_spans(rows, k)
    n_old = n_sub
    n_sub = enter_edges(line, subsamples, rows.active, n_sub)
    n_spans = 0
    if n_sub > 0:
        sort_active(rows.active, n_old, n_sub)
        n_spans = pair_spans(subsamples.ints[:, EDGE_POLY], rows.active, n_sub, rows.open_slot, spans_k)
    rows.n_spans[k] = n_spans
    return spans_k, n_sub, n_spans


@nb.njit(cache=True, error_model="numpy", inline="always")
def _opaque_sub_line(line, k, n_sub, subsamples, rows, poly_face, m, smooth_column):
    """Sub-line ``k`` (finer scanline ``line``) of the opaque kernel's adaptive pass: enter,
    sort and pair its edges, mark the pixels a span boundary falls inside and resolve one sample
    per pixel (:func:`_mark_and_represent`), step its edges; returns the active edge count.
    Inlined, as :func:`_choose` says why."""
    spans_k, n_sub, n_spans = _pair_sub_line(line, k, n_sub, subsamples, rows)
    reps = rows.reps
    _mark_and_represent(
        spans_k, n_spans, poly_face, reps.depth[k], reps.face[k],
        reps.cover[k] if rows.coverage.shape[0] > 0 else reps.cover[0, :0], reps.edge, m, smooth_column,
    )  # fmt: skip
    return advance_active(line, subsamples, rows.active, n_sub)


@nb.njit(cache=True, error_model="numpy")
def antialias_row(
    j, has_line, n_sub, subsamples, rows, spans, fragments, layers, object_mode, corners, surfaces, lights,
    params, out, shadows, shadow,
):  # fmt: skip
    """Pixel row ``j``'s edge pixels from its ``m`` x ``n`` samples, in the layers kernel (the
    opaque kernel's is :func:`opaque_antialias_row`); returns ``(rows, n_sub)``: the scratch (its
    layer pools may have grown) and the sub-lines' active edge count.

    1. Each of the row's ``n`` sub-lines runs the main scan's phases 1-4 on its ``m * W``
       samples: per sample the nearest opaque fragment and the transparent layers in front of it
       (an A-buffer of samples, in the spirit of Carpenter 1984).
    2. A pixel whose samples all see what its centre sees (the same base face, the same layers'
       faces) is interior: it keeps the main pass's value, bit for bit. Any other is an edge
       pixel: its samples fall into groups that see the same surfaces, and each group is shaded
       once (``params.aa_shading``): AA_CENTRE uses the main pass's value for the centre's group
       and, for the others, the group's sample nearest the pixel centre; AA_CENTROID the
       group's sample nearest the group's centroid (inside the group's surfaces, never
       extrapolated); AA_PER_SAMPLE shades every sample.
    3. The chosen samples are shaded by :func:`shade_line` on the finer raster, and the pixel is
       the mean over its samples (a box filter): each group's colour weighted by its share.

    The AOVs stay the pixel centre's, but ``coverage``: the spans covering each sample, summed
    over the pixel's samples (``m * n`` where one surface covers the whole pixel).
    """
    n = params.aa_rows
    poly_face = surfaces.poly_face
    count, depth, span = rows.count, rows.depth, rows.span
    # 1. the sub-lines: enter, sort, pair, resolve the bases and place the layers
    for k in range(n):
        line = j * n + k
        spans_k, n_sub, n_spans = _pair_sub_line(line, k, n_sub, subsamples, rows)
        frags_k = Fragments(depth[k], span[k], rows.no_masks, count[k], fragments.run, fragments.run_index)
        # every sample: its base and its layers
        if rows.coverage.shape[0] > 0:
            rows.coverage[k, :] = 0
        resolve_visibility(k, spans_k, n_spans, surfaces, frags_k, rows.coverage)
        n_layers, needed = layer_spans(spans_k, n_spans, surfaces, count.shape[1], row_layers(rows, k, layers))
        if needed > rows.layer_depth.shape[1]:
            rows = _pools_grown(rows, max(needed, 2 * rows.layer_depth.shape[1]))
        place_layers(spans_k, n_layers, poly_face, frags_k, row_layers(rows, k, layers))
        n_sub = advance_active(line, subsamples, rows.active, n_sub)
    _antialias_pixels(
        j, has_line, rows, spans, fragments, layers, object_mode, corners, surfaces, lights, params, out, shadows,
        shadow,
    )  # fmt: skip
    return rows, n_sub


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def opaque_antialias_row(
    j, has_line, n_sub, subsamples, rows, spans, fragments, object_mode, corners, surfaces, lights, params, out,
    shadows, shadow,
):  # fmt: skip
    """:func:`antialias_row` in the opaque kernel; returns the sub-lines' active edge count.

    Adaptive: per sub-line the pixels a span boundary falls inside are marked and one sample per
    pixel resolved (:func:`_opaque_sub_line`), then only the edge pixels' samples are resolved,
    grouped and shaded (:func:`_antialias_pixels`). Without reference counting, as
    :func:`_antialias_pixels` is: its pools never grow, so it returns no record (a returned
    record of some forty arrays would be counted up and down at every row).
    """
    m, n = params.aa_columns, params.aa_rows
    rows.reps.edge[:] = False
    for k in range(n):
        n_sub = _opaque_sub_line(j * n + k, k, n_sub, subsamples, rows, surfaces.poly_face, m, params.aa_smooth_column)
    _antialias_pixels(
        j, has_line, rows, spans, fragments, None, object_mode, corners, surfaces, lights, params, out, shadows, shadow
    )  # fmt: skip
    return n_sub


#: The antialiasing pass shades each sub-line's chosen samples in ranges: a chosen sample more
#: than this many samples beyond the range so far shades it first (skipping a sample that holds
#: nothing to shade costs far less than a call of :func:`shade_line`, but a whole sub-line's
#: width of them, from one silhouette to the other, is a tenth of the pass).
AA_SHADE_GAP = 64


@nb.njit(cache=True, error_model="numpy", inline="always")
def _shade_chosen(j, k, rows, fragments, layers, object_mode, corners, surfaces, lights, params, shadows, shadow):
    """Shade sub-line ``k``'s chosen samples in ``[rows.chosen[0, k], rows.chosen[1, k])`` on the
    finer raster (the others hold nothing to shade, and keep what they hold), clear their marks
    and empty the range."""
    lo, hi = rows.chosen[0, k], rows.chosen[1, k]
    if hi > lo:
        spans_k = _sub_line_spans(rows, k)
        frags_k = Fragments(rows.depth[k], rows.span[k], rows.no_masks, rows.shade_count[k], fragments.run,
                            fragments.run_index)  # fmt: skip
        shade_line(
            j * params.aa_rows + k, k, spans_k, frags_k, shade_layers(rows, k, layers), object_mode, corners,
            surfaces, lights, rows.fine_view, params, rows.shaded, lo, hi, False, shadows,
            sample_shadow_line(shadow, params.aa_columns),
        )  # fmt: skip
        shade_count, shade_head = rows.shade_count, rows.shade_head
        for u in range(lo, hi):  # (nowhere else was a mark set)
            shade_count[k, u] = 0
            if layers is not None:
                shade_head[k, u] = -1
    rows.chosen[0, k] = rows.chosen[1, k] = 0


@nb.njit(cache=True, error_model="numpy", inline="always")
def _choose(j, k, u, rows, fragments, layers, object_mode, corners, surfaces, lights, params, shadows, shadow):
    """Mark sample ``(k, u)`` for shading: its base and its layers. The samples come pixel by pixel
    from left to right (in any order inside a pixel); the range so far is shaded first when
    ``u`` lies more than ``AA_SHADE_GAP`` samples beyond it.

    Inlined (as :func:`_shade_chosen`, :func:`_opaque_sub_line` and :func:`shade_line` are): a
    call copies every record it is handed onto the stack, the headers of some forty arrays for
    the :class:`SampleRows` alone, and the calls of these per sample, sub-line and line were 9%
    of a 4x4 Phong frame (perf, the timing sphere at 400 x 400)."""
    chosen = rows.chosen
    lo, hi = chosen[0, k], chosen[1, k]
    if hi > lo and u >= hi + AA_SHADE_GAP:
        _shade_chosen(j, k, rows, fragments, layers, object_mode, corners, surfaces, lights, params, shadows, shadow)
        lo = hi = 0
    if hi <= lo:
        lo, hi = u, u + 1
    if u < lo:
        lo = u
    if u >= hi:
        hi = u + 1
    chosen[0, k], chosen[1, k] = lo, hi
    rows.shade_count[k, u] = rows.count[k, u]
    if layers is not None:
        rows.shade_head[k, u] = rows.layer_head[k, u]


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def _antialias_pixels(
    j, has_line, rows, spans, fragments, layers, object_mode, corners, surfaces, lights, params, out, shadows, shadow,
):  # fmt: skip
    """:func:`antialias_row`'s steps 2 and 3, once the sub-lines are resolved: the edge pixels,
    their groups, the chosen samples' shading and the pixels' means.

    Compiled without reference counting, as the shading kernels are: it allocates nothing (its
    scratch is the :class:`SampleRows`'), and its per-pixel loops read some thirty arrays of that
    record, each read an atomic count up and down otherwise (reference counting was 14% of a 4x4
    Phong frame before this pass and :func:`opaque_antialias_row` ran without it).
    """
    m, n, mode = params.aa_columns, params.aa_rows, params.aa_shading
    width = out.rgb.shape[1]
    total = m * n
    poly_face = surfaces.poly_face
    count, depth, span, n_spans_of = rows.count, rows.depth, rows.span, rows.n_spans
    reps = rows.reps
    no_cover = reps.cover[0, :0]
    if layers is None:
        # the edge pixels: a boundary inside, or a sub-line whose sample sees another face than the
        # centre; then their samples' visibility
        edge, centre, next_edge = reps.edge, reps.centre, reps.next_edge
        centre[:] = -1
        if has_line:
            for i in range(width):
                if fragments.count[i] > 0:
                    centre[i] = poly_face[spans.poly[fragments.span[0, i]]]
        # where some sub-line's sample sees another face than the centre (branch-free: vectorised)
        differ, rep_face = reps.differ, reps.face
        for i in range(width):
            differ[i] = rep_face[0, i] != centre[i]
        for k in range(1, n):
            for i in range(width):
                differ[i] |= rep_face[k, i] != centre[i]
        smooth = params.aa_smooth_column >= 0
        next_edge[width] = width
        for i in range(width - 1, -1, -1):
            is_edge = edge[i]
            if differ[i] and not is_edge:
                is_edge = not smooth
                for k in range(n if smooth else 0):  # a sub-line that sees the centre's face's smooth twin is not one
                    seen = rep_face[k, i]
                    is_edge = is_edge or (seen != centre[i] and not _smooth_twins(centre[i], seen, surfaces))
                edge[i] = is_edge
            next_edge[i] = i if is_edge else next_edge[i + 1]
        for k in range(n):
            spans_k = _sub_line_spans(rows, k)
            _resolve_edge_samples(
                spans_k, n_spans_of[k], poly_face, depth[k, 0], span[k, 0], count[k],
                rows.coverage[k] if rows.coverage.shape[0] > 0 else no_cover, next_edge, m,
            )  # fmt: skip
    # 2. per pixel: interior, or groups of samples that see the same surfaces
    sample_group, gx, gy = rows.sample_group, rows.group_x, rows.group_y
    groups, group_sample, group_count = rows.groups, rows.group_sample, rows.group_count
    layer_head, sample_poly, layer_span, layer_next = rows.layer_head, rows.span_poly, rows.layer_span, rows.layer_next
    group_face = rows.group_face
    # the samples chosen for shading are marked in shade_count and shade_head (they come cleared) by
    # _choose, each sub-line's in ranges shaded and cleared by _shade_chosen (rows.chosen: the one
    # not shaded yet, none at first)
    rows.chosen[:] = 0
    # the opaque kernel visits its edge pixels only (found above), the layers kernel every pixel
    opaque = layers is None
    i = reps.next_edge[0] if opaque else 0
    while i < width:
        centre_face, centre_head = -1, -1
        if has_line:
            if fragments.count[i] > 0:
                centre_face = poly_face[spans.poly[fragments.span[0, i]]]
            if layers is not None:
                centre_head = layers.head[i]
        # interior when, on every sub-line, the pixel's m samples hold one span (or none) of the
        # centre's face, and (layers kernel) each sample's layers are the centre's; the opaque
        # kernel found its edge pixels above
        interior = True
        if layers is None:
            interior = not reps.edge[i]
        for k in range(n if layers is not None else 0):
            base = i * m
            first_count, first_span = count[k, base], span[k, 0, base]
            uniform = True
            for q in range(1, m):
                uniform = uniform and count[k, base + q] == first_count
                uniform = uniform and (first_count == 0 or span[k, 0, base + q] == first_span)
            face = poly_face[rows.span_poly[k, first_span]] if first_count > 0 else -1
            interior = interior and uniform and face == centre_face
        if layers is not None:
            if interior:
                for k in range(n):
                    for q in range(m):
                        interior = interior and _same_layers(
                            centre_head, rows.layer_head[k, i * m + q], layers.span, layers.next, spans.poly,
                            rows.layer_span[k], rows.layer_next[k], rows.span_poly[k], poly_face,
                        )  # fmt: skip
        groups[i] = 0
        if not interior:
            n_groups = 0
            for k in range(n):
                for q in range(m):
                    u = i * m + q
                    face = poly_face[rows.span_poly[k, span[k, 0, u]]] if count[k, u] > 0 else -1
                    head = rows.layer_head[k, u] if layers is not None else -1
                    g = -1
                    h = 0
                    while g < 0 and h < n_groups:
                        r = group_sample[i, h]  # (the group's first sample, for now)
                        rk, ru = r // m, i * m + r % m
                        same = face == group_face[h]
                        if layers is not None:
                            same = same and _same_layers(
                                head, rows.layer_head[rk, ru], rows.layer_span[k], rows.layer_next[k],
                                rows.span_poly[k], rows.layer_span[rk], rows.layer_next[rk], rows.span_poly[rk],
                                poly_face,
                            )  # fmt: skip
                        if same:
                            g = h
                        h += 1
                    if g < 0:
                        g = n_groups
                        n_groups += 1
                        group_sample[i, g] = k * m + q
                        group_face[g] = face
                        group_count[i, g] = 0
                        gx[g] = gy[g] = 0.0
                    sample_group[k * m + q] = g
                    group_count[i, g] += 1
                    gx[g] += q + 0.5
                    gy[g] += k + 0.5
            if n_groups == 1:  # one surface after all (the end of a hidden span marked the pixel)
                first = group_sample[i, 0]
                if _sees_centre(
                    sample_poly, span, count, layer_head, layer_span, layer_next, layers, spans, first // m,
                    i * m + first % m, centre_face, centre_head, poly_face,
                ):  # fmt: skip
                    n_groups = 0  # interior: the main pass's value stays
            # the sample to shade for each group
            for g in range(n_groups):
                first = group_sample[i, g]
                fk, fu = first // m, i * m + first % m
                background = count[fk, fu] == 0
                if layers is not None:
                    background = background and rows.layer_head[fk, fu] < 0
                centre_seen = has_line and (centre_face >= 0 or centre_head >= 0)
                is_centre = False
                if centre_seen and mode == AA_CENTRE:
                    is_centre = _sees_centre(
                        sample_poly, span, count, layer_head, layer_span, layer_next, layers, spans, fk, fu,
                        centre_face, centre_head, poly_face,
                    )  # fmt: skip
                if background:
                    group_sample[i, g] = GROUP_BACKGROUND
                elif is_centre:
                    group_sample[i, g] = GROUP_CENTRE
                elif mode == AA_PER_SAMPLE:
                    for s in range(total):
                        if sample_group[s] == g:  # shaded: its base and its layers
                            sk, su = s // m, i * m + s % m
                            _choose(j, sk, su, rows, fragments, layers, object_mode, corners, surfaces, lights,
                                    params, shadows, shadow)  # fmt: skip
                else:
                    # the group's sample nearest its centroid, or nearest the pixel centre
                    tx, ty = (gx[g] / group_count[i, g], gy[g] / group_count[i, g]) if mode == AA_CENTROID else (
                        0.5 * m, 0.5 * n)  # fmt: skip
                    best, best_d2 = first, math.inf
                    for s in range(total):
                        if sample_group[s] == g:
                            d2 = (s % m + 0.5 - tx) ** 2 + (s // m + 0.5 - ty) ** 2
                            if d2 < best_d2:
                                best, best_d2 = s, d2
                    group_sample[i, g] = best
                    _choose(j, best // m, i * m + best % m, rows, fragments, layers, object_mode, corners, surfaces,
                            lights, params, shadows, shadow)  # fmt: skip
            groups[i] = n_groups
        i = reps.next_edge[i + 1] if opaque else i + 1
    # 3. shade the chosen samples on the finer raster: the ranges not shaded yet
    for k in range(n):
        _shade_chosen(j, k, rows, fragments, layers, object_mode, corners, surfaces, lights, params, shadows, shadow)
    # the edge pixels: the mean of their samples' colours
    shaded = rows.shaded.rgb
    bg_r, bg_g, bg_b = params.background[0], params.background[1], params.background[2]
    i = reps.next_edge[0] if opaque else 0
    while i < width:
        if groups[i] > 0:
            acc_r = acc_g = acc_b = 0.0
            if mode == AA_PER_SAMPLE:
                for s in range(total):
                    k, u = s // m, i * m + s % m
                    seen = count[k, u] > 0  # (every sample that shows anything was shaded)
                    if layers is not None:
                        seen = seen or layer_head[k, u] >= 0
                    if seen:
                        acc_r += shaded[k, u, 0]
                        acc_g += shaded[k, u, 1]
                        acc_b += shaded[k, u, 2]
                    else:  # nothing there: not shaded, the background
                        acc_r += bg_r
                        acc_g += bg_g
                        acc_b += bg_b
            else:
                centre_r, centre_g, centre_b = out.rgb[j, i, 0], out.rgb[j, i, 1], out.rgb[j, i, 2]
                for g in range(groups[i]):
                    s = group_sample[i, g]
                    weight = group_count[i, g]
                    if s == GROUP_BACKGROUND:
                        r, gg, b = bg_r, bg_g, bg_b
                    elif s == GROUP_CENTRE:
                        r, gg, b = centre_r, centre_g, centre_b
                    else:
                        k, u = s // m, i * m + s % m
                        r, gg, b = shaded[k, u, 0], shaded[k, u, 1], shaded[k, u, 2]
                    acc_r += weight * r
                    acc_g += weight * gg
                    acc_b += weight * b
            out.rgb[j, i, 0], out.rgb[j, i, 1], out.rgb[j, i, 2] = acc_r / total, acc_g / total, acc_b / total
        i = reps.next_edge[i + 1] if opaque else i + 1
    for i in range(width if rows.coverage.shape[0] > 0 else 0):  # the coverage AOV
        covered = 0
        if layers is None and not reps.edge[i]:  # every span over the representative covers all m
            for k in range(n):
                covered += m * reps.cover[k, i]
        else:
            for s in range(total):
                covered += rows.coverage[s // m, i * m + s % m]
        out.coverage[j, i] = covered


@nb.njit(cache=True, error_model="numpy", inline="always")
def advance_active(j, edges, active, n_active):
    """Step the active edges from line ``j`` to ``j + 1`` and drop those ending on ``j``.

    The order of the survivors is kept; returns the new length.
    """
    rows, ints = edges.rows, edges.ints
    act_edge, act_row = active.edge, active.row
    n_columns = act_row.shape[1]
    to_step = rows.shape[1] // 2  # (an edge's row: its start, then its step)
    kept = 0
    for a in range(n_active):
        e = act_edge[a]
        if ints[e, EDGE_LAST] > j:
            act_edge[kept] = e
            act_row[kept, EDGE_X] = act_row[a, EDGE_X] + rows[e, to_step + EDGE_X]
            act_row[kept, EDGE_Z] = act_row[a, EDGE_Z] + rows[e, to_step + EDGE_Z]
            for q in range(EDGE_ATTR, n_columns):
                act_row[kept, q] = act_row[a, q] + rows[e, to_step + q]
            kept += 1
    return kept
