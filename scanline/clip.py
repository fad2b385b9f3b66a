"""Clip stage: polygons against the near plane in camera space, then to the image in raster.

Each kept face is clipped (Sutherland-Hodgman) in two steps:

1. against the near plane ``depth >= near`` in camera space, where the plane function is
   linear, so a new vertex and its attributes are interpolated linearly in 3D along the
   clipped edge. Polygons crossing the eye plane or lying behind the camera thus render
   correctly instead of wrapping around;
2. after projection to raster space (origin top-left, y down), against the image rectangle
   ``0 <= x <= W``, ``0 <= y <= H``, interpolating position, depth key and attributes
   linearly in screen space. Since the scan interpolates in screen space too, clipping a
   triangle at the border does not change a single value inside it, and coordinates stay
   bounded however close to the eye a vertex lies.

A face wholly inside skips both clippers; a face wholly outside one plane is dropped, and so is
a face whose projection has no area (all corners within ``FLAT_PX`` of one line). The
depth key the Z-buffer compares is ``-1 / depth`` (perspective; affine in screen space,
smaller is nearer) or ``depth`` (parallel).

References
----------
Sutherland, I. E., Hodgman, G. W. (1974). Reentrant polygon clipping. CACM 17(1).
Blinn, J. F., Newell, M. E. (1978). Clipping using homogeneous coordinates. SIGGRAPH.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from . import kernel_cache  # noqa: F401  (first: the kernels' cache stamp, scanline/kernel_cache.py)

N_PLANES = 5
# below this many faces the stage runs on one thread (waking the others costs more), above it
# in chunks of CHUNK faces (the cull stage's figures)
PARALLEL_MIN_ITEMS = 16384
CHUNK = 4096
# a projected face whose corners all lie within this many pixels of one line has no area
FLAT_PX = 1e-9


@dataclass(frozen=True)
class RasterPolygons:
    """Clipped polygons in raster space (plain data between the clip and edge stages).

    Attributes
    ----------
    poly_start : (P + 1,) int64
        Polygon ``p`` has vertices ``poly_start[p]:poly_start[p + 1]``.
    poly_face : (P,) int64
        The prepared face each polygon comes from.
    x_raster, y_raster : (N,) float64
        Vertex positions in pixels.
    z_key : (N,) float64
        Depth key, affine in screen space (see module docstring).
    attr : (N, A) float64
        Attributes interpolated in screen space (Gouraud colour, Phong normal, ...).
    poly_clipped : (P,) bool
        Whether the polygon went through the clipper (it crossed the near plane or an image
        border); an unclipped polygon's vertices are its face's corners, in order.
    """

    poly_start: np.ndarray
    poly_face: np.ndarray
    x_raster: np.ndarray
    y_raster: np.ndarray
    z_key: np.ndarray
    attr: np.ndarray
    poly_clipped: np.ndarray

    @property
    def count(self) -> int:
        return len(self.poly_start) - 1


def clip_and_project(
    face_side, face_start, corner_vertex, p_world, corner_attr, view, face_over_depth=None, *, sub_rows=0
) -> RasterPolygons:
    """Clip every kept face to the view volume and project it to raster space.

    ``sub_rows`` >= 1 also drops every polygon that crosses no scanline centre ``j + 0.5`` and,
    for ``sub_rows`` > 1, no centre of the antialiasing's sub-lines either (the edge table of
    the raster ``sub_rows`` times finer in y): such a polygon gets no edge in either table and
    covers no sample, so it could only cost. On a mesh finer than the pixels that is most
    faces (two in three of the million-face terrain's at 400 x 400). 0 keeps every polygon that
    has area.

    ``face_over_depth`` (F,) bool marks the faces interpolated with perspective correction:
    under a perspective view their attributes leave this stage divided by the vertex depth
    (``attr / depth``, affine in screen space like the depth key ``-1 / depth``), the scan
    multiplies them back at each pixel. None: no face.
    """
    if face_over_depth is None or not view.perspective:
        face_over_depth = np.zeros(len(face_side), np.bool_)
    args = (
        face_side, face_start, corner_vertex, p_world, corner_attr, face_over_depth,
        np.ascontiguousarray(view.camera_from_world[:3, :]), view.x_scale, view.y_scale,
        view.perspective, view.near, float(view.width_px), float(view.height_px), int(sub_rows),
    )  # fmt: skip
    if len(face_side) < PARALLEL_MIN_ITEMS:
        arrays = _clip_and_project(*args)
    else:
        arrays = _clip_and_project_parallel(*args, CHUNK)
    return RasterPolygons(*arrays)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _plane(k, v, near, width, height):
    """Signed distance of vertex record ``v`` to clip plane ``k`` (>= 0 inside).

    Plane 0 is the near plane on a camera-space record (x, y, depth, ...); planes 1-4 are the
    image borders on a raster-space record (x, y, z_key, ...).
    """
    if k == 0:
        return v[2] - near
    if k == 1:
        return v[0]
    if k == 2:
        return width - v[0]
    if k == 3:
        return v[1]
    return height - v[1]


@nb.njit(cache=True, error_model="numpy")
def _clip_polygon(k, src, dst, n, near, width, height):
    """Sutherland-Hodgman against plane ``k``: ``src[:n]`` -> ``dst``; returns the new count."""
    m = 0
    width_rec = src.shape[1]
    for c in range(n):
        a = src[c]
        b = src[(c + 1) % n]
        da = _plane(k, a, near, width, height)
        db = _plane(k, b, near, width, height)
        if da >= 0.0:
            for q in range(width_rec):  # (a row assignment may copy through a temporary: no NRT here)
                dst[m, q] = a[q]
            m += 1
        if (da >= 0.0) != (db >= 0.0):
            # interpolate from the inside end: the polygon on the other side of a shared edge
            # walks it the other way and must get the very same vertex (no crack, no overlap)
            if da >= 0.0:
                inner, outer, d_in, d_out = a, b, da, db
            else:
                inner, outer, d_in, d_out = b, a, db, da
            t = d_in / (d_in - d_out)
            for q in range(width_rec):
                dst[m, q] = inner[q] + t * (outer[q] - inner[q])
            m += 1
    return m


@nb.njit(cache=True, error_model="numpy", inline="always")
def _crosses_a_line(y_lo, y_hi):
    """Whether ``y_lo <= j + 0.5 < y_hi`` for some whole ``j``: a polygon spanning
    ``[y_lo, y_hi]`` has an edge active on some line (the edge stage's test, ``edges._edge_lines``,
    over the union of its edges)."""
    return math.ceil(y_hi - 0.5) - 1 >= math.ceil(y_lo - 0.5)


@nb.njit(cache=True, error_model="numpy")
def _flat_in_raster(src, n):
    """True when every raster vertex lies within ``FLAT_PX`` of one line: a zero-area face.

    Such a face (collinear corners, a face seen exactly edge-on) covers no pixel centre by the
    fill rule, but its crossings, rounded apart by an ulp, could pair into spans containing
    the centres that lie exactly on the line; it is dropped instead.
    """
    # the chord from vertex 0 to the vertex farthest from it, then the widest offset from it
    far, far_d2 = 0, 0.0
    for c in range(1, n):
        d2 = (src[c, 0] - src[0, 0]) ** 2 + (src[c, 1] - src[0, 1]) ** 2
        if d2 > far_d2:
            far, far_d2 = c, d2
    if far_d2 == 0.0:
        return True
    ux, uy = src[far, 0] - src[0, 0], src[far, 1] - src[0, 1]
    width = 0.0
    for c in range(1, n):
        width = max(width, abs(ux * (src[c, 1] - src[0, 1]) - uy * (src[c, 0] - src[0, 0])))
    return width <= FLAT_PX * math.sqrt(far_d2)


@nb.njit(cache=True, error_model="numpy")
def _clip_face(
    f, face_start, corner_vertex, p_world, corner_attr, over_depth, m, buf_a, buf_b, n_attr,
    x_scale, y_scale, perspective, near, width, height,
):  # fmt: skip
    """Clip face ``f`` (the slow path: it crosses the near plane or an image border).

    Returns its vertex count, 0 when nothing is left; the vertices are left in ``buf_a``.
    """
    s, e = face_start[f], face_start[f + 1]
    n = e - s
    # to camera space: (x, y, depth)
    behind = 0
    for c in range(n):
        v = corner_vertex[s + c]
        px, py, pz = p_world[v, 0], p_world[v, 1], p_world[v, 2]
        buf_a[c, 0] = m[0, 0] * px + m[0, 1] * py + m[0, 2] * pz + m[0, 3]
        buf_a[c, 1] = m[1, 0] * px + m[1, 1] * py + m[1, 2] * pz + m[1, 3]
        buf_a[c, 2] = -(m[2, 0] * px + m[2, 1] * py + m[2, 2] * pz + m[2, 3])
        for k in range(n_attr):
            buf_a[c, 3 + k] = corner_attr[s + c, k]
        if buf_a[c, 2] < near:
            behind += 1
    if behind == n:
        return 0  # wholly on the near plane's wrong side
    src, dst = buf_a, buf_b
    flipped = False
    if behind > 0:
        n = _clip_polygon(0, src, dst, n, near, width, height)
        src, dst = dst, src
        flipped = not flipped
        if n < 3:
            return 0
    # to raster space: (x, y, depth key)
    outside_all = 15
    needs_clip = 0
    for c in range(n):
        depth = src[c, 2]
        w = depth if perspective else 1.0
        src[c, 0] = (x_scale * src[c, 0] / w + 1.0) * 0.5 * width
        src[c, 1] = (1.0 - y_scale * src[c, 1] / w) * 0.5 * height
        src[c, 2] = -1.0 / depth if perspective else depth
        if over_depth:  # after the near plane (linear in 3D), before the borders (in screen space)
            for k in range(n_attr):
                src[c, 3 + k] /= depth
        # outside bits of planes 1-4 (x >= 0, x <= W, y >= 0, y <= H), as in _plane
        x, y = src[c, 0], src[c, 1]
        outside = (x < 0.0) | ((width - x < 0.0) << 1) | ((y < 0.0) << 2) | ((height - y < 0.0) << 3)
        outside_all &= outside
        needs_clip |= outside
    if outside_all != 0:
        return 0  # wholly off one side of the image
    for k in range(1, N_PLANES):
        if (needs_clip >> (k - 1)) & 1:
            n = _clip_polygon(k, src, dst, n, near, width, height)
            src, dst = dst, src
            flipped = not flipped
            if n < 3:
                return 0
    if flipped:
        for c in range(n):
            for q in range(src.shape[1]):
                buf_a[c, q] = src[c, q]
    return n


@nb.njit(cache=True, error_model="numpy")
def _clip_and_project(
    face_side, face_start, corner_vertex, p_world, corner_attr, face_over_depth, camera_from_world,
    x_scale, y_scale, perspective, near, width, height, sub_rows,
):  # fmt: skip
    """Every face, on one thread: the stage's arrays (see :class:`RasterPolygons`)."""
    n_faces = len(face_side)
    n_attr = corner_attr.shape[1]
    poly_start = np.empty(n_faces + 1, np.int64)
    poly_face = np.empty(n_faces, np.int64)
    poly_clipped = np.empty(n_faces, np.bool_)
    out = np.empty((_capacity(face_start, 0, n_faces), 3 + n_attr))  # raster x, y, depth key, attributes
    poly_start[0] = 0
    buf_a, buf_b = _buffers(face_start, 0, n_faces, 3 + n_attr)
    vertex_raster = np.empty((len(p_world), 4))
    vertex_inside = np.empty(len(p_world), np.bool_)
    _project_vertices(
        0, len(p_world), p_world, camera_from_world, x_scale, y_scale, perspective, near, width, height,
        vertex_raster, vertex_inside,
    )  # fmt: skip
    n_polys, n_out = _clip_range(
        0, n_faces, face_side, face_start, corner_vertex, p_world, corner_attr, face_over_depth, camera_from_world,
        x_scale, y_scale, perspective, near, width, height, sub_rows, out, 0, poly_start, poly_face, poly_clipped, 0,
        buf_a, buf_b, vertex_raster, vertex_inside,
    )  # fmt: skip
    return _split(out[:n_out], poly_start[: n_polys + 1].copy(), poly_face[:n_polys].copy(),
                  poly_clipped[:n_polys].copy())  # fmt: skip


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _clip_and_project_parallel(
    face_side, face_start, corner_vertex, p_world, corner_attr, face_over_depth, camera_from_world,
    x_scale, y_scale, perspective, near, width, height, sub_rows, chunk,
):  # fmt: skip
    """:func:`_clip_and_project` on every thread: chunks of ``chunk`` faces clip into their
    own stretch of one buffer (room for all their corners and every clipper's new ones), then
    the stretches are packed in chunk order, so the result is the serial kernel's, bit for bit,
    whatever the number of threads."""
    n_faces = len(face_side)
    n_attr = corner_attr.shape[1]
    n_chunks = (n_faces + chunk - 1) // chunk
    room = np.zeros(n_chunks + 1, np.int64)  # where each chunk's stretch of `out` starts
    for c in range(n_chunks):
        room[c + 1] = room[c] + _capacity(face_start, c * chunk, min(n_faces, (c + 1) * chunk))
    out = np.empty((room[n_chunks], 3 + n_attr))
    local_start = np.empty(n_faces + n_chunks, np.int64)  # per chunk: its polygons' starts, from 0
    local_face = np.empty(n_faces, np.int64)
    local_clipped = np.empty(n_faces, np.bool_)
    made = np.zeros((n_chunks, 2), np.int64)  # polygons and vertices each chunk kept
    n_vertices = len(p_world)
    vertex_raster = np.empty((n_vertices, 4))
    vertex_inside = np.empty(n_vertices, np.bool_)
    for c in nb.prange((n_vertices + chunk - 1) // chunk):
        _project_vertices(
            c * chunk, min(n_vertices, (c + 1) * chunk), p_world, camera_from_world, x_scale, y_scale, perspective,
            near, width, height, vertex_raster, vertex_inside,
        )  # fmt: skip
    for c in nb.prange(n_chunks):
        f0, f1 = c * chunk, min(n_faces, (c + 1) * chunk)
        local_start[f0 + c] = 0
        buf_a, buf_b = _buffers(face_start, f0, f1, 3 + n_attr)
        made[c, 0], made[c, 1] = _clip_range(
            f0, f1, face_side, face_start, corner_vertex, p_world, corner_attr, face_over_depth, camera_from_world,
            x_scale, y_scale, perspective, near, width, height, sub_rows, out, room[c], local_start[f0 + c:],
            local_face, local_clipped, f0, buf_a, buf_b, vertex_raster, vertex_inside,
        )  # fmt: skip
    polys_before = np.zeros(n_chunks + 1, np.int64)
    vertices_before = np.zeros(n_chunks + 1, np.int64)
    for c in range(n_chunks):
        polys_before[c + 1] = polys_before[c] + made[c, 0]
        vertices_before[c + 1] = vertices_before[c] + made[c, 1]
    n_polys, n_out = polys_before[n_chunks], vertices_before[n_chunks]
    # packed straight into the stage's arrays (one pass over the vertices, not a packed copy
    # and then _split's: on a million faces each pass is a hundred megabytes written)
    x_raster, y_raster, z_key = np.empty(n_out), np.empty(n_out), np.empty(n_out)
    attr = np.empty((n_out, n_attr))
    poly_start = np.empty(n_polys + 1, np.int64)
    poly_face = np.empty(n_polys, np.int64)
    poly_clipped = np.empty(n_polys, np.bool_)
    poly_start[0] = 0
    for c in nb.prange(n_chunks):
        f0 = c * chunk
        for r in range(made[c, 1]):
            row, at = room[c] + r, vertices_before[c] + r
            x_raster[at], y_raster[at], z_key[at] = out[row, 0], out[row, 1], out[row, 2]
            for q in range(n_attr):
                attr[at, q] = out[row, 3 + q]
        for k in range(made[c, 0]):
            poly_face[polys_before[c] + k] = local_face[f0 + k]
            poly_clipped[polys_before[c] + k] = local_clipped[f0 + k]
            poly_start[polys_before[c] + k + 1] = vertices_before[c] + local_start[f0 + c + k + 1]
    return poly_start, poly_face, x_raster, y_raster, z_key, attr, poly_clipped


@nb.njit(cache=True, error_model="numpy")
def _capacity(face_start, f0, f1):
    """Rows the clipped faces ``[f0, f1)`` can need: their corners, and one new corner per
    clipping plane and face."""
    return face_start[f1] - face_start[f0] + N_PLANES * (f1 - f0)


@nb.njit(cache=True, error_model="numpy")
def _buffers(face_start, f0, f1, width_rec):
    """The clipper's two ping-pong buffers for faces ``[f0, f1)``: room for the largest face's
    corners and one new corner per clipping plane."""
    max_corners = 0
    for f in range(f0, f1):
        max_corners = max(max_corners, face_start[f + 1] - face_start[f])
    return np.empty((max_corners + N_PLANES, width_rec)), np.empty((max_corners + N_PLANES, width_rec))


@nb.njit(cache=True, error_model="numpy")
def _split(out, poly_start, poly_face, poly_clipped):
    """The stage's arrays from the packed vertex rows (x, y, depth key, then attributes)."""
    x_raster = out[:, 0].copy()
    y_raster = out[:, 1].copy()
    z_key = out[:, 2].copy()
    attr = np.ascontiguousarray(out[:, 3:])
    return poly_start, poly_face, x_raster, y_raster, z_key, attr, poly_clipped


@nb.njit(cache=True, error_model="numpy")
def _project_vertices(
    v0, v1, p_world, camera_from_world, x_scale, y_scale, perspective, near, width, height, vertex_raster,
    vertex_inside,
):  # fmt: skip
    """Vertices ``[v0, v1)`` in raster space, once per vertex rather than once per face corner
    (a mesh's vertex is the corner of four faces or six): ``vertex_raster`` rows (x, y, depth key,
    depth), ``vertex_inside`` in front of the near plane and inside the image. The same
    arithmetic as :func:`_clip_face`'s, so a clipped face and its unclipped neighbour share
    their vertices bit for bit."""
    m = camera_from_world
    # the view matrix in registers: Numba cannot tell that the stores leave it unchanged, so
    # read from the array it would be loaded again at every vertex
    m00, m01, m02, m03 = m[0, 0], m[0, 1], m[0, 2], m[0, 3]
    m10, m11, m12, m13 = m[1, 0], m[1, 1], m[1, 2], m[1, 3]
    m20, m21, m22, m23 = m[2, 0], m[2, 1], m[2, 2], m[2, 3]
    for v in range(v0, v1):
        px, py, pz = p_world[v, 0], p_world[v, 1], p_world[v, 2]
        x = m00 * px + m01 * py + m02 * pz + m03
        y = m10 * px + m11 * py + m12 * pz + m13
        depth = -(m20 * px + m21 * py + m22 * pz + m23)
        w = depth if perspective else 1.0
        xr = (x_scale * x / w + 1.0) * 0.5 * width
        yr = (1.0 - y_scale * y / w) * 0.5 * height
        vertex_inside[v] = depth >= near and 0.0 <= xr <= width and 0.0 <= yr <= height
        vertex_raster[v, 0], vertex_raster[v, 1] = xr, yr
        vertex_raster[v, 2] = -1.0 / depth if perspective else depth
        vertex_raster[v, 3] = depth


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def _clip_range(
    f0, f1, face_side, face_start, corner_vertex, p_world, corner_attr, face_over_depth, camera_from_world,
    x_scale, y_scale, perspective, near, width, height, sub_rows, out, out_base, poly_start, poly_face, poly_clipped,
    face_base, buf_a, buf_b, vertex_raster, vertex_inside,
):  # fmt: skip
    """Clip and project faces ``[f0, f1)`` into ``out`` from row ``out_base``: polygon ``k``
    of the range is face ``poly_face[face_base + k]`` (``poly_clipped[face_base + k]``: whether it
    was clipped) with vertices ``out[out_base +
    poly_start[k] : out_base + poly_start[k + 1]]`` (``poly_start[0]`` is 0, set by the caller).
    ``buf_a`` and ``buf_b`` are the clipper's two ping-pong buffers (:func:`_buffers`);
    ``vertex_raster`` and ``vertex_inside`` the vertices' projections (:func:`_project_vertices`).
    ``sub_rows`` > 0 drops the polygons that cross no scanline centre and, when above 1, no
    centre of the ``sub_rows`` sub-lines per scanline either (see :func:`clip_and_project`).
    Returns (polygons, vertex rows) kept.

    Compiled without reference counting (as the scan's per-line kernels, docs/design.md): it
    allocates nothing and returns no array, and every face's helper call would otherwise count
    the buffers it is handed.
    """
    n_attr = corner_attr.shape[1]
    m = camera_from_world
    n_polys = 0
    n_out = 0
    for f in range(f0, f1):
        n = 0
        if face_side[f] != 0:
            s, e = face_start[f], face_start[f + 1]
            n = e - s
            # fast path: a face wholly in front of the near plane and inside the image needs no
            # clipper, only its vertices' projections (nearly every face of a scene)
            inside = True
            over_depth = face_over_depth[f]
            y_lo, y_hi = np.inf, -np.inf
            for c in range(n):
                v = corner_vertex[s + c]
                inside = inside and vertex_inside[v]
                buf_a[c, 0] = vertex_raster[v, 0]
                buf_a[c, 1] = vertex_raster[v, 1]
                buf_a[c, 2] = vertex_raster[v, 2]
                y_lo, y_hi = min(y_lo, vertex_raster[v, 1]), max(y_hi, vertex_raster[v, 1])
            if not inside:
                n = _clip_face(
                    f, face_start, corner_vertex, p_world, corner_attr, over_depth, m, buf_a, buf_b, n_attr,
                    x_scale, y_scale, perspective, near, width, height,
                )  # fmt: skip
                if n >= 3:
                    y_lo, y_hi = buf_a[0, 1], buf_a[0, 1]
                    for c in range(1, n):
                        y_lo, y_hi = min(y_lo, buf_a[c, 1]), max(y_hi, buf_a[c, 1])
            # a polygon that crosses no scanline centre (nor, antialiased, no sub-line centre)
            # gets no edge and covers no sample: dropped here, before it costs a row of every
            # later stage (most faces of a mesh finer than the pixels)
            if n >= 3 and sub_rows > 0 and not (
                _crosses_a_line(y_lo, y_hi) or (sub_rows > 1 and _crosses_a_line(y_lo * sub_rows, y_hi * sub_rows))
            ):
                n = 0
            if n >= 3 and inside:  # the attributes, for a kept unclipped face only
                for c in range(n):
                    scale = 1.0 / vertex_raster[corner_vertex[s + c], 3] if over_depth else 1.0
                    for k in range(n_attr):
                        buf_a[c, 3 + k] = corner_attr[s + c, k] * scale
            if n >= 3 and _flat_in_raster(buf_a, n):
                n = 0
        if n >= 3:
            for c in range(n):
                for q in range(3 + n_attr):
                    out[out_base + n_out + c, q] = buf_a[c, q]
            n_out += n
            poly_face[face_base + n_polys] = f
            poly_clipped[face_base + n_polys] = not inside
            n_polys += 1
            poly_start[n_polys] = n_out
    return n_polys, n_out
