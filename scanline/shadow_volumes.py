"""Shadow-volume stage: per shadowing light, the closed volumes behind the casters, in world space.

Crow's shadow volumes (1977) as the thesis builds them (section 4.6), made complete: for every
light that casts shadows and every object that casts them, the faces turned towards the light
are the **front cap**, the same faces moved away from the light the **back cap**, and the
caster's silhouette edges (seen from the light) joined to their moved copies the **sides**.
Point and spot lights move a vertex ``v`` to ``L + k (v - L)`` (a homothety about the light: a
planar face stays planar), directional lights to ``v + t d``. ``k`` and ``t`` put every back cap
beyond the whole scene, so a volume holds every point of the scene it shadows.

What the scan does with them (:func:`scanline.scan.count_shadows`): the polygons are scanned on
the same scanline pass as the surfaces, and at each pixel the polygons *behind* the visible
point are summed with their sign (+1 where the polygon faces away from the camera, -1 where it
faces it): the depth-fail count ("Carmack's reverse"). Summed behind the point, the count is
the winding number of the point in the closed volumes whatever lies between the camera and the
point, so the camera inside a volume and a caster cut by the near plane need nothing special;
casters outside the view are built like the others.

The general rule behind the caps (CONVENTIONS.md: every face of a caster blocks, whichever side
faces the light): each face, turned to face the light, owns the frustum behind it, and a point's
count is the number of faces the segment from the point to the light crosses. The edges two
such faces share cancel; what remains are the silhouette edges. So:

- a **closed opaque** caster uses its faces turned towards the light (the economy: its faces
  turned away lie inside the same volume); a light inside its bounds uses every face;
- an **open opaque** caster uses every face, each turned to face the light (a quad blocks from
  both sides);
- a **transparent** caster carries ``log kt`` instead of a count, so that the sum is the log of
  the product of the ``kt`` crossed: ``"per-face"`` (the default) gives its faces turned away
  from the light volumes of their own, one factor per surface crossed (in and out: two);
  ``"silhouette"`` is the thesis' economy, one volume from the faces turned away from the
  light with the factor ``kt^2`` of a crossing in and out, which misses the points *inside* the
  caster (claim 9). A Kay-Greenberg caster's ``kt`` takes the light as its viewer: ``|N . L|``
  at the face's barycentre.

The face a point lies on does not shadow it: its own front cap is resolved by identity, not by
depth (``cap_face``), so the lit side of a closed object keeps its value bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .illumination import (
    DIRECTIONAL,
    KAY_GREENBERG,
    L_DIRECTION,
    L_KIND,
    L_POSITION,
    M_KT_MAX,
    M_KT_MIN,
    M_KT_POWER,
    M_TRANSPARENCY,
    OPAQUE,
    LightTable,
    _sphere_meets_spot,
)
from .prepare import PreparedScene
from .scene.model import Scene

LOG_KT_MIN = -50.0  # log of a kt of 0 (exp(-50) ~ 2e-22: no light), kept finite so that sums cancel
EDGE_ON = 1e-6  # a face whose plane passes within this fraction of the scene's size of the light casts nothing
WEIGHTS = 4  # per polygon: the opaque count, then log kt (r, g, b)


@dataclass(frozen=True)
class ShadowVolumes:
    """The shadow polygons of every shadowing light, world space (plain data for the clip stage).

    Attributes
    ----------
    points : (N, 3) float64
        The prepared vertices first (``PreparedScene.p_world``, so that a front cap is its face's
        own corners, bit for bit), then the moved copies.
    poly_start : (P + 1,) int64, poly_vertex : (K,) int64
        Polygon ``p`` has vertices ``poly_vertex[poly_start[p]:poly_start[p + 1]]``.
    normal : (P, 3) float64
        Each polygon's outward normal (out of its volume), not necessarily unit.
    light : (P,) int64
        The shadow light (index into :attr:`rows`) of each polygon.
    weight : (P, 4) float64
        What crossing the polygon outwards adds: the opaque count, then ``log kt`` per RGB channel.
    cap_face : (P,) int64
        The prepared face a front cap is (-1 for sides and back caps).
    rows : (S,) int64
        The light-table row of every shadow light.
    """

    points: np.ndarray
    poly_start: np.ndarray
    poly_vertex: np.ndarray
    normal: np.ndarray
    light: np.ndarray
    weight: np.ndarray
    cap_face: np.ndarray
    rows: np.ndarray

    @property
    def count(self) -> int:
        return len(self.poly_start) - 1


def shadow_light_rows(scene: Scene) -> np.ndarray:
    """The light-table rows of the lights that cast shadows: direct, ``shadows = true``, not black."""
    direct = [light for light in scene.lights if light.kind != "ambient"]
    return np.array(
        [r for r, light in enumerate(direct) if light.shadows and np.any(light.intensity > 0)], dtype=np.int64
    )


def caster_weights(
    lights: LightTable, prepared: PreparedScene, obj: int, faces: np.ndarray, row: int, factor: float
) -> np.ndarray:
    """``(len(faces), 4)``: the weight each face of object ``obj`` carries for light ``row``.

    Opaque: a count of 1. Transparent: ``factor * log kt`` (``factor`` crossings), Kay-Greenberg's
    ``kt`` from ``|N . L|`` at each face's barycentre.
    """
    out = np.zeros((len(faces), WEIGHTS))
    material = lights.materials[obj]
    if material[M_TRANSPARENCY] == OPAQUE:
        out[:, 0] = 1.0
        return out
    kt_max = material[M_KT_MAX : M_KT_MAX + 3]
    kt = np.broadcast_to(kt_max, (len(faces), 3))
    if material[M_TRANSPARENCY] == KAY_GREENBERG:
        kt_min = material[M_KT_MIN : M_KT_MIN + 3]
        to_light = _to_light(lights.rows[row], prepared.p_centroid_world[faces])
        cos = np.abs(np.einsum("ij,ij->i", prepared.n_face_world[faces], to_light))
        slant = 1.0 - (1.0 - np.minimum(cos, 1.0)) ** material[M_KT_POWER]
        kt = (kt_max - kt_min) * slant[:, None] + kt_min
    with np.errstate(divide="ignore"):
        out[:, 1:] = factor * np.maximum(np.log(kt), LOG_KT_MIN)
    return out


def _to_light(row: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Unit directions from ``points`` (N, 3) towards the light of light-table row ``row``."""
    if row[L_KIND] == DIRECTIONAL:
        return np.broadcast_to(-row[L_DIRECTION : L_DIRECTION + 3], points.shape)
    d = row[L_POSITION : L_POSITION + 3] - points
    length = np.linalg.norm(d, axis=1, keepdims=True)
    return d / np.where(length > 0, length, 1.0)


class _Builder:
    """Collects polygons and moved vertices (lists of arrays, concatenated once)."""

    def __init__(self, p_world: np.ndarray) -> None:
        self.n_points = len(p_world)
        self.points = [p_world]
        self.sizes, self.vertices, self.normals = [], [], []
        self.lights, self.weights, self.caps = [], [], []

    def add_points(self, points: np.ndarray) -> int:
        first = self.n_points
        self.points.append(points)
        self.n_points += len(points)
        return first

    def add(self, sizes, vertices, normals, light: int, weights, caps) -> None:
        if len(sizes) == 0:
            return
        self.sizes.append(np.asarray(sizes, np.int64))
        self.vertices.append(np.asarray(vertices, np.int64))
        self.normals.append(normals)
        self.lights.append(np.full(len(sizes), light, np.int64))
        self.weights.append(weights)
        self.caps.append(np.asarray(caps, np.int64))

    def build(self, rows: np.ndarray) -> ShadowVolumes:
        def joined(parts, shape, dtype):
            return np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype)

        sizes = joined(self.sizes, (0,), np.int64)
        return ShadowVolumes(
            points=np.ascontiguousarray(np.concatenate(self.points)),
            poly_start=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
            poly_vertex=joined(self.vertices, (0,), np.int64),
            normal=joined(self.normals, (0, 3), np.float64),
            light=joined(self.lights, (0,), np.int64),
            weight=joined(self.weights, (0, WEIGHTS), np.float64),
            cap_face=joined(self.caps, (0,), np.int64),
            rows=rows,
        )


def build_shadow_volumes(
    scene: Scene, prepared: PreparedScene, lights: LightTable, rows: np.ndarray, *, transparent_casters: str
) -> ShadowVolumes:
    """The shadow polygons of the lights at light-table ``rows`` (see the module docstring)."""
    builder = _Builder(prepared.p_world)
    lo_all = prepared.object_lo_world.min(axis=0) if len(prepared.object_lo_world) else np.zeros(3)
    hi_all = prepared.object_hi_world.max(axis=0) if len(prepared.object_hi_world) else np.zeros(3)
    corners = np.array([[x, y, z] for x in (lo_all[0], hi_all[0]) for y in (lo_all[1], hi_all[1])
                        for z in (lo_all[2], hi_all[2])])  # fmt: skip
    diameter = float(np.linalg.norm(hi_all - lo_all))
    faces_of = _faces_by_object(prepared)
    for s, row_index in enumerate(rows):
        row = lights.rows[row_index]
        directional = row[L_KIND] == DIRECTIONAL
        position = row[L_POSITION : L_POSITION + 3]
        direct = [x for x in scene.lights if x.kind != "ambient"][row_index]
        reach = float(np.max(np.linalg.norm(corners - position, axis=1))) if not directional else diameter
        scale = max(reach, diameter, 1e-300)
        for o, obj in enumerate(scene.objects):
            faces = faces_of[o]
            if not obj.casts_shadows or len(faces) == 0:
                continue
            lo, hi = prepared.object_lo_world[o], prepared.object_hi_world[o]
            if direct.kind == "spot":
                centre, radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
                if not _sphere_meets_spot(direct, direct.cos_cutoff, centre, radius):
                    continue  # the cone is convex: a caster outside it shadows nothing inside it
            if not _may_shadow(scene, prepared, o, faces, row):
                continue  # nothing that receives shadows lies where its shadow can fall
            normals = prepared.n_face_world[faces]
            first = prepared.p_world[prepared.corner_vertex[prepared.face_start[faces]]]
            if directional:
                facing = normals @ -row[L_DIRECTION : L_DIRECTION + 3]  # cos of the light's slant
                edge_on = EDGE_ON
            else:
                facing = np.einsum("ij,ij->i", normals, position - first)  # signed distance of the light
                edge_on = EDGE_ON * scale
            transparent = lights.materials[o, M_TRANSPARENCY] != OPAQUE
            inside = not directional and bool(np.all(position >= lo) and np.all(position <= hi))
            groups = []  # (faces, orientation, crossings)
            toward, away = faces[facing > edge_on], faces[facing < -edge_on]
            if not obj.closed or inside:
                groups.append((np.concatenate([toward, away]), np.r_[np.ones(len(toward)), -np.ones(len(away))], 1.0))
            elif not transparent:
                groups.append((toward, np.ones(len(toward)), 1.0))
            elif transparent_casters == "per-face":
                groups += [(toward, np.ones(len(toward)), 1.0), (away, -np.ones(len(away)), 1.0)]
            else:  # the thesis' silhouette economy: one volume from the far side, in and out at once
                groups.append((away, -np.ones(len(away)), 2.0))
            for group, orientation, crossings in groups:
                if len(group) == 0:
                    continue
                weights = caster_weights(lights, prepared, o, group, row_index, crossings)
                _add_group(builder, prepared, group, orientation, weights, s, row, directional, reach, diameter)
    return builder.build(np.asarray(rows, np.int64))


def _may_shadow(scene: Scene, prepared: PreparedScene, caster: int, faces: np.ndarray, row: np.ndarray) -> bool:
    """Conservative: can caster ``caster``'s shadow from light ``row`` fall on anything that
    receives shadows? Its shadow lies beyond it from the light: inside the cone (the cylinder,
    for a directional light) from the light through its bounding sphere, and for a flat caster
    (a floor, a wall) on the far side of its plane. A volume that cannot meet any receiver's
    bounds is not built: a floor under everything costs nothing."""
    lo_all, hi_all = prepared.object_lo_world, prepared.object_hi_world
    centre = 0.5 * (lo_all[caster] + hi_all[caster])
    radius = 0.5 * float(np.linalg.norm(hi_all[caster] - lo_all[caster]))
    directional = row[L_KIND] == DIRECTIONAL
    position, direction = row[L_POSITION : L_POSITION + 3], row[L_DIRECTION : L_DIRECTION + 3]
    normals = prepared.n_face_world[faces]
    points = prepared.p_world[prepared.corner_vertex[prepared.face_start[faces]]]
    normal = normals[0]
    size = max(radius, 1e-300)
    coplanar = np.all(np.abs((points - points[0]) @ normal) < 1e-9 * size)
    flat = bool(np.all(normals @ normal > 1.0 - 1e-12) and coplanar)
    if flat:
        offset = float(normal @ points[0])
        light_side = float(normal @ -direction) if directional else float(normal @ position) - offset
    for o, obj in enumerate(scene.objects):
        if not obj.receives_shadows or (o == caster and flat):
            continue  # a flat caster cannot shadow itself
        lo, hi = lo_all[o], hi_all[o]
        q = 0.5 * (lo + hi)
        r = 0.5 * float(np.linalg.norm(hi - lo))
        if flat and light_side != 0.0:
            box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
            distance = box @ normal - offset  # signed, from the caster's plane
            if np.all(np.sign(light_side) * distance >= -1e-9 * size):
                continue  # wholly on the light's side of the flat caster
        if directional:
            along = max(float((q - centre) @ direction), 0.0)  # the nearest point of the half-line
            if np.linalg.norm(q - (centre + along * direction)) > radius + r:
                continue
        else:
            to_caster, to_receiver = centre - position, q - position
            d_c, d_r = float(np.linalg.norm(to_caster)), float(np.linalg.norm(to_receiver))
            if d_c > radius and d_r > r:  # neither bounding sphere holds the light
                cos_angle = float(to_caster @ to_receiver) / (d_c * d_r)
                angle = math.acos(max(-1.0, min(1.0, cos_angle)))
                if angle > math.asin(radius / d_c) + math.asin(r / d_r) or d_r + r < d_c - radius:
                    continue
        return True
    return False


def _faces_by_object(prepared: PreparedScene) -> list[np.ndarray]:
    order = np.argsort(prepared.face_object, kind="stable")
    counts = np.bincount(prepared.face_object, minlength=len(prepared.object_shading))
    return np.split(order, np.cumsum(counts)[:-1])


def _add_group(builder, prepared, faces, orientation, weights, s, row, directional, reach, diameter) -> None:
    """One closed volume: the group's faces (front cap), their moved copies (back cap), the sides."""
    face_start, corner_vertex = prepared.face_start, prepared.corner_vertex
    n_corners = face_start[faces + 1] - face_start[faces]
    corner = np.repeat(face_start[faces], n_corners) + _ranks(n_corners)
    corner_face = np.repeat(np.arange(len(faces)), n_corners)
    vertex = corner_vertex[corner]
    # the group's vertices, moved away from the light
    used, local = np.unique(vertex, return_inverse=True)
    p = prepared.p_world[used]
    normals = prepared.n_face_world[faces] * orientation[:, None]
    if directional:
        d = row[L_DIRECTION : L_DIRECTION + 3]
        moved = p + (1.01 * diameter + 1.0) * d
    else:
        position = row[L_POSITION : L_POSITION + 3]
        first = prepared.p_world[corner_vertex[face_start[faces]]]
        distance = np.einsum("ij,ij->i", normals, position - first)  # > 0: each face turned to the light
        k = max(2.0, 1.01 * reach / max(float(distance.min()), 1e-300))
        moved = position + k * (p - position)
    first_moved = builder.add_points(moved)
    # front caps: the faces themselves (their own corners); back caps: the moved copies, turned outwards
    builder.add(n_corners, vertex, normals, s, weights, faces)
    builder.add(n_corners, first_moved + local, -normals, s, weights, np.full(len(faces), -1))
    # sides: the edges the group's faces do not share, each joined to its moved copy
    nxt = corner + 1
    wrap = nxt == np.repeat(face_start[faces + 1], n_corners)
    nxt[wrap] = np.repeat(face_start[faces], n_corners)[wrap]
    a, b = local, np.searchsorted(used, corner_vertex[nxt])
    flip = orientation[corner_face] < 0
    a, b = np.where(flip, b, a), np.where(flip, a, b)  # each edge as its turned face runs it
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    sign = np.where(a < b, 1.0, -1.0)
    key = lo * len(used) + hi
    unique, inverse = np.unique(key, return_inverse=True)
    net = np.zeros((len(unique), weights.shape[1]))
    np.add.at(net, inverse, sign[:, None] * weights[corner_face])
    keep = np.any(np.abs(net) > 1e-9, axis=1)
    lo, hi, net = unique[keep] // len(used), unique[keep] % len(used), net[keep]
    # the edge lo -> hi of a face turned to the light: outwards is (hi, lo, lo', hi')
    quads = np.stack([hi, lo, first_moved + lo, first_moved + hi], axis=1)
    pa, pb, pa2 = p[hi], p[lo], moved[lo]
    side_normal = np.cross(pb - pa, pa2 - pb)
    solid = np.linalg.norm(side_normal, axis=1) > 1e-300
    quads[:, :2] = used[quads[:, :2]]  # the silhouette's own corners are prepared vertices
    builder.add(
        np.full(int(solid.sum()), 4), quads[solid].ravel(), side_normal[solid], s, net[solid],
        np.full(int(solid.sum()), -1),
    )  # fmt: skip


def _ranks(counts: np.ndarray) -> np.ndarray:
    """``0, 1, ..., counts[0] - 1, 0, 1, ...``: each item's rank inside its run."""
    total = int(counts.sum())
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    return np.arange(total) - starts


def camera_signs(volumes: ShadowVolumes, eye: np.ndarray, forward: np.ndarray, perspective: bool) -> np.ndarray:
    """(P,) +1 where a polygon faces away from the camera (crossing it along a ray leaves its
    volume), -1 where it faces the camera, 0 edge-on."""
    if volumes.count == 0:
        return np.zeros(0)
    first = volumes.points[volumes.poly_vertex[volumes.poly_start[:-1]]]
    to_camera = (eye - first) if perspective else np.broadcast_to(-forward, first.shape)
    return -np.sign(np.einsum("ij,ij->i", volumes.normal, to_camera))


def describe_volumes(volumes: ShadowVolumes) -> str:
    """One line: polygons per shadow light."""
    counts = np.bincount(volumes.light, minlength=len(volumes.rows)) if volumes.count else np.zeros(len(volumes.rows))
    return ", ".join(f"light row {r}: {int(c)} polygons" for r, c in zip(volumes.rows, counts, strict=True))


__all__ = [
    "ShadowVolumes",
    "build_shadow_volumes",
    "camera_signs",
    "caster_weights",
    "shadow_light_rows",
    "LOG_KT_MIN",
]
