"""How attributes are interpolated inside a polygon: the three modes and what each needs.

``scanline`` (the thesis): the attributes at a polygon's corners are interpolated linearly in
screen space along its edges, then along each span between the two edges crossing the
scanline. Inside a polygon of more than three corners the value at a point then depends on
which edges the scanline crosses there, so it moves when the camera rolls; inside a concave
polygon a span may join edges from opposite sides of a notch. Neither is perspective-correct.

``perspective``: the same walk, with every attribute divided by the vertex depth before the
walk and multiplied back by the pixel's depth (``attr / depth`` and ``1 / depth`` are affine
in screen space, exactly as the depth key). Triangles then interpolate barycentrically on the
surface; polygons of more corners still depend on the roll.

``mean-value``: at the pixel's surface point, the mean value coordinates of the face's corners
(Floater 2003), computed in an orthonormal frame of the face's plane: smooth inside any simple
polygon, concave included, reproducing linear functions, equal to barycentric coordinates in a
triangle, and independent of the camera (nothing of the screen enters). Costs a loop over the
face's corners per pixel (``docs/scene-format.md`` gives the measured cost).

References
----------
Floater, M. S. (2003). Mean value coordinates. Computer Aided Geometric Design 20(1).
Hormann, K., Floater, M. S. (2006). Mean value coordinates for arbitrary planar polygons.
ACM Transactions on Graphics 25(4).
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from . import kernel_cache  # noqa: F401  (first: the kernels' cache stamp, scanline/kernel_cache.py)
from .scan import MEAN_VALUE, MV_COLUMNS, PERSPECTIVE, SCANLINE, CornerFrames
from .scene.limits import INTERPOLATIONS

INTERPOLATION_CODES = {"scanline": SCANLINE, "perspective": PERSPECTIVE, "mean-value": MEAN_VALUE}
assert tuple(INTERPOLATION_CODES) == INTERPOLATIONS


class InterpolationTable(NamedTuple):
    """What the scan needs to interpolate as the plan says (both None: the thesis' walk).

    Attributes
    ----------
    object_mode : (O,) int64 or None
        Each object's SCANLINE, PERSPECTIVE or MEAN_VALUE code; None when all are SCANLINE.
    corners : scan.CornerFrames or None
        A frame for every face of a mean-value object; None when no object is one.
    """

    object_mode: np.ndarray | None
    corners: CornerFrames | None

    def face_over_depth(self, face_object: np.ndarray) -> np.ndarray | None:
        """(F,) bool: the faces whose attributes the clip stage divides by depth (None: none)."""
        if self.object_mode is None:
            return None
        return self.object_mode[face_object] == PERSPECTIVE


def interpolation_table(
    modes, face_object, face_start, corner_vertex, p_world, n_face, corner_attr
) -> InterpolationTable:
    """What the scan needs to interpolate each object as ``modes`` say.

    Parameters
    ----------
    modes : sequence of str
        Each object's mode (:attr:`~scanline.pipeline.RenderPlan.interpolation`).
    face_object, face_start, corner_vertex, p_world, n_face
        The prepared faces (:class:`~scanline.prepare.PreparedScene`).
    corner_attr : (C, A) float64
        What every corner carries into the scan (read at the mean-value faces' corners).
    """
    if all(mode == "scanline" for mode in modes):
        return InterpolationTable(None, None)
    object_mode = np.array([INTERPOLATION_CODES[m] for m in modes], np.int64)
    face_mean_value = object_mode[face_object] == MEAN_VALUE
    if not face_mean_value.any():
        return InterpolationTable(object_mode, None)
    frame, uv = _frames(face_start, corner_vertex, p_world, n_face, face_mean_value)
    counts = np.diff(face_start)
    max_corners = int(counts.max()) if len(counts) else 1
    corners = CornerFrames(
        face_start=face_start,
        face_frame=frame,
        corner_uv=uv,
        corner_attr=np.ascontiguousarray(corner_attr),
        max_corners=max_corners,
        weight=np.empty((max_corners, MV_COLUMNS)),
    )
    return InterpolationTable(object_mode, corners)


@nb.njit(cache=True, error_model="numpy")
def _frames(face_start, corner_vertex, p_world, n_face, face_mean_value):
    """Per face an origin (its first corner) and unit axes u, w of its plane, and its corners
    in them. u runs to the corner farthest from the origin (projected on the plane), w = n x u."""
    n_faces = len(face_start) - 1
    frame = np.zeros((n_faces, 9))
    uv = np.zeros((len(corner_vertex), 2))
    for f in range(n_faces):
        nx, ny, nz = n_face[f, 0], n_face[f, 1], n_face[f, 2]
        if not face_mean_value[f] or nx * nx + ny * ny + nz * nz == 0.0:
            continue
        s, e = face_start[f], face_start[f + 1]
        o = corner_vertex[s]
        ox, oy, oz = p_world[o, 0], p_world[o, 1], p_world[o, 2]
        ux = uy = uz = 0.0
        best = 0.0
        for c in range(s + 1, e):
            v = corner_vertex[c]
            dx, dy, dz = p_world[v, 0] - ox, p_world[v, 1] - oy, p_world[v, 2] - oz
            along = dx * nx + dy * ny + dz * nz
            dx, dy, dz = dx - along * nx, dy - along * ny, dz - along * nz
            d2 = dx * dx + dy * dy + dz * dz
            if d2 > best:
                best, ux, uy, uz = d2, dx, dy, dz
        if best == 0.0:
            continue
        length = np.sqrt(best)
        ux, uy, uz = ux / length, uy / length, uz / length
        wx, wy, wz = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
        frame[f, 0], frame[f, 1], frame[f, 2] = ox, oy, oz
        frame[f, 3], frame[f, 4], frame[f, 5] = ux, uy, uz
        frame[f, 6], frame[f, 7], frame[f, 8] = wx, wy, wz
        for c in range(s, e):
            v = corner_vertex[c]
            dx, dy, dz = p_world[v, 0] - ox, p_world[v, 1] - oy, p_world[v, 2] - oz
            uv[c, 0] = dx * ux + dy * uy + dz * uz
            uv[c, 1] = dx * wx + dy * wy + dz * wz
    return frame, uv
