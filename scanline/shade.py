"""Shade stage for what is evaluated before the scan: flat faces and Gouraud vertices.

Flat (Bouknight): one evaluation per face, at its barycentre, with its Newell normal.
Gouraud: one evaluation per face corner, with the corner's crease-averaged normal; the
scan then interpolates the colours in screen space. Corners that share a vertex and a normal
(every corner of a smooth mesh's vertex) share one evaluation: the prepared scene's shading
slots (:func:`~scanline.prepare.shading_slots`), evaluated once per side they are seen from.
Phong is evaluated per pixel inside the scan kernel (see ``scan.py``), with the same
:func:`~scanline.illumination.illuminate`.

References
----------
Bouknight, W. J. (1970). A procedure for generation of three-dimensional half-toned computer
graphics presentations. CACM 13(9).
Gouraud, H. (1971). Continuous shading of curved surfaces. IEEE Trans. Computers C-20(6).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import kernel_cache  # noqa: F401  (first: the kernels' cache stamp, scanline/kernel_cache.py)
from .cull import CHUNK, PARALLEL_MIN_ITEMS
from .illumination import illuminate


def shade_faces_and_corners(
    face_side, face_object, object_shading, face_start, corner_vertex, p_world, n_face,
    centroid, n_corner, eye, forward, perspective, lights, *, flat=True, gouraud=True,
    corner_slot=None, slot_corner=None, slot_face=None,
):  # fmt: skip
    """Colours of flat faces and of Gouraud corners, linear RGB.

    ``flat`` / ``gouraud`` False skip that part (no such object in the scene, or the Gouraud
    slots are evaluated apart, :func:`shade_slots`): its array is returned empty, (0, 3), and
    nothing is evaluated or allocated for it.

    Returns
    -------
    face_rgb : (F, 3) float64
        For kept flat faces (zeros elsewhere).
    corner_rgb : (C, 3) float64
        For the corners of kept Gouraud faces (zeros elsewhere).

    ``corner_slot`` / ``slot_corner`` / ``slot_face`` (:class:`~scanline.prepare.PreparedScene`): with them
    each Gouraud slot is evaluated once per side and handed to its corners, bit for bit what
    evaluating every corner gives.
    """
    n_faces = len(face_side)
    face_rgb = np.zeros((n_faces if flat else 0, 3))
    corner_rgb = np.zeros((len(corner_vertex) if gouraud else 0, 3))
    if not (flat or gouraud):
        return face_rgb, corner_rgb
    by_slot = gouraud and corner_slot is not None and len(corner_slot) == len(corner_vertex)
    args = (
        face_side,
        face_object,
        object_shading,
        face_start,
        corner_vertex,
        p_world,
        n_face,
        centroid,
        n_corner,
        eye,
        forward,
        perspective,
        lights,
        face_rgb,
        corner_rgb,
        gouraud and not by_slot,  # (gouraud False: no corner array to write, even where Gouraud faces are)
    )
    if n_faces < PARALLEL_MIN_ITEMS:
        _shade_range(0, n_faces, *args)
    else:
        _shade_parallel(*args)
    if by_slot:
        _shade_slots(
            face_side, face_object, object_shading, face_start, corner_vertex, p_world, n_corner, corner_slot,
            slot_corner, slot_face, eye, forward, perspective, lights, corner_rgb, n_faces >= PARALLEL_MIN_ITEMS,
        )  # fmt: skip
    return face_rgb, corner_rgb


def shade_slots(
    face_side, face_object, object_shading, face_start, corner_vertex, p_world, n_corner, corner_slot,
    slot_corner, slot_face, eye, forward, perspective, lights, *, parallel,
):  # fmt: skip
    """The Gouraud slots' colours: (S, 2, 3) float64, ``[s, 0]`` seen from the front, ``[s, 1]``
    from the back, evaluated only for the (slot, side) pairs a kept Gouraud face needs (the
    others are left undefined: nothing reads them). ``parallel``: on every thread."""
    n_slots = len(slot_corner)
    need = np.zeros((n_slots, 2), np.bool_)
    slot_rgb = np.empty((n_slots, 2, 3))
    slot_object = face_object[slot_face]
    args = (
        need, slot_corner, corner_vertex, p_world, n_corner, slot_object, eye, forward, perspective, lights, slot_rgb,
    )  # fmt: skip
    if parallel:
        _needed_slots_parallel(face_side, face_object, object_shading, face_start, corner_slot, need)
        _evaluate_slots_parallel(*args)
    else:
        _needed_slot_range(0, len(face_side), face_side, face_object, object_shading, face_start, corner_slot, need)
        _evaluate_slots(0, n_slots, *args)
    return slot_rgb


def _shade_slots(
    face_side, face_object, object_shading, face_start, corner_vertex, p_world, n_corner, corner_slot,
    slot_corner, slot_face, eye, forward, perspective, lights, corner_rgb, parallel,
):  # fmt: skip
    """Gouraud corners by slot: each needed (slot, side) evaluated once, handed out to its corners."""
    slot_rgb = shade_slots(
        face_side, face_object, object_shading, face_start, corner_vertex, p_world, n_corner, corner_slot,
        slot_corner, slot_face, eye, forward, perspective, lights, parallel=parallel,
    )  # fmt: skip
    hand = (face_side, face_object, object_shading, face_start, corner_slot, slot_rgb, corner_rgb)
    if parallel:
        _hand_out_parallel(*hand)
    else:
        _hand_out_range(0, len(face_side), *hand)


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _hand_out_parallel(face_side, face_object, object_shading, face_start, corner_slot, slot_rgb, corner_rgb):
    """Every kept Gouraud corner's colour from its slot (and the side its face is seen from)."""
    n_faces = len(face_side)
    for chunk in nb.prange((n_faces + CHUNK - 1) // CHUNK):
        _hand_out_range(
            chunk * CHUNK, min(n_faces, (chunk + 1) * CHUNK), face_side, face_object, object_shading, face_start,
            corner_slot, slot_rgb, corner_rgb,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _needed_slot_range(f0, f1, face_side, face_object, object_shading, face_start, corner_slot, need):
    """Mark ``need[slot, side]`` for the corners of the kept Gouraud faces of ``[f0, f1)``."""
    for f in range(f0, f1):
        side = face_side[f]
        if side != 0 and object_shading[face_object[f]] == 1:
            back = 1 if side < 0 else 0
            for c in range(face_start[f], face_start[f + 1]):
                need[corner_slot[c], back] = True


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _needed_slots_parallel(face_side, face_object, object_shading, face_start, corner_slot, need):
    """:func:`_needed_slot_range` on every thread. Two faces of a vertex in different chunks may
    mark the same entry at once: both write True, so the result is the serial one."""
    n_faces = len(face_side)
    for chunk in nb.prange((n_faces + CHUNK - 1) // CHUNK):
        _needed_slot_range(
            chunk * CHUNK, min(n_faces, (chunk + 1) * CHUNK), face_side, face_object, object_shading, face_start,
            corner_slot, need,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _evaluate_slots(
    s0, s1, need, slot_corner, corner_vertex, p_world, n_corner, slot_object, eye, forward, perspective,
    lights, slot_rgb,
):  # fmt: skip
    """The model at the needed sides of slots ``[s0, s1)``."""
    light_rows, materials, ambient = lights.rows, lights.materials, lights.ambient
    object_lights, light_index, specular_phong = lights.object_light_start, lights.object_light, lights.specular_phong
    ex, ey, ez, fx, fy, fz = eye[0], eye[1], eye[2], forward[0], forward[1], forward[2]
    for s in range(s0, s1):
        for back in range(2):
            if need[s, back]:
                c = slot_corner[s]
                side = -1.0 if back else 1.0
                v = corner_vertex[c]
                px, py, pz = p_world[v, 0], p_world[v, 1], p_world[v, 2]
                vx, vy, vz = _to_viewer(px, py, pz, ex, ey, ez, fx, fy, fz, perspective)
                r, g, b = illuminate(
                    px, py, pz, side * n_corner[c, 0], side * n_corner[c, 1], side * n_corner[c, 2], vx, vy, vz,
                    slot_object[s], light_rows, materials, ambient, object_lights, light_index, specular_phong,
                )  # fmt: skip
                slot_rgb[s, back, 0], slot_rgb[s, back, 1], slot_rgb[s, back, 2] = r, g, b


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _evaluate_slots_parallel(
    need, slot_corner, corner_vertex, p_world, n_corner, slot_object, eye, forward, perspective, lights, slot_rgb
):  # fmt: skip
    n_slots = len(slot_corner)
    for chunk in nb.prange((n_slots + CHUNK - 1) // CHUNK):
        _evaluate_slots(
            chunk * CHUNK, min(n_slots, (chunk + 1) * CHUNK), need, slot_corner, corner_vertex, p_world,
            n_corner, slot_object, eye, forward, perspective, lights, slot_rgb,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _hand_out_range(f0, f1, face_side, face_object, object_shading, face_start, corner_slot, slot_rgb, corner_rgb):
    for f in range(f0, f1):
        side = face_side[f]
        if side != 0 and object_shading[face_object[f]] == 1:
            back = 1 if side < 0 else 0
            for c in range(face_start[f], face_start[f + 1]):
                s = corner_slot[c]
                corner_rgb[c, 0], corner_rgb[c, 1], corner_rgb[c, 2] = (
                    slot_rgb[s, back, 0], slot_rgb[s, back, 1], slot_rgb[s, back, 2],
                )  # fmt: skip


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _shade_parallel(
    face_side, face_object, object_shading, face_start, corner_vertex, p_world, n_face,
    centroid, n_corner, eye, forward, perspective, lights, face_rgb, corner_rgb, corners,
):  # fmt: skip
    n_faces = len(face_side)
    n_chunks = (n_faces + CHUNK - 1) // CHUNK
    for c in nb.prange(n_chunks):
        _shade_range(
            c * CHUNK, min(n_faces, (c + 1) * CHUNK), face_side, face_object, object_shading,
            face_start, corner_vertex, p_world, n_face, centroid, n_corner, eye, forward,
            perspective, lights, face_rgb, corner_rgb, corners,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _shade_range(
    f0, f1, face_side, face_object, object_shading, face_start, corner_vertex, p_world,
    n_face, centroid, n_corner, eye, forward, perspective, lights, face_rgb, corner_rgb, corners,
):  # fmt: skip
    """Flat faces of ``[f0, f1)``, and their Gouraud corners when ``corners`` (not by slot)."""
    # the light table's arrays, once, outside the loops (see illuminate)
    light_rows, materials, ambient = lights.rows, lights.materials, lights.ambient
    object_lights, light_index, specular_phong = lights.object_light_start, lights.object_light, lights.specular_phong
    ex, ey, ez, fx, fy, fz = eye[0], eye[1], eye[2], forward[0], forward[1], forward[2]
    for f in range(f0, f1):
        side = face_side[f]
        obj = face_object[f]
        technique = object_shading[obj] if side != 0 else -1  # -1: dropped face, nothing to do
        if technique == 0:
            px, py, pz = centroid[f, 0], centroid[f, 1], centroid[f, 2]
            vx, vy, vz = _to_viewer(px, py, pz, ex, ey, ez, fx, fy, fz, perspective)
            r, g, b = illuminate(
                px, py, pz, side * n_face[f, 0], side * n_face[f, 1], side * n_face[f, 2],
                vx, vy, vz, obj, light_rows, materials, ambient, object_lights, light_index, specular_phong,
            )  # fmt: skip
            face_rgb[f, 0], face_rgb[f, 1], face_rgb[f, 2] = r, g, b
        elif technique == 1 and corners:
            for c in range(face_start[f], face_start[f + 1]):
                v = corner_vertex[c]
                px, py, pz = p_world[v, 0], p_world[v, 1], p_world[v, 2]
                vx, vy, vz = _to_viewer(px, py, pz, ex, ey, ez, fx, fy, fz, perspective)
                r, g, b = illuminate(
                    px, py, pz, side * n_corner[c, 0], side * n_corner[c, 1],
                    side * n_corner[c, 2], vx, vy, vz, obj, light_rows, materials, ambient,
                    object_lights, light_index, specular_phong,
                )  # fmt: skip
                corner_rgb[c, 0], corner_rgb[c, 1], corner_rgb[c, 2] = r, g, b


@nb.njit(cache=True, error_model="numpy", inline="always")
def _to_viewer(px, py, pz, ex, ey, ez, fx, fy, fz, perspective):
    """Unit direction from a world point to the viewer at (ex, ey, ez) looking along f.

    (Scalars only: an array handed to an inlined helper in a loop costs reference counting.)
    """
    vx, vy, vz = -fx, -fy, -fz
    if perspective:
        dx, dy, dz = ex - px, ey - py, ez - pz
        d2 = dx * dx + dy * dy + dz * dz
        if d2 > 0.0:
            inv = 1.0 / math.sqrt(d2)
            vx, vy, vz = dx * inv, dy * inv, dz * inv
    return vx, vy, vz
