"""Readers for polygon mesh files: Wavefront OBJ and PLY (ASCII and binary).

Both readers keep polygons as they are (no triangulation) and trust nothing the file claims:
counts that do not match the data, truncated data, trailing data, indices out of range, faces
of fewer than 3 vertices, non-finite or absurd coordinates all end in an
:class:`~scanline.errors.InputError` naming the file, where in it (``line 12``,
``face[3][1]``) and what was expected. Sizes are checked against a :class:`MeshBudget` before
the arrays are allocated.

Binary PLY face lists are read in one vectorised pass when every face has the same number of
vertices (all triangles, all quads); files that mix face sizes are read face by face.

The package holds one module per format (:mod:`.obj`, :mod:`.ply`) and the bounds both are
held to (:mod:`.bounds`); :func:`read_mesh` picks the format by the file's extension.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..mesh import Mesh
from .bounds import (
    MAX_COORDINATE,
    MAX_MESH_BYTES,
    MAX_TEXT_MESH_BYTES,
    MeshBudget,
    read_bounded,
    regular_file_problem,
    unlimited,
)
from .obj import parse_obj
from .ply import parse_ply

__all__ = [
    "MAX_COORDINATE", "MAX_MESH_BYTES", "MAX_TEXT_MESH_BYTES", "MeshBudget", "read_bounded", "read_mesh",
    "regular_file_problem", "unlimited",
]  # fmt: skip


def read_mesh(path: Path | str, *, budget: MeshBudget | None = None) -> Mesh:
    """Read an OBJ or PLY file, chosen by its extension.

    Parameters
    ----------
    path : Path
        The mesh file.
    budget : MeshBudget, optional
        Counts the mesh may use; taken from it on success. Unlimited when absent (the
        documented scene limits apply through :func:`scanline.scene.load_scene`).

    Returns
    -------
    Mesh
        Points in the file's (model) space, faces as written; a PLY file's vertex normals
        (``nx``, ``ny``, ``nz``) when it has them (an OBJ file's ``vn`` are per corner and not read).
    """
    path = Path(path)
    budget = budget if budget is not None else unlimited()
    suffix = path.suffix.lower()
    if suffix not in (".obj", ".ply"):
        raise InputError(path, "", "expected a mesh file ending in .obj or .ply")
    limit = MAX_TEXT_MESH_BYTES if suffix == ".obj" else MAX_MESH_BYTES
    problem = regular_file_problem(path)  # before opening: a FIFO would block
    if problem:
        raise InputError(path, "", f"mesh file {problem}")
    try:
        data = read_bounded(path, limit)
    except FileNotFoundError:
        raise InputError(path, "", "mesh file not found") from None
    except OSError as error:
        raise InputError(path, "", f"cannot read mesh file ({error.strerror or error})") from None
    if data is None:
        raise InputError(path, "", f"expected a mesh file of at most {limit} bytes")
    normals = None
    if suffix == ".obj":
        points, face_start, face_vertices = parse_obj(path, data, budget)
    else:
        points, face_start, face_vertices, normals = parse_ply(path, data, budget)
    problem = budget.take(len(points), len(face_start) - 1, len(face_vertices))
    if problem:
        raise InputError(path, "", problem)
    return Mesh(points, face_start, face_vertices, normals)
