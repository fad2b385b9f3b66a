"""Cull stage: drop the faces that turn their back to the eye (thesis fig. 5.5).

A face is back-facing when its Newell normal points away from the eye: from the eye to the
face's barycentre (perspective) or along the view direction (parallel). Back faces of
closed objects are dropped; those of open objects stay and are shaded from their back side,
with the normal flipped towards the viewer, and so do those of transparent closed objects
(``two_sided``), whose far side shows through. A degenerate face (zero normal) of an opaque
closed object is dropped: it covers no area; an open or transparent object keeps it, as a
back face (a self-intersecting face can have a zero Newell normal and still cover pixels).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from . import kernel_cache  # noqa: F401  (first: the kernels' cache stamp, scanline/kernel_cache.py)
from .camera import View
from .prepare import PreparedScene

# below this many faces a kernel runs on one thread: waking the others costs more
PARALLEL_MIN_ITEMS = 16384
CHUNK = 4096


def cull_faces(prepared: PreparedScene, view: View, *, two_sided: np.ndarray | None = None) -> np.ndarray:
    """Which side of every face is seen.

    ``two_sided`` (O,) bool marks closed objects whose back faces are kept all the same, as
    those of open objects are: transparent objects, whose far side shows through.

    Returns
    -------
    face_side : (F,) int8
        +1 front face, -1 back face of an open object (shade with the flipped normal),
        0 dropped.
    """
    side = np.empty(prepared.face_count, np.int8)
    culled = prepared.object_closed if two_sided is None else prepared.object_closed & ~two_sided
    args = (
        prepared.n_face_world, prepared.p_centroid_world, prepared.face_object,
        culled, view.eye_world, view.forward_world, view.perspective, side,
    )
    if prepared.face_count < PARALLEL_MIN_ITEMS:
        _cull_range(0, prepared.face_count, *args)
    else:
        _cull_parallel(*args)
    return side


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _cull_parallel(n_face, centroid, face_object, object_closed, eye, forward, perspective, side):
    n_chunks = (len(side) + CHUNK - 1) // CHUNK
    for c in nb.prange(n_chunks):
        _cull_range(
            c * CHUNK, min(len(side), (c + 1) * CHUNK),
            n_face, centroid, face_object, object_closed, eye, forward, perspective, side,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _cull_range(f0, f1, n_face, centroid, face_object, object_closed, eye, forward, perspective, side):
    for f in range(f0, f1):
        if perspective:
            facing = (
                n_face[f, 0] * (centroid[f, 0] - eye[0])
                + n_face[f, 1] * (centroid[f, 1] - eye[1])
                + n_face[f, 2] * (centroid[f, 2] - eye[2])
            )
        else:
            facing = n_face[f, 0] * forward[0] + n_face[f, 1] * forward[1] + n_face[f, 2] * forward[2]
        if facing < 0.0:
            side[f] = 1
        elif object_closed[face_object[f]]:
            side[f] = 0
        else:
            side[f] = -1
