"""Clip stage: polygons against the view volume in homogeneous coordinates, then to raster.

Each kept face is clipped (Sutherland-Hodgman) against five planes of camera space:

    near:    depth - near >= 0
    left:    w + x_scale * x >= 0        right:  w - x_scale * x >= 0
    bottom:  w + y_scale * y >= 0        top:    w - y_scale * y >= 0

with ``w = depth`` (perspective) or ``w = 1`` (parallel). The plane functions are linear in
camera space, so a new vertex and its attributes are interpolated linearly in 3D along the
clipped edge. Polygons crossing the eye plane or lying behind the camera thus render
correctly instead of wrapping around. A face wholly inside skips the clipper.

The surviving polygons are projected to raster space (origin top-left, y down) with the depth
key the Z-buffer compares: ``-1 / depth`` (perspective; affine in screen space, smaller is
nearer) or ``depth`` (parallel).

References
----------
Sutherland, I. E., Hodgman, G. W. (1974). Reentrant polygon clipping. CACM 17(1).
Blinn, J. F., Newell, M. E. (1978). Clipping using homogeneous coordinates. SIGGRAPH.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

N_PLANES = 5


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
    """

    poly_start: np.ndarray
    poly_face: np.ndarray
    x_raster: np.ndarray
    y_raster: np.ndarray
    z_key: np.ndarray
    attr: np.ndarray

    @property
    def count(self) -> int:
        return len(self.poly_start) - 1


def clip_and_project(face_side, face_start, corner_vertex, p_world, corner_attr, view) -> RasterPolygons:
    """Clip every kept face to the view volume and project it to raster space."""
    arrays = _clip_and_project(
        face_side, face_start, corner_vertex, p_world, corner_attr,
        np.ascontiguousarray(view.camera_from_world[:3, :]), view.x_scale, view.y_scale,
        view.perspective, view.near, float(view.width_px), float(view.height_px),
    )  # fmt: skip
    return RasterPolygons(*arrays)


@nb.njit(cache=True, inline="always")
def _plane(k, x, y, depth, x_scale, y_scale, perspective, near):
    w = depth if perspective else 1.0
    if k == 0:
        return depth - near
    if k == 1:
        return w + x_scale * x
    if k == 2:
        return w - x_scale * x
    if k == 3:
        return w + y_scale * y
    return w - y_scale * y


@nb.njit(cache=True)
def _clip_and_project(
    face_side, face_start, corner_vertex, p_world, corner_attr, camera_from_world,
    x_scale, y_scale, perspective, near, width, height,
):  # fmt: skip
    n_faces = len(face_side)
    n_attr = corner_attr.shape[1]
    cap = len(corner_vertex) + N_PLANES * n_faces
    poly_start = np.empty(n_faces + 1, np.int64)
    poly_face = np.empty(n_faces, np.int64)
    out = np.empty((cap, 3 + n_attr))  # x, y, depth in camera space, then the attributes
    max_corners = 0
    for f in range(n_faces):
        max_corners = max(max_corners, face_start[f + 1] - face_start[f])
    # two ping-pong buffers for the clipper
    buf_a = np.empty((max_corners + N_PLANES, 3 + n_attr))
    buf_b = np.empty((max_corners + N_PLANES, 3 + n_attr))
    n_polys = 0
    n_out = 0
    poly_start[0] = 0
    for f in range(n_faces):
        if face_side[f] == 0:
            continue
        s, e = face_start[f], face_start[f + 1]
        n = e - s
        inside_mask = (1 << N_PLANES) - 1
        outside_all = inside_mask  # bit k set while every vertex so far is outside plane k
        needs_clip = 0
        for c in range(n):
            p = p_world[corner_vertex[s + c]]
            x = camera_from_world[0, 0] * p[0] + camera_from_world[0, 1] * p[1] + camera_from_world[0, 2] * p[2] + camera_from_world[0, 3]
            y = camera_from_world[1, 0] * p[0] + camera_from_world[1, 1] * p[1] + camera_from_world[1, 2] * p[2] + camera_from_world[1, 3]
            z = camera_from_world[2, 0] * p[0] + camera_from_world[2, 1] * p[1] + camera_from_world[2, 2] * p[2] + camera_from_world[2, 3]
            buf_a[c, 0], buf_a[c, 1], buf_a[c, 2] = x, y, -z
            for k in range(n_attr):
                buf_a[c, 3 + k] = corner_attr[s + c, k]
            outside = 0
            for k in range(N_PLANES):
                if _plane(k, x, y, -z, x_scale, y_scale, perspective, near) < 0.0:
                    outside |= 1 << k
            outside_all &= outside
            needs_clip |= outside
        if outside_all != 0:
            continue  # wholly outside one plane
        src, dst = buf_a, buf_b
        for k in range(N_PLANES):
            if not (needs_clip >> k) & 1:
                continue
            m = 0
            for c in range(n):
                a = src[c]
                b = src[(c + 1) % n]
                da = _plane(k, a[0], a[1], a[2], x_scale, y_scale, perspective, near)
                db = _plane(k, b[0], b[1], b[2], x_scale, y_scale, perspective, near)
                if da >= 0.0:
                    dst[m] = a
                    m += 1
                if (da >= 0.0) != (db >= 0.0):
                    t = da / (da - db)
                    for q in range(3 + n_attr):
                        dst[m, q] = a[q] + t * (b[q] - a[q])
                    m += 1
            n = m
            src, dst = dst, src
            if n < 3:
                break
        if n < 3:
            continue
        for c in range(n):
            out[n_out + c] = src[c]
        n_out += n
        poly_face[n_polys] = f
        n_polys += 1
        poly_start[n_polys] = n_out
    x_raster = np.empty(n_out)
    y_raster = np.empty(n_out)
    z_key = np.empty(n_out)
    for v in range(n_out):
        depth = out[v, 2]
        w = depth if perspective else 1.0
        x_raster[v] = (x_scale * out[v, 0] / w + 1.0) * 0.5 * width
        y_raster[v] = (1.0 - y_scale * out[v, 1] / w) * 0.5 * height
        z_key[v] = -1.0 / depth if perspective else depth
    attr = np.ascontiguousarray(out[:n_out, 3:])
    return poly_start[: n_polys + 1].copy(), poly_face[:n_polys].copy(), x_raster, y_raster, z_key, attr
