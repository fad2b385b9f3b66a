"""Wavefront OBJ: the ``v`` and ``f`` lines, polygons kept as they are.

Only positions and faces are geometry this renderer reads (``vt``, ``vn``, ``o``, ``g``,
``usemtl``... are skipped); a face's ``i/t/n`` corner keeps its ``i``. Indices count from 1, or
back from the last vertex read when negative. Messages name the line (``line 12``): OBJ
users count lines; a bad vertex is named by its line and its number.
"""

from __future__ import annotations

from array import array
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..mesh import offsets_from_lengths
from .bounds import MeshBudget, first_bad_point


def parse_obj(path: Path, data: bytes, budget: MeshBudget) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(points, face_start, face_vertices)`` of an OBJ file's bytes; see :class:`~scanline.mesh.Mesh`."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise InputError(path, "", f"expected a UTF-8 text OBJ file (invalid byte at offset {error.start})") from None
    coords = array("d")
    corners = array("q")
    lengths = array("q")
    vertex_lines = array("q")  # the line each vertex was written on, for messages
    face_lines = array("q")  # the line each face was written on, for messages
    vertex_count = 0
    for number, raw in enumerate(text.splitlines(), start=1):
        words = raw.split("#", 1)[0].split()
        if not words:
            continue
        where = f"line {number}"
        if words[0] == "v":
            if len(words) < 4:
                raise InputError(path, where, "expected 'v x y z'")
            try:
                coords.extend((float(words[1]), float(words[2]), float(words[3])))
            except ValueError:
                raise InputError(path, where, "expected three numbers after 'v'") from None
            vertex_count += 1
            vertex_lines.append(number)
            budget.check(path, where, vertices=vertex_count)
        elif words[0] == "f":
            if len(words) < 4:
                raise InputError(path, where, f"expected a face of at least 3 vertices, got {len(words) - 1}")
            for token in words[1:]:
                try:
                    index = int(token.split("/", 1)[0])
                except ValueError:
                    raise InputError(path, where, f"expected a vertex index, got {token!r}") from None
                if index > 0:
                    corners.append(index - 1)  # checked at the end: may refer forward
                elif index < 0 and vertex_count + index >= 0:
                    corners.append(vertex_count + index)  # counts back from the last vertex
                else:
                    raise InputError(
                        path, where,
                        f"expected a vertex index in 1..n or -{vertex_count}..-1, got {index}",
                    )  # fmt: skip
            lengths.append(len(words) - 1)
            face_lines.append(number)
            budget.check(path, where, faces=len(lengths), corners=len(corners))
        # vt, vn, o, g, s, l, usemtl, mtllib...: not geometry this renderer reads
    points = np.frombuffer(coords, dtype=np.float64).reshape(-1, 3).copy()
    if len(points) == 0:
        raise InputError(path, "", "expected at least one vertex ('v x y z')")
    if len(lengths) == 0:
        raise InputError(path, "", "expected at least one face ('f i j k')")
    bad = first_bad_point(points)
    if bad is not None:
        index, expected = bad
        raise InputError(path, f"line {vertex_lines[index]}", expected + f" (vertex {index + 1})")
    face_vertices = np.frombuffer(corners, dtype=np.int64).copy()
    face_start = offsets_from_lengths(np.frombuffer(lengths, dtype=np.int64))
    too_big = np.flatnonzero(face_vertices >= len(points))
    if len(too_big):
        face = int(np.searchsorted(face_start, too_big[0], side="right") - 1)
        raise InputError(
            path, f"line {face_lines[face]}",
            f"expected vertex indices in 1..{len(points)}, got {face_vertices[too_big[0]] + 1}",
        )  # fmt: skip
    return points, face_start, face_vertices
