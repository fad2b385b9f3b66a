"""Prepare stage: every object's mesh in world space, merged, with its normals.

This is the geometry both renderers share. The scanline renderer continues from here
(cull, clip, edge table, scan); the Mitsuba converter triangulates the same faces with the
same per-corner normals, so that a comparison measures the technique and not the input.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from functools import cached_property

import numba as nb
import numpy as np

from . import kernel_cache  # noqa: F401  (first: the kernels' cache stamp, scanline/kernel_cache.py)
from .scene.model import Scene

SHADING_CODES = {"flat": 0, "gouraud": 1, "phong": 2}


@dataclass(frozen=True)
class PreparedScene:
    """All objects merged into one polygon soup, world space.

    Attributes
    ----------
    p_world : (V, 3) float64
        Vertex positions, world space (vertices of all objects, object after object).
    face_start : (F + 1,) int64
        Face ``f`` has corners ``face_start[f]:face_start[f + 1]``.
    corner_vertex : (C,) int64
        Index into ``p_world`` of every corner, each face wound counter-clockwise seen from
        outside in world space: an object whose transform mirrors (negative determinant) has
        each face's corners reversed, first corner kept (:func:`reversed_corner_order`), so
        its normals point outwards. Faces and their vertices keep their mesh order.
    face_object : (F,) int32
        Object index of every face (scene order).
    face_local : (F,) int32
        Index of every face inside its object's mesh (the ``face`` AOV).
    n_face_world : (F, 3) float64
        Unit Newell normal of every face (zeros for a degenerate face).
    p_centroid_world : (F, 3) float64
        Barycentre of every face: the mean of its vertices (where flat shading is evaluated).
    n_corner_world : (C, 3) float64
        Unit shading normal of every corner: the face normal for flat objects; for smooth
        objects the average of the normals of the faces around the vertex whose angle to this
        face's normal is below the object's crease angle, or the mesh's own vertex normals
        (:attr:`Mesh.normals`) where it brings them.
    object_shading : (O,) int32
        0 flat, 1 gouraud, 2 phong (:data:`SHADING_CODES`).
    object_closed : (O,) bool
    object_vertex_start : (O + 1,) int64
        Object ``o`` owns vertices ``object_vertex_start[o]:object_vertex_start[o + 1]``.
    object_lo_world, object_hi_world : (O, 3) float64
        Axis-aligned bounds of every object (zeros for an empty one).
    corner_slot : (C,) int64, slot_corner, slot_face : (S,) int64
        Gouraud objects' shading slots: corners at one vertex with bit-identical normals get
        the same colour, so the shade stage evaluates each slot once (``slot_corner[s]`` is a
        corner of slot ``s``, ``slot_face[s]`` its face) and hands it to its corners; a smooth
        mesh has one slot per vertex instead of one per corner. -1 for the corners of other
        objects; empty arrays when no object is Gouraud-shaded.
    """

    p_world: np.ndarray
    face_start: np.ndarray
    corner_vertex: np.ndarray
    face_object: np.ndarray
    face_local: np.ndarray
    n_face_world: np.ndarray
    p_centroid_world: np.ndarray
    n_corner_world: np.ndarray
    object_shading: np.ndarray
    object_closed: np.ndarray
    object_vertex_start: np.ndarray
    object_lo_world: np.ndarray
    object_hi_world: np.ndarray
    corner_slot: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    slot_corner: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    slot_face: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def face_count(self) -> int:
        return len(self.face_start) - 1

    @cached_property
    def corner_twin(self) -> np.ndarray:
        """(C,) int64: per corner, the face across the edge from it to the face's next corner
        when that face continues the surface smoothly, else -1 (:func:`smooth_twins`). Made on
        first use (antialiasing asks for it) and kept with the prepared geometry."""
        return smooth_twins(self.face_start, self.corner_vertex, self.n_corner_world, self.face_object,
                            self.object_shading)  # fmt: skip


#: Prepared scenes kept for the scenes still alive: (scene weak reference, shading, prepared).
_KEPT: list[tuple[weakref.ref, str | None, PreparedScene]] = []
KEEP_PREPARED = 4  # the most recent scenes and shadings whose prepared geometry is kept


def prepared_for(scene: Scene, *, shading: str | None = None) -> PreparedScene:
    """:func:`prepare_scene`, once per scene object and shading override.

    A :class:`~scanline.scene.Scene` is an immutable value, so what the prepare stage makes of
    it cannot change: ``scanline.render(scene, options)`` called again for the same scene (an
    animation of the camera, a parameter sweep) reuses it instead of transforming every vertex
    and computing every normal again. Kept for the :data:`KEEP_PREPARED` most recent
    (scene, shading) pairs, and only while the scene object lives (a weak reference). What
    the stage reads cannot change under it: the records are frozen and their arrays (the
    meshes' points, faces and normals, each object's transform) read-only, so a changed scene
    is a new object (``dataclasses.replace``) and is prepared anew.
    """
    for i, (ref, kept_shading, prepared) in enumerate(_KEPT):
        if ref() is scene and kept_shading == shading:
            _KEPT.insert(0, _KEPT.pop(i))
            return prepared
    prepared = prepare_scene(scene, shading=shading)
    _KEPT[:] = [entry for entry in _KEPT if entry[0]() is not None][: KEEP_PREPARED - 1]
    _KEPT.insert(0, (weakref.ref(scene), shading, prepared))
    return prepared


def prepare_scene(scene: Scene, *, shading: str | None = None) -> PreparedScene:
    """Transform every object to world space and compute its face and corner normals.

    A mirroring transform (``det(world_from_model[:3, :3]) < 0``) reverses each face's corner
    order, so that a mirrored object is wound, culled and lit as the object it now is.

    Parameters
    ----------
    scene : Scene
    shading : {"flat", "gouraud", "phong"} or None
        Override every object's shading technique (None keeps the scene's).
    """
    points, starts, corners, face_object, face_local = [], [np.zeros(1, np.int64)], [], [], []
    crease_cos, shading_codes, closed, vertex_starts = [], [], [], [0]
    given_normals = []  # (first corner, (C_o, 3) world normals) of meshes that bring their own
    vertex_base = corner_base = 0
    for index, obj in enumerate(scene.objects):
        mesh = obj.mesh
        m = obj.world_from_model
        points.append(mesh.points @ m[:3, :3].T + m[:3, 3])
        face_vertices = mesh.face_vertices
        if np.linalg.det(m[:3, :3]) < 0.0:
            # a mirroring transform turns counter-clockwise faces clockwise: wind them back
            face_vertices = face_vertices[reversed_corner_order(mesh.face_start)]
        corners.append(face_vertices + vertex_base)
        if mesh.normals is not None and technique_of(obj, shading) != "flat":
            # normals transform by the inverse transpose (a mirror or a non-uniform scale included)
            n_world = mesh.normals @ np.linalg.inv(m[:3, :3])
            length = np.linalg.norm(n_world, axis=1, keepdims=True)
            n_world = np.divide(n_world, length, out=np.full_like(n_world, np.nan), where=length > 0)
            given_normals.append((corner_base, n_world[face_vertices]))
        starts.append(mesh.face_start[1:] + corner_base)
        face_object.append(np.full(mesh.face_count, index, np.int32))
        face_local.append(np.arange(mesh.face_count, dtype=np.int32))
        technique = technique_of(obj, shading)
        shading_codes.append(SHADING_CODES[technique])
        # flat objects use the face normal at every corner: a crease angle of zero
        crease_cos.append(2.0 if technique == "flat" else math.cos(math.radians(obj.crease_angle_deg)))
        closed.append(obj.closed)
        vertex_base += len(mesh.points)
        corner_base += len(mesh.face_vertices)
        vertex_starts.append(vertex_base)

    p_world = np.concatenate(points) if points else np.zeros((0, 3))
    face_start = np.concatenate(starts)
    corner_vertex = np.concatenate(corners) if corners else np.zeros(0, np.int64)
    face_object = np.concatenate(face_object) if face_object else np.zeros(0, np.int32)
    n_face, centroid = face_normals_and_centroids(p_world, face_start, corner_vertex)
    n_corner = corner_normals(
        p_world.shape[0], face_start, corner_vertex, n_face,
        np.asarray(crease_cos, np.float64)[face_object] if len(face_object) else np.zeros(0),
    )  # fmt: skip
    for first, n_given in given_normals:
        known = ~np.isnan(n_given[:, 0])  # a zero-length normal in a file: keep the computed one
        n_corner[first : first + len(n_given)][known] = n_given[known]
    object_shading = np.asarray(shading_codes, np.int32)
    corner_slot, slot_corner, slot_face = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    if np.any(object_shading == SHADING_CODES["gouraud"]):
        gouraud = object_shading[face_object] == SHADING_CODES["gouraud"]
        corner_slot, slot_corner = shading_slots(p_world.shape[0], face_start, corner_vertex, n_corner, gouraud)
        slot_face = np.searchsorted(face_start, slot_corner, side="right") - 1
    return PreparedScene(
        p_world=p_world,
        face_start=face_start,
        corner_vertex=corner_vertex,
        face_object=face_object,
        face_local=np.concatenate(face_local) if face_local else np.zeros(0, np.int32),
        n_face_world=n_face,
        p_centroid_world=centroid,
        n_corner_world=n_corner,
        object_shading=object_shading,
        object_closed=np.asarray(closed, np.bool_),
        object_vertex_start=np.asarray(vertex_starts, np.int64),
        object_lo_world=np.array([pts.min(axis=0) if len(pts) else np.zeros(3) for pts in points]).reshape(-1, 3),
        object_hi_world=np.array([pts.max(axis=0) if len(pts) else np.zeros(3) for pts in points]).reshape(-1, 3),
        corner_slot=corner_slot,
        slot_corner=slot_corner,
        slot_face=slot_face,
    )


@nb.njit(cache=True, error_model="numpy")
def shading_slots(n_vertices, face_start, corner_vertex, n_corner, face_gouraud):
    """The Gouraud corners' shading slots (see :class:`PreparedScene`): ``(corner_slot, slot_corner)``.

    Corners are grouped by vertex; within a vertex, a corner joins the first slot whose normal
    is bit for bit its own (a crease gives a vertex one slot per side of it).
    """
    n_corners = len(corner_vertex)
    corner_slot = np.full(n_corners, -1, np.int64)
    # the corners of Gouraud faces, grouped by vertex (counting sort)
    start = np.zeros(n_vertices + 1, np.int64)
    for f in range(len(face_start) - 1):
        if face_gouraud[f]:
            for c in range(face_start[f], face_start[f + 1]):
                start[corner_vertex[c] + 1] += 1
    for v in range(n_vertices):
        start[v + 1] += start[v]
    grouped = np.empty(start[n_vertices], np.int64)
    fill = start[:-1].copy()
    for f in range(len(face_start) - 1):
        if face_gouraud[f]:
            for c in range(face_start[f], face_start[f + 1]):
                grouped[fill[corner_vertex[c]]] = c
                fill[corner_vertex[c]] += 1
    slot_corner = np.empty(len(grouped), np.int64)
    n_slots = 0
    for v in range(n_vertices):
        first_slot = n_slots
        for k in range(start[v], start[v + 1]):
            c = grouped[k]
            slot = -1
            for s in range(first_slot, n_slots):
                r = slot_corner[s]
                if (
                    n_corner[r, 0] == n_corner[c, 0]
                    and n_corner[r, 1] == n_corner[c, 1]
                    and n_corner[r, 2] == n_corner[c, 2]
                ):
                    slot = s
                    break
            if slot < 0:
                slot = n_slots
                slot_corner[slot] = c
                n_slots += 1
            corner_slot[c] = slot
    return corner_slot, slot_corner[:n_slots].copy()


def smooth_twins(face_start, corner_vertex, n_corner, face_object, object_shading) -> np.ndarray:
    """Per corner, the face on the other side of the edge from it to its face's next corner,
    where the surface's shading is continuous across that edge; -1 elsewhere.

    A twin shares the edge the other way round (a consistently wound manifold edge: exactly two
    faces have it), belongs to the same object (objects share no vertex), which is not flat
    shaded, and has bit-identical corner normals at both ends. Then a Gouraud colour (a function
    of the vertex, its normal and the side) and a Phong normal agree on both sides of the edge,
    and every interpolation mode reduces to the same interpolation between the two ends along
    it: the colour has no step there, only a kink, so antialiasing need not blend the two faces
    (``scan._mark_and_represent``).
    """
    n_corners = len(corner_vertex)
    twin = np.full(n_corners, -1, np.int64)
    if n_corners == 0:
        return twin
    counts = np.diff(face_start)
    face_of = np.repeat(np.arange(len(counts)), counts)
    nxt = np.arange(n_corners) + 1
    last = face_start[1:] - 1  # each face's last corner wraps to its first
    nxt[last[counts > 0]] = face_start[:-1][counts > 0]
    smooth = object_shading[face_object[face_of]] != SHADING_CODES["flat"]
    corners = np.flatnonzero(smooth)
    a, b = corner_vertex[corners], corner_vertex[nxt[corners]]
    n_v = int(corner_vertex.max()) + 1
    key = np.minimum(a, b) * n_v + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = ks[1:] == ks[:-1]  # same[i]: sorted entries i and i + 1 are one edge
    before = np.concatenate(([False], same[:-1]))
    after = np.concatenate((same[1:], [False]))
    pair = np.flatnonzero(same & ~before & ~after)  # edges exactly two corners have
    ci, cj = corners[order[pair]], corners[order[pair + 1]]
    ok = (corner_vertex[ci] == corner_vertex[nxt[cj]]) & (corner_vertex[nxt[ci]] == corner_vertex[cj])
    ok &= face_of[ci] != face_of[cj]
    ok &= (n_corner[ci] == n_corner[nxt[cj]]).all(axis=1) & (n_corner[nxt[ci]] == n_corner[cj]).all(axis=1)
    ci, cj = ci[ok], cj[ok]
    twin[ci], twin[cj] = face_of[cj], face_of[ci]
    return twin


def technique_of(obj, shading: str | None) -> str:
    """The shading technique an object is rendered with: the override, else its own."""
    return shading or obj.shading


def reversed_corner_order(face_start: np.ndarray) -> np.ndarray:
    """Corner indices that wind every face the other way, keeping its first corner first.

    Face ``f`` with corners ``s, s+1, ..., e-1`` becomes ``s, e-1, e-2, ..., s+1``: the same
    polygon traversed backwards, so its Newell normal turns round; a triangle fan from the
    first corner stays a fan from the same vertex.

    Parameters
    ----------
    face_start : (F + 1,) int64

    Returns
    -------
    (C,) int64
        A permutation of ``0..C-1`` (C = ``face_start[-1]``), to index the corner arrays with.
    """
    counts = np.diff(face_start)
    start = np.repeat(face_start[:-1], counts)
    end = np.repeat(face_start[1:], counts)
    corner = np.arange(face_start[-1], dtype=np.int64)
    return np.where(corner == start, corner, start + end - corner)


@nb.njit(cache=True, error_model="numpy")
def face_normals_and_centroids(p_world, face_start, corner_vertex):
    """Newell normal (unit, or zero when degenerate) and vertex mean of every face.

    (Kernels here index arrays element by element: a row view costs reference counting.)
    """
    n_faces = len(face_start) - 1
    normals = np.zeros((n_faces, 3))
    centroids = np.zeros((n_faces, 3))
    for f in range(n_faces):
        s, e = face_start[f], face_start[f + 1]
        nx = ny = nz = 0.0
        cx = cy = cz = 0.0
        for c in range(s, e):
            a = corner_vertex[c]
            b = corner_vertex[c + 1 if c + 1 < e else s]
            ax, ay, az = p_world[a, 0], p_world[a, 1], p_world[a, 2]
            bx, by, bz = p_world[b, 0], p_world[b, 1], p_world[b, 2]
            # Newell: each edge adds its projected signed area on the three planes
            nx += (ay - by) * (az + bz)
            ny += (az - bz) * (ax + bx)
            nz += (ax - bx) * (ay + by)
            cx += ax
            cy += ay
            cz += az
        count = e - s
        centroids[f, 0], centroids[f, 1], centroids[f, 2] = cx / count, cy / count, cz / count
        length = math.sqrt(nx * nx + ny * ny + nz * nz)
        if length > 0.0:
            normals[f, 0], normals[f, 1], normals[f, 2] = nx / length, ny / length, nz / length
    return normals, centroids


@nb.njit(cache=True, error_model="numpy")
def corner_normals(n_vertices, face_start, corner_vertex, n_face, face_crease_cos):
    """Per-corner shading normals, averaging the faces around a vertex within the crease angle.

    Two faces are averaged together when ``n_f . n_g > cos(crease)`` (their angle is below the
    crease angle); a face always counts itself. Unit face normals are averaged unweighted, as
    in the thesis. A corner whose sum vanishes keeps its face normal.
    """
    n_faces = len(face_start) - 1
    n_corners = len(corner_vertex)
    corner_face = np.empty(n_corners, np.int64)
    for f in range(n_faces):
        for c in range(face_start[f], face_start[f + 1]):
            corner_face[c] = f
    # corners grouped by vertex (counting sort)
    count = np.zeros(n_vertices + 1, np.int64)
    for c in range(n_corners):
        count[corner_vertex[c] + 1] += 1
    for v in range(n_vertices):
        count[v + 1] += count[v]
    order = np.empty(n_corners, np.int64)
    fill = count[:-1].copy()
    for c in range(n_corners):
        v = corner_vertex[c]
        order[fill[v]] = c
        fill[v] += 1
    out = np.empty((n_corners, 3))
    for v in range(n_vertices):
        for i in range(count[v], count[v + 1]):
            c = order[i]
            f = corner_face[c]
            threshold = face_crease_cos[f]
            sx = sy = sz = 0.0
            for k in range(count[v], count[v + 1]):
                g = corner_face[order[k]]
                if g == f or (
                    n_face[f, 0] * n_face[g, 0] + n_face[f, 1] * n_face[g, 1]
                    + n_face[f, 2] * n_face[g, 2] > threshold
                ):  # fmt: skip
                    sx += n_face[g, 0]
                    sy += n_face[g, 1]
                    sz += n_face[g, 2]
            length = math.sqrt(sx * sx + sy * sy + sz * sz)
            if length > 1e-12:
                out[c, 0], out[c, 1], out[c, 2] = sx / length, sy / length, sz / length
            else:
                out[c, 0], out[c, 1], out[c, 2] = n_face[f, 0], n_face[f, 1], n_face[f, 2]
    return out
