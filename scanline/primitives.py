"""The primitives a scene file may name, one registry entry each.

Each :class:`Primitive` holds what every reader needs: the builder, its parameters with
their defaults, the counts the built mesh will have (so a scene's budget is checked before
anything is built) and whether the polygons stand for a curved surface. The scene schema, the
mesh budget, the Mitsuba converter and the report read :data:`PRIMITIVES`; a new primitive is
one builder and one entry here (and its keys in :class:`scanline.scene.spec.ObjectSpec`).

Primitives are centred at the origin inside the unit cube ``[-0.5, 0.5]^3``; faces are wound
counter-clockwise seen from outside.

    >>> from scanline.primitives import PRIMITIVES
    >>> sphere = PRIMITIVES["sphere"]
    >>> sphere.parameters, sphere.counts(sphere.parameters), sphere.curved
    ({'slices': 38, 'stacks': 20}, (724, 760, 2964), True)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .mesh import Mesh, mesh_from_faces


@dataclass(frozen=True)
class Primitive:
    """One primitive a scene may name.

    Attributes
    ----------
    name : str
        The name scene files use (``primitive = "sphere"``).
    build : callable
        ``build(**parameters) -> Mesh``, model space.
    parameters : dict of str to int
        The builder's keyword parameters and their defaults, in the order the scene format
        lists them; a scene object may set exactly these keys.
    counts : callable
        ``counts(parameters) -> (points, faces, corners)`` of the mesh ``build`` makes,
        computed without building it.
    curved : bool
        True when the polygons tessellate a curved surface (sphere, cylinder, cone), False when
        they are the exact shape (cube, plane).
    """

    name: str
    build: Callable[..., Mesh]
    parameters: dict[str, int]
    counts: Callable[[dict], tuple[int, int, int]]
    curved: bool


# --- builders ------------------------------------------------------------------------------------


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
    """Cone with apex at y = 0.5 and a base of radius 0.5 at y = -0.5: ``sides`` triangles and the base.

    Every side has its own apex point (``sides`` copies of ``(0, 0.5, 0)``): the true cone has
    no normal at its apex, and one point shared by all the sides would give each side's apex
    corner a crease average of its neighbours, tilted towards +y (Phong ``y`` 0.485-0.497 at
    mid-height against the true 0.447). On its own, the apex corner takes its side's face
    normal, the true normal of the side's middle ruling to ``(pi / sides)^2``.
    """
    phi = np.arange(sides) * (2.0 * np.pi / sides)
    base = np.stack([0.5 * np.cos(phi), np.full(sides, -0.5), -0.5 * np.sin(phi)], axis=1)
    points = np.vstack([base, np.tile([0.0, 0.5, 0.0], (sides, 1))])
    s = np.arange(sides)
    wall = _uniform_mesh(points, np.stack([s, (s + 1) % sides, sides + s], axis=1))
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


# --- counts: (points, faces, corners) of each builder's mesh, without building it ---------------


def _sphere_counts(params: dict) -> tuple[int, int, int]:
    s, t = params["slices"], params["stacks"]
    return s * (t - 1) + 2, s * t, 6 * s + 4 * s * (t - 2)  # two triangle fans and t - 2 rings of quads


def _cylinder_counts(params: dict) -> tuple[int, int, int]:
    n = params["sides"]
    return 2 * n, n + 2, 6 * n  # n wall quads and two n-gon caps


def _cone_counts(params: dict) -> tuple[int, int, int]:
    n = params["sides"]
    return 2 * n, n + 1, 4 * n  # n base points and n apex copies; n wall triangles and one n-gon base


def _cube_counts(params: dict) -> tuple[int, int, int]:
    return 8, 6, 24


def _plane_counts(params: dict) -> tuple[int, int, int]:
    d = params["divisions"]
    return (d + 1) ** 2, d * d, 4 * d * d


# --- the registry --------------------------------------------------------------------------------

PRIMITIVES: dict[str, Primitive] = {
    p.name: p
    for p in (
        Primitive("sphere", sphere, {"slices": 38, "stacks": 20}, _sphere_counts, curved=True),
        Primitive("cylinder", cylinder, {"sides": 20}, _cylinder_counts, curved=True),
        Primitive("cone", cone, {"sides": 20}, _cone_counts, curved=True),
        Primitive("cube", cube, {}, _cube_counts, curved=False),
        Primitive("plane", plane, {"divisions": 1}, _plane_counts, curved=False),
    )
}
"""Every primitive by name, in the order the scene format lists them."""
