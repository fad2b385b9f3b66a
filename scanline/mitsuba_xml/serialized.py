"""Mitsuba's ``.serialized`` mesh format (versions 3 and 4): a reader.

Layout (little endian; Mitsuba's ``src/shapes/serialized.cpp`` documents it):

=======================  ===================================================================
``uint16``               format identifier ``0x041C``
``uint16``               version, 3 or 4
then a zlib stream:
``uint32``               flags: ``0x0001`` normals, ``0x0002`` texture coordinates,
                         ``0x0008`` vertex colours, ``0x0010`` face normals,
                         ``0x1000`` single / ``0x2000`` double precision
``char[]``               (version 4 only) the shape's name, UTF-8, null-terminated
``uint64``, ``uint64``   vertex count ``V``, triangle count ``F``
arrays                   positions ``3V``, normals ``3V``, texture coordinates ``2V``,
                         colours ``3V`` (those the flags name), float32 or float64
``uint32[3F]``           triangle indices (``uint64`` when ``V`` exceeds 2^32)
=======================  ===================================================================

Several meshes follow one another, each with its own header and zlib stream; the file ends
with a dictionary: the byte offset of each mesh (``uint64`` in version 4, ``uint32`` in
version 3) and their count (``uint32``). Positions, triangles and vertex normals are kept
(the normals as :attr:`Mesh.normals`, unless the face-normal flag is set); texture coordinates
and colours are skipped. Version 5 (Mitsuba after 3.9, packed
vertex records) is refused with a message saying so.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..mesh import Mesh
from ..mesh_io import MAX_COORDINATE, MAX_MESH_BYTES, MeshBudget, read_bounded, regular_file_problem, unlimited

MAGIC = 0x041C
HAS_NORMALS, HAS_TEXCOORDS, HAS_COLORS, FACE_NORMALS = 0x0001, 0x0002, 0x0008, 0x0010
SINGLE, DOUBLE = 0x1000, 0x2000


def _offsets(path: Path, data: bytes, version: int) -> list[int]:
    """The start of every mesh, from the end-of-file dictionary."""
    if len(data) < 8:
        raise InputError(path, "", "expected a serialized mesh file (too short for its header)")
    (count,) = struct.unpack_from("<I", data, len(data) - 4)
    size = 8 if version == 4 else 4
    table = len(data) - 4 - size * count
    if count == 0 or table < 4:
        raise InputError(path, "", f"expected an end-of-file dictionary of meshes, got a count of {count}")
    offsets = list(struct.unpack_from(f"<{count}{'Q' if size == 8 else 'I'}", data, table))
    if offsets[0] != 0 or any(o >= table for o in offsets) or offsets != sorted(offsets):
        raise InputError(path, "", "expected mesh offsets in increasing order inside the file (dictionary damaged)")
    return offsets


def read_serialized(path: str | Path, *, shape_index: int = 0, budget: MeshBudget | None = None) -> Mesh:
    """Read mesh ``shape_index`` of a ``.serialized`` file.

    Parameters
    ----------
    path : Path
    shape_index : int
        Which mesh of the file (Mitsuba's ``shape_index``, default the first).
    budget : MeshBudget, optional
        Counts the mesh may use, checked before the arrays are allocated; taken on success.

    Returns
    -------
    Mesh
        Triangles in the file's (model) space.

    Raises
    ------
    InputError
        Not the format, a version other than 3 or 4, a bad index, damaged or truncated data,
        indices out of range, non-finite or absurd coordinates.
    """
    path = Path(path)
    budget = budget if budget is not None else unlimited()
    problem = regular_file_problem(path)
    if problem:
        raise InputError(path, "", f"mesh file {problem}")
    try:
        data = read_bounded(path, MAX_MESH_BYTES)
    except OSError as error:
        raise InputError(path, "", f"cannot read mesh file ({error.strerror or error})") from None
    if data is None:
        raise InputError(path, "", f"expected a mesh file of at most {MAX_MESH_BYTES} bytes")
    if len(data) < 4:
        raise InputError(path, "", "expected a serialized mesh file (too short for its header)")
    magic, version = struct.unpack_from("<HH", data, 0)
    if magic != MAGIC:
        raise InputError(path, "", f"expected a Mitsuba serialized mesh (identifier 0x041C), got 0x{magic:04X}")
    if version not in (3, 4):
        extra = " (version 5 is Mitsuba's newer packed layout, not read here)" if version == 5 else ""
        raise InputError(path, "", f"expected serialized version 3 or 4, got {version}{extra}")
    offsets = _offsets(path, data, version)
    if not 0 <= shape_index < len(offsets):
        raise InputError(path, "shape_index", f"expected an index in 0..{len(offsets) - 1}, got {shape_index}")
    start = offsets[shape_index]
    m, v = struct.unpack_from("<HH", data, start)
    if m != MAGIC or v != version:
        raise InputError(path, f"mesh {shape_index}", "expected a mesh header at the offset the dictionary gives")
    key = f"mesh {shape_index}"
    decompressor = zlib.decompressobj()
    try:
        stream = decompressor.decompress(data[start + 4 :], MAX_MESH_BYTES * 8)
    except zlib.error as error:
        raise InputError(path, key, f"expected zlib-compressed mesh data ({error})") from None
    return _parse_stream(path, key, stream, version, budget)


def _parse_stream(path: Path, key: str, s: bytes, version: int, budget: MeshBudget) -> Mesh:
    pos = 0

    def take(n: int) -> bytes:
        nonlocal pos
        if pos + n > len(s):
            raise InputError(
                path, key, f"expected {n} more bytes of mesh data at byte {pos}, the stream ends at {len(s)}"
            )
        out = s[pos : pos + n]
        pos += n
        return out

    (flags,) = struct.unpack("<I", take(4))
    if version == 4:
        end = s.find(b"\0", pos)
        if end < 0:
            raise InputError(path, key, "expected a null-terminated shape name")
        pos = end + 1
    n_vertices, n_faces = struct.unpack("<QQ", take(16))
    budget.check(path, key, vertices=n_vertices, faces=n_faces, corners=3 * n_faces)  # before allocating
    if n_faces == 0:
        raise InputError(path, key, "expected at least one triangle")
    real = "<f8" if flags & DOUBLE else "<f4"
    width = np.dtype(real).itemsize
    points = np.frombuffer(take(3 * n_vertices * width), dtype=real).astype(np.float64).reshape(-1, 3)
    normals = None
    if flags & HAS_NORMALS:
        normals = np.frombuffer(take(3 * n_vertices * width), dtype=real).astype(np.float64).reshape(-1, 3)
        if flags & FACE_NORMALS or not np.all(np.isfinite(normals)):
            normals = None  # face normals asked for (or unusable ones): computed from the faces
    for flag, lanes in ((HAS_TEXCOORDS, 2), (HAS_COLORS, 3)):
        if flags & flag:
            take(lanes * n_vertices * width)  # not drawn
    index = "<u8" if n_vertices > 2**32 else "<u4"
    faces = np.frombuffer(take(3 * n_faces * np.dtype(index).itemsize), dtype=index).astype(np.int64)
    if not np.all(np.isfinite(points)) or (len(points) and np.abs(points).max() > MAX_COORDINATE):
        raise InputError(path, key, f"expected finite coordinates of magnitude at most {MAX_COORDINATE:g}")
    if faces.max() >= n_vertices:
        raise InputError(path, key, f"expected vertex indices in 0..{n_vertices - 1}, got {int(faces.max())}")
    budget.take(n_vertices, n_faces, 3 * n_faces)
    return Mesh(points, np.arange(0, 3 * n_faces + 1, 3, dtype=np.int64), faces, normals)


def write_serialized(path: str | Path, meshes: list[tuple[np.ndarray, np.ndarray]], *, version: int = 4) -> Path:
    """Write triangle meshes as a ``.serialized`` file (positions and triangles only).

    The inverse of :func:`read_serialized`, for tests and for handing meshes to Mitsuba
    (which reads the file back: ``tests/test_mitsuba_xml.py``).

    Parameters
    ----------
    meshes : list of ((V, 3) float, (F, 3) int) or ((V, 3), (F, 3), (V, 3) normals)
    version : {3, 4}
    """
    out = bytearray()
    offsets = []
    for i, (points, triangles, *rest) in enumerate(meshes):
        offsets.append(len(out))
        points = np.ascontiguousarray(points, dtype="<f4")
        triangles = np.ascontiguousarray(triangles, dtype="<u4")
        normals = np.ascontiguousarray(rest[0], dtype="<f4").tobytes() if rest else b""
        body = struct.pack("<I", SINGLE | (HAS_NORMALS if rest else 0))
        if version == 4:
            body += f"mesh{i}".encode() + b"\0"
        body += struct.pack("<QQ", len(points), len(triangles)) + points.tobytes() + normals + triangles.tobytes()
        out += struct.pack("<HH", MAGIC, version) + zlib.compress(body)
    out += struct.pack(f"<{len(offsets)}{'Q' if version == 4 else 'I'}", *offsets) + struct.pack("<I", len(offsets))
    path = Path(path)
    path.write_bytes(bytes(out))
    return path
