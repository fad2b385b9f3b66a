"""Triangulation of the prepared polygons, for renderers that only take triangles.

The scanline renderer scan-converts polygons as they are; Mitsuba and the GPU peers need
triangles. Convex faces become fans; concave faces are ear-clipped in their own plane, so
that the triangles cover exactly the polygon the scanline renderer fills.
"""

from __future__ import annotations

import numpy as np

from .prepare import PreparedScene


def triangulate(prepared: PreparedScene) -> tuple[np.ndarray, np.ndarray]:
    """Split every face into triangles of its corners.

    Returns
    -------
    corners : (T, 3) int64
        Corner indices (into ``prepared.corner_vertex`` and ``n_corner_world``) of every
        triangle, wound like its face.
    triangle_face : (T,) int64
        The face each triangle comes from.
    """
    starts = prepared.face_start
    counts = np.diff(starts)
    out, owner = [], []
    # fans for every convex face: corners (s, s+k, s+k+1)
    convex = _convex_faces(prepared)
    fan_faces = np.flatnonzero(convex & (counts >= 3))
    if len(fan_faces):
        n_tri = counts[fan_faces] - 2
        face_of = np.repeat(fan_faces, n_tri)
        k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
        s = starts[face_of]
        out.append(np.stack([s, s + k + 1, s + k + 2], axis=1))
        owner.append(face_of)
    for f in np.flatnonzero(~convex & (counts >= 3)):
        tris = _ear_clip(prepared, int(f))
        if len(tris):
            out.append(tris)
            owner.append(np.full(len(tris), f))
    if not out:
        return np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    corners = np.concatenate(out).astype(np.int64)
    triangle_face = np.concatenate(owner).astype(np.int64)
    order = np.argsort(triangle_face, kind="stable")
    return corners[order], triangle_face[order]


def _projected(prepared: PreparedScene, f: int) -> np.ndarray:
    """The face's corners in 2D, on the coordinate plane its normal is closest to."""
    s, e = prepared.face_start[f], prepared.face_start[f + 1]
    p = prepared.p_world[prepared.corner_vertex[s:e]]
    n = prepared.n_face_world[f]
    drop = int(np.argmax(np.abs(n)))
    keep = [a for a in range(3) if a != drop]
    q = p[:, keep]
    # keep the winding: flip when the dropped axis' normal component is negative
    if n[drop] < 0:
        q = q[:, ::-1]
    return q


def _convex_faces(prepared: PreparedScene) -> np.ndarray:
    """True for faces whose consecutive edges all turn the same way (triangles always).

    Vectorised over the faces of each corner count; the turn direction is read in the plane
    of the coordinate axes the face's normal is closest to, so a projection that reverses
    the winding still counts as convex.
    """
    starts = prepared.face_start
    counts = np.diff(starts)
    convex = counts <= 3
    for k in np.unique(counts[counts > 3]):
        faces = np.flatnonzero(counts == k)
        corners = starts[faces][:, None] + np.arange(k)
        p = prepared.p_world[prepared.corner_vertex[corners]]  # (m, k, 3)
        drop = np.argmax(np.abs(prepared.n_face_world[faces]), axis=1)
        keep = np.array([[1, 2], [0, 2], [0, 1]])[drop]  # (m, 2): the two other axes
        q = np.take_along_axis(p, keep[:, None, :], axis=2)  # (m, k, 2)
        d = np.roll(q, -1, axis=1) - q
        d_next = np.roll(d, -1, axis=1)
        cross = d[..., 0] * d_next[..., 1] - d[..., 1] * d_next[..., 0]  # (m, k)
        tolerance = 1e-12 * np.abs(cross).max(axis=1, initial=1.0)[:, None]
        convex[faces] = np.all(cross >= -tolerance, axis=1) | np.all(cross <= tolerance, axis=1)
    return convex


def _ear_clip(prepared: PreparedScene, f: int) -> np.ndarray:
    """Ear clipping of one simple polygon (counter-clockwise in its projection)."""
    s = int(prepared.face_start[f])
    q = _projected(prepared, f)
    if _signed_area(q) < 0:  # the projection may be clockwise if the face is non-planar
        q = q.copy()
        q[:, 0] = -q[:, 0]
    remaining = list(range(len(q)))
    triangles = []
    guard = 0
    while len(remaining) > 3 and guard < 10 * len(q) ** 2:
        guard += 1
        n = len(remaining)
        for i in range(n):
            a, b, c = remaining[i - 1], remaining[i], remaining[(i + 1) % n]
            if _cross(q[a], q[b], q[c]) <= 0:
                continue  # reflex or flat corner: not an ear
            if any(
                _inside(q[p], q[a], q[b], q[c]) for p in remaining if p not in (a, b, c)
            ):
                continue
            triangles.append((s + a, s + b, s + c))
            remaining.pop(i)
            break
        else:
            break  # self-intersecting or degenerate: fan what is left
    for k in range(1, len(remaining) - 1):
        triangles.append((s + remaining[0], s + remaining[k], s + remaining[k + 1]))
    return np.array(triangles, dtype=np.int64).reshape(-1, 3)


def _signed_area(q: np.ndarray) -> float:
    x, y = q[:, 0], q[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _cross(a, b, c) -> float:
    return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def _inside(p, a, b, c) -> bool:
    return _cross(a, b, p) >= 0 and _cross(b, c, p) >= 0 and _cross(c, a, p) >= 0
