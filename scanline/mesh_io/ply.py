"""PLY, ASCII and binary (either byte order): the ``vertex`` and ``face`` elements.

The header is read first and checked against the budget (its counts, before any array is
allocated); other elements are skipped. Binary face lists are read in one vectorised pass
when every face has the same number of vertices (all triangles, all quads); files that mix
face sizes are read face by face. Messages name the header line or the element
(``face[3][1]``).
"""

from __future__ import annotations

import re
import struct
from array import array
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..mesh import offsets_from_lengths
from .bounds import MAX_TEXT_MESH_BYTES, MeshBudget, first_bad_point

MAX_PLY_HEADER_BYTES = 2**16
_ENDS_EARLY = "expected more data: the file ends early (truncated, or the header's counts are wrong)"

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
_STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I", "f4": "f", "f8": "d"}


@dataclass
class _Property:
    name: str
    dtype: str  # scalar type, or the item type of a list
    count_dtype: str | None = None  # the list-length type; None for a scalar

    @property
    def is_list(self) -> bool:
        return self.count_dtype is not None


@dataclass
class _Element:
    name: str
    count: int
    props: list[_Property]
    line: int


def _ply_header(path: Path, data: bytes) -> tuple[str, list[_Element], int]:
    end = data.find(b"end_header", 0, MAX_PLY_HEADER_BYTES)
    if not data.startswith(b"ply") or end < 0:
        raise InputError(
            path,
            "header",
            "expected a PLY file starting with 'ply' and ending its header with 'end_header'",
        )
    newline = data.find(b"\n", end)
    if newline < 0 or data[end:newline].strip() != b"end_header":
        raise InputError(path, "header", "expected a line break after 'end_header'")
    fmt = None
    elements: list[_Element] = []
    for number, raw in enumerate(data[:end].decode("ascii", errors="replace").splitlines(), start=1):
        words = raw.split()
        if not words or words[0] in ("ply", "comment", "obj_info"):
            continue
        where = f"header line {number}"
        if words[0] == "format":
            if len(words) != 3 or words[2] != "1.0":
                raise InputError(
                    path,
                    where,
                    "expected 'format ascii|binary_little_endian|binary_big_endian 1.0'",
                )
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise InputError(path, where, "expected 'element NAME COUNT' with a count >= 0")
            elements.append(_Element(words[1], int(words[2]), [], number))
        elif words[0] == "property":
            if not elements:
                raise InputError(path, where, "expected an 'element' line before any 'property'")
            if len(words) == 5 and words[1] == "list":
                if words[2] not in _PLY_TYPES or words[3] not in _PLY_TYPES:
                    raise InputError(path, where, f"expected list types among {', '.join(_PLY_TYPES)}")
                if _PLY_TYPES[words[2]][0] == "f":
                    raise InputError(path, where, "expected an integer type for a list's length")
                elements[-1].props.append(_Property(words[4], _PLY_TYPES[words[3]], _PLY_TYPES[words[2]]))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1].props.append(_Property(words[2], _PLY_TYPES[words[1]]))
            else:
                raise InputError(path, where, "expected 'property TYPE NAME' or 'property list TYPE TYPE NAME'")
        else:
            raise InputError(path, where, f"expected format, element, property or comment, got {words[0]!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(
            path,
            "header",
            "expected a 'format ascii|binary_little_endian|binary_big_endian 1.0' line",
        )
    return fmt, elements, newline + 1


def parse_ply(
    path: Path, data: bytes, budget: MeshBudget
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """``(points, face_start, face_vertices, normals)`` of a PLY file's bytes; see :class:`~scanline.mesh.Mesh`.

    ``normals`` are the vertices' ``nx``, ``ny``, ``nz`` when the file has all three (as
    Mitsuba and most exporters write them), else None."""
    fmt, elements, body_start = _ply_header(path, data)
    if fmt == "ascii" and len(data) > MAX_TEXT_MESH_BYTES:
        raise InputError(path, "", f"expected an ASCII PLY file of at most {MAX_TEXT_MESH_BYTES} bytes")
    names = [e.name for e in elements]
    for required in ("vertex", "face"):
        if names.count(required) != 1:
            raise InputError(path, "header", f"expected one 'element {required}', got {names.count(required)}")
    vertex, face = elements[names.index("vertex")], elements[names.index("face")]
    props = [p.name for p in vertex.props]
    for axis in "xyz":
        if props.count(axis) != 1:
            raise InputError(path, f"header line {vertex.line}", "expected vertex properties x, y and z")
    if any(p.is_list for p in vertex.props):
        raise InputError(path, f"header line {vertex.line}", "expected no list properties in 'element vertex'")
    lists = [p for p in face.props if p.is_list]
    index_prop = next(
        (p for p in lists if p.name in ("vertex_indices", "vertex_index")),
        lists[0] if lists else None,
    )
    if index_prop is None:
        raise InputError(
            path,
            f"header line {face.line}",
            "expected a list property vertex_indices in 'element face'",
        )
    if index_prop.dtype[0] == "f":
        raise InputError(path, f"header line {face.line}", "expected an integer type for vertex indices")
    # the counts the header claims, before anything is allocated
    budget.check(path, f"header line {vertex.line}", vertices=vertex.count)
    budget.check(path, f"header line {face.line}", faces=face.count)
    if vertex.count == 0 or face.count == 0:
        raise InputError(path, "header", "expected at least one vertex and one face")

    body = data[body_start:]
    reader = (
        _PlyAscii(path, body)
        if fmt == "ascii"
        else _PlyBinary(path, body, "<" if fmt == "binary_little_endian" else ">")
    )
    points = face_start = face_vertices = normals = None
    with_normals = all(props.count(axis) == 1 for axis in ("nx", "ny", "nz"))
    for element in elements:
        if element is vertex:
            columns = reader.scalars(element)
            points = np.ascontiguousarray(columns[:, [props.index(a) for a in "xyz"]], dtype=np.float64)
            if with_normals:
                normals = np.ascontiguousarray(columns[:, [props.index(a) for a in ("nx", "ny", "nz")]], np.float64)
        elif element is face:
            face_start, face_vertices = reader.lists(element, element.props.index(index_prop), budget)
        else:
            reader.skip(element)
    reader.finish()
    bad = first_bad_point(points)
    if bad is not None:
        raise InputError(path, f"vertex[{bad[0]}]", bad[1])
    if normals is not None:
        bad_normal = np.flatnonzero(~np.isfinite(normals).all(axis=1))
        if len(bad_normal):
            raise InputError(path, f"vertex[{bad_normal[0]}].nx", "expected a finite normal")
    lengths = np.diff(face_start)
    short = np.flatnonzero(lengths < 3)
    if len(short):
        raise InputError(path, f"face[{short[0]}]", f"expected at least 3 vertices, got {lengths[short[0]]}")
    bad = np.flatnonzero((face_vertices < 0) | (face_vertices >= len(points)))
    if len(bad):
        f = int(np.searchsorted(face_start, bad[0], side="right") - 1)
        raise InputError(
            path, f"face[{f}][{bad[0] - face_start[f]}]",
            f"expected a vertex index in 0..{len(points) - 1}, got {face_vertices[bad[0]]}",
        )  # fmt: skip
    return points, face_start, face_vertices, normals


def _lists_by_rows(reader, element: _Element, which: int, budget: MeshBudget) -> tuple[np.ndarray, np.ndarray]:
    """Face lists read row by row (either PLY reader): ``(face_start, corners)``."""
    corners = array("q")
    lengths = array("q")
    for i in range(element.count):
        face = reader._row(element, i)[which]
        corners.extend(face)
        lengths.append(len(face))
        if len(corners) > budget.corners:
            budget.check(reader.path, f"{element.name}[{i}]", corners=len(corners))
    return offsets_from_lengths(np.frombuffer(lengths, np.int64)), np.frombuffer(corners, np.int64).copy()


class _PlyAscii:
    """ASCII PLY data: whitespace-separated tokens, one element per line by convention."""

    def __init__(self, path: Path, body: bytes) -> None:
        self.path = path
        self.tokens = (m.group() for m in re.finditer(rb"\S+", body))  # lazy: memory O(1)

    def _next(self, where: str) -> bytes:
        token = next(self.tokens, None)
        if token is None:
            raise InputError(
                self.path,
                where,
                _ENDS_EARLY,
            )
        return token

    def _number(self, where: str, dtype: str) -> float | int:
        token = self._next(where)
        try:
            return float(token) if dtype[0] == "f" else int(token)
        except ValueError:
            kind = "a number" if dtype[0] == "f" else "an integer"
            raise InputError(self.path, where, f"expected {kind}, got {token.decode('ascii', 'replace')!r}") from None

    def scalars(self, element: _Element) -> np.ndarray:
        out = np.empty((element.count, len(element.props)), dtype=np.float64)
        for i in range(element.count):
            where = f"{element.name}[{i}]"
            for j, prop in enumerate(element.props):
                out[i, j] = self._number(where, prop.dtype)
        return out

    def _row(self, element: _Element, i: int) -> list:
        row: list = []
        where = f"{element.name}[{i}]"
        for prop in element.props:
            if prop.is_list:
                count = self._number(where, prop.count_dtype)
                if count < 0:
                    raise InputError(self.path, where, f"expected a list length >= 0, got {count}")
                row.append([self._number(where, prop.dtype) for _ in range(count)])
            else:
                row.append(self._number(where, prop.dtype))
        return row

    def lists(self, element: _Element, which: int, budget: MeshBudget) -> tuple[np.ndarray, np.ndarray]:
        return _lists_by_rows(self, element, which, budget)

    def skip(self, element: _Element) -> None:
        for i in range(element.count):
            self._row(element, i)

    def finish(self) -> None:
        if next(self.tokens, None) is not None:
            raise InputError(
                self.path,
                "",
                "expected the end of the data after the declared elements (header counts wrong?)",
            )


class _PlyBinary:
    """Binary PLY data in one byte order."""

    def __init__(self, path: Path, body: bytes, order: str) -> None:
        self.path, self.body, self.order, self.at = path, body, order, 0

    def _truncated(self, where: str) -> InputError:
        return InputError(
            self.path,
            where,
            _ENDS_EARLY,
        )

    def _struct(self, dtype: str, count: int = 1) -> struct.Struct:
        return struct.Struct(f"{self.order}{count}{_STRUCT[dtype]}")

    def scalars(self, element: _Element) -> np.ndarray:
        row = np.dtype([(f"p{j}", self.order + p.dtype) for j, p in enumerate(element.props)])
        if element.count * row.itemsize > len(self.body) - self.at:
            raise self._truncated(f"{element.name}[{(len(self.body) - self.at) // max(row.itemsize, 1)}]")
        table = np.frombuffer(self.body, dtype=row, count=element.count, offset=self.at)
        self.at += element.count * row.itemsize
        out = np.empty((element.count, len(element.props)), dtype=np.float64)
        for j in range(len(element.props)):
            out[:, j] = table[f"p{j}"]
        return out

    def _row(self, element: _Element, i: int) -> list:
        row: list = []
        for prop in element.props:
            if prop.is_list:
                (count,) = self._read(self._struct(prop.count_dtype), element, i)
                if count < 0:
                    raise InputError(
                        self.path,
                        f"{element.name}[{i}]",
                        f"expected a list length >= 0, got {count}",
                    )
                row.append(self._read(self._struct(prop.dtype, count), element, i) if count else ())
            else:
                row.append(self._read(self._struct(prop.dtype), element, i)[0])
        return row

    def _read(self, layout: struct.Struct, element: _Element, i: int) -> tuple:
        if self.at + layout.size > len(self.body):
            raise self._truncated(f"{element.name}[{i}]")
        values = layout.unpack_from(self.body, self.at)
        self.at += layout.size
        return values

    def _uniform(self, element: _Element, which: int) -> tuple[np.ndarray, np.ndarray] | None:
        """All rows with the first row's list lengths, read in one pass; None if they differ."""
        start = self.at
        first = self._row(element, 0)
        self.at = start
        fields = []
        for j, prop in enumerate(element.props):
            if prop.is_list:
                fields.append((f"n{j}", self.order + prop.count_dtype))
                fields.append((f"p{j}", self.order + prop.dtype, (len(first[j]),)))
            else:
                fields.append((f"p{j}", self.order + prop.dtype))
        row = np.dtype(fields)
        if len(first[which]) < 3 or element.count * row.itemsize > len(self.body) - start:
            return None  # the row-by-row path reports exactly where it goes wrong
        table = np.frombuffer(self.body, dtype=row, count=element.count, offset=start)
        for j, prop in enumerate(element.props):
            if prop.is_list and not np.all(table[f"n{j}"] == len(first[j])):
                return None
        self.at = start + element.count * row.itemsize
        indices = table[f"p{which}"].astype(np.int64).reshape(-1)
        n = len(first[which])
        return np.arange(element.count + 1, dtype=np.int64) * n, indices

    def lists(self, element: _Element, which: int, budget: MeshBudget) -> tuple[np.ndarray, np.ndarray]:
        fast = self._uniform(element, which)
        if fast is not None:
            budget.check(self.path, element.name, corners=len(fast[1]))
            return fast
        return _lists_by_rows(self, element, which, budget)

    def skip(self, element: _Element) -> None:
        if not any(p.is_list for p in element.props):
            self.scalars(element)
            return
        for i in range(element.count):
            self._row(element, i)

    def finish(self) -> None:
        extra = len(self.body) - self.at
        if extra:
            raise InputError(
                self.path, "",
                f"expected the end of the data after the declared elements, {extra} bytes more"
                " (header counts wrong?)",
            )  # fmt: skip
