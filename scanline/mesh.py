"""Polygon meshes (the thesis' B-rep flavour: a point list and a face list) and primitives.

A face is a list of vertex indices of any length (3 or more), convex or concave, wound
counter-clockwise when seen from outside so that its Newell normal points outwards.
Primitives are centred at the origin inside the unit cube ``[-0.5, 0.5]^3``.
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
    """

    points: np.ndarray
    face_start: np.ndarray
    face_vertices: np.ndarray

    @property
    def face_count(self) -> int:
        return len(self.face_start) - 1

    @property
    def edge_count(self) -> int:
        """Distinct undirected edges (an edge shared by two faces counts once)."""
        a = self.face_vertices
        starts, ends = self.face_start[:-1], self.face_start[1:]
        nxt = np.arange(1, len(a) + 1)
        nxt[ends - 1] = starts  # each face closes on its first corner
        pairs = np.sort(np.stack([a, a[nxt]], axis=1), axis=1)
        return len(np.unique(pairs, axis=0))

    def faces(self) -> list[np.ndarray]:
        return [self.face_vertices[s:e] for s, e in zip(self.face_start[:-1], self.face_start[1:], strict=True)]


def mesh_from_faces(points, faces) -> Mesh:
    """Build a :class:`Mesh` from a point array and a list of index lists."""
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    lengths = np.array([len(f) for f in faces], dtype=np.int64)
    face_start = np.zeros(len(faces) + 1, dtype=np.int64)
    np.cumsum(lengths, out=face_start[1:])
    face_vertices = (
        np.concatenate([np.asarray(f, dtype=np.int64) for f in faces]) if faces else np.zeros(0, dtype=np.int64)
    )
    return Mesh(points, face_start, face_vertices)


def _uniform_mesh(points: np.ndarray, faces: np.ndarray) -> Mesh:
    """A mesh whose faces all have the same corner count: ``faces`` is (F, k) int."""
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    count, k = faces.shape
    return Mesh(
        np.ascontiguousarray(points, dtype=np.float64),
        np.arange(0, k * count + 1, k, dtype=np.int64),
        faces.ravel(),
    )


def _concatenate(*parts: Mesh) -> Mesh:
    """Faces of several meshes over one shared point array (all parts hold the same points)."""
    starts = [parts[0].face_start]
    for part in parts[1:]:
        starts.append(part.face_start[1:] + starts[-1][-1])
    return Mesh(parts[0].points, np.concatenate(starts), np.concatenate([p.face_vertices for p in parts]))


def sphere(slices: int = 38, stacks: int = 20) -> Mesh:
    """UV sphere of radius 0.5, poles on the y axis, triangles at the poles.

    ``slices * stacks`` faces: the thesis sphere (38 x 20) has 760.
    """
    theta = np.linspace(0.0, np.pi, stacks + 1)[1:-1]  # polar angle of the interior rings
    phi = np.arange(slices) * (2.0 * np.pi / slices)
    ring = np.stack(
        [
            np.outer(np.sin(theta), np.cos(phi)),
            np.repeat(np.cos(theta)[:, None], slices, axis=1),
            -np.outer(np.sin(theta), np.sin(phi)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    points = 0.5 * np.vstack([[0.0, 1.0, 0.0], ring, [0.0, -1.0, 0.0]])
    north, south = 0, len(points) - 1
    s = np.arange(slices)
    s1 = (s + 1) % slices

    def at(r, k):
        return 1 + r * slices + k

    top = np.stack([np.full(slices, north), at(0, s), at(0, s1)], axis=1)
    r = np.arange(stacks - 2)[:, None]
    quads = np.stack([at(r, s), at(r + 1, s), at(r + 1, s1), at(r, s1)], axis=-1).reshape(-1, 4)
    bottom = np.stack([at(stacks - 2, s), np.full(slices, south), at(stacks - 2, s1)], axis=1)
    parts = [_uniform_mesh(points, top)]
    if len(quads):
        parts.append(_uniform_mesh(points, quads))
    parts.append(_uniform_mesh(points, bottom))
    return _concatenate(*parts)


def cylinder(sides: int = 20) -> Mesh:
    """Cylinder of radius 0.5 and height 1 about the y axis: ``sides`` quads and 2 caps."""
    phi = np.arange(sides) * (2.0 * np.pi / sides)
    circle = np.stack([0.5 * np.cos(phi), np.zeros(sides), -0.5 * np.sin(phi)], axis=1)
    points = np.vstack([circle + [0.0, 0.5, 0.0], circle - [0.0, 0.5, 0.0]])
    s = np.arange(sides)
    s1 = (s + 1) % sides
    wall = _uniform_mesh(points, np.stack([s, sides + s, sides + s1, s1], axis=1))
    top = _uniform_mesh(points, s[None, :])  # counter-clockwise from +y
    bottom = _uniform_mesh(points, (sides + s[::-1])[None, :])  # counter-clockwise from -y
    return _concatenate(wall, top, bottom)


def cone(sides: int = 20) -> Mesh:
    """Cone with apex at y = 0.5 and a base of radius 0.5 at y = -0.5."""
    phi = np.arange(sides) * (2.0 * np.pi / sides)
    base = np.stack([0.5 * np.cos(phi), np.full(sides, -0.5), -0.5 * np.sin(phi)], axis=1)
    points = np.vstack([base, [[0.0, 0.5, 0.0]]])
    s = np.arange(sides)
    wall = _uniform_mesh(points, np.stack([s, (s + 1) % sides, np.full(sides, sides)], axis=1))
    return _concatenate(wall, _uniform_mesh(points, s[::-1][None, :]))


def cube() -> Mesh:
    """Unit cube ``[-0.5, 0.5]^3``: 8 points, 6 quads."""
    points = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float64)
    # index = 4*ix + 2*iy + iz
    faces = [
        [4, 6, 7, 5],  # +x
        [0, 1, 3, 2],  # -x
        [2, 3, 7, 6],  # +y
        [0, 4, 5, 1],  # -y
        [1, 5, 7, 3],  # +z
        [0, 2, 6, 4],  # -z
    ]
    return mesh_from_faces(points, faces)


def plane(divisions: int = 1) -> Mesh:
    """Square ``[-0.5, 0.5]^2`` in the xz plane facing +y, split into ``divisions^2`` quads."""
    t = np.linspace(-0.5, 0.5, divisions + 1)
    xs, zs = np.meshgrid(t, t, indexing="ij")
    points = np.stack([xs.ravel(), np.zeros(xs.size), zs.ravel()], axis=1)
    n = divisions + 1
    i, k = np.meshgrid(np.arange(divisions), np.arange(divisions), indexing="ij")
    a = (i * n + k).ravel()
    return _uniform_mesh(points, np.stack([a, a + 1, a + n + 1, a + n], axis=1))


PRIMITIVES = {"sphere": sphere, "cylinder": cylinder, "cone": cone, "cube": cube, "plane": plane}
