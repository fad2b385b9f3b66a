"""Polygon meshes: the thesis' B-rep flavour, a point list and a face list.

A face is a list of vertex indices of any length (3 or more), convex or concave, wound
counter-clockwise when seen from outside so that its Newell normal points outwards. The
primitives (sphere, cylinder, cone, cube, plane) are built in :mod:`scanline.primitives`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Mesh:
    """A polygon mesh in model space.

    Attributes
    ----------
    points : (P, 3) float64
        Vertex positions, model space.
    face_start : (F + 1,) int64
        Face ``f`` uses ``face_vertices[face_start[f]:face_start[f + 1]]``.
    face_vertices : (C,) int64
        Vertex indices of every face corner, face after face.
    normals : (P, 3) float64 or None
        A shading normal per vertex, model space (any non-zero length), used at every corner
        instead of the crease-averaged face normals; None: computed from the faces.
    """

    points: np.ndarray
    face_start: np.ndarray
    face_vertices: np.ndarray
    normals: np.ndarray | None = None

    def __post_init__(self) -> None:
        # read-only, as the frozen record around them: a scene is a value, and the prepare
        # stage's result is reused for the same scene object (prepare.prepared_for), so an
        # array changed in place would render a stale preparation; change a copy instead
        freeze(self.points, self.face_start, self.face_vertices, self.normals)

    @property
    def face_count(self) -> int:
        return len(self.face_start) - 1

    @property
    def edge_count(self) -> int:
        """Distinct undirected edges (an edge shared by two faces counts once).

        Each corner's edge to the next corner is packed into one int64 key,
        ``min * P + max`` (P points), and the distinct keys are counted on a sorted 1-D array:
        O(C log C) on machine integers, not :func:`numpy.unique` on rows.
        """
        a = self.face_vertices
        if len(a) == 0:
            return 0
        starts, ends = self.face_start[:-1], self.face_start[1:]
        nxt = np.arange(1, len(a) + 1)
        nxt[ends - 1] = starts  # each face closes on its first corner
        b = a[nxt]
        keys = np.minimum(a, b) * np.int64(max(len(self.points), 1)) + np.maximum(a, b)  # P <= 2^31: no overflow
        keys.sort()
        return int(np.count_nonzero(keys[1:] != keys[:-1])) + 1

    def faces(self) -> list[np.ndarray]:
        return [self.face_vertices[s:e] for s, e in zip(self.face_start[:-1], self.face_start[1:], strict=True)]


def freeze(*arrays) -> None:
    """Make NumPy arrays read-only in place (None and non-arrays are passed over)."""
    for a in arrays:
        if isinstance(a, np.ndarray):
            a.flags.writeable = False


def offsets_from_lengths(lengths: np.ndarray) -> np.ndarray:
    """``face_start`` (F + 1,) int64 of faces with the given corner counts (F,): 0, then running sums."""
    face_start = np.zeros(len(lengths) + 1, dtype=np.int64)
    np.cumsum(lengths, out=face_start[1:])
    return face_start


def mesh_from_faces(points, faces, normals=None) -> Mesh:
    """Build a :class:`Mesh` from a point array, a list of index lists and optional vertex normals."""
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    face_start = offsets_from_lengths(np.array([len(f) for f in faces], dtype=np.int64))
    face_vertices = (
        np.concatenate([np.asarray(f, dtype=np.int64) for f in faces]) if faces else np.zeros(0, dtype=np.int64)
    )
    if normals is not None:
        normals = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 3)
    return Mesh(points, face_start, face_vertices, normals)
