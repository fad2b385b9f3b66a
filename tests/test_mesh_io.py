"""Mesh files: OBJ and PLY (ASCII, binary little and big endian) and the files that lie.

Every malformed file must end in an InputError naming the file and where in it the problem is
(``line 12`` for OBJ, ``face[3][1]`` for PLY) with an 'expected ...' message on one line.
"""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from scanline.errors import InputError
from scanline.mesh import Mesh, mesh_from_faces
from scanline.mesh_io import MeshBudget, read_bounded, read_mesh
from scanline.mesh_io.bounds import NotRegularFileError
from scanline.primitives import cube

DATA = Path(__file__).parent / "data"
CUBE_FACES = [list(f) for f in cube().faces()]
PYRAMID_POINTS = np.array([[-0.5, -0.5, -0.5], [0.5, -0.5, -0.5], [0.5, -0.5, 0.5], [-0.5, -0.5, 0.5], [0.0, 0.5, 0.0]])
PYRAMID_FACES = [[0, 1, 2, 3], [0, 3, 4], [3, 2, 4], [2, 1, 4], [1, 0, 4]]


def ply_bytes(
    points,
    faces,
    *,
    fmt: str = "binary_little_endian",
    coord: str = "float",
    count: str = "uchar",
    index: str = "int",
    declared_vertices: int | None = None,
    declared_faces: int | None = None,
) -> bytes:
    """A PLY file of ``points`` (V, 3) and ``faces`` (lists of indices) in any format."""
    header = [
        "ply",
        f"format {fmt} 1.0",
        f"element vertex {len(points) if declared_vertices is None else declared_vertices}",
        f"property {coord} x",
        f"property {coord} y",
        f"property {coord} z",
        f"element face {len(faces) if declared_faces is None else declared_faces}",
        f"property list {count} {index} vertex_indices",
        "end_header",
    ]
    out = bytearray(("\n".join(header) + "\n").encode())
    if fmt == "ascii":
        out += b"".join(f"{x!r} {y!r} {z!r}\n".encode() for x, y, z in np.asarray(points).tolist())
        out += b"".join((" ".join(map(str, [len(f), *f])) + "\n").encode() for f in faces)
        return bytes(out)
    order = "<" if fmt == "binary_little_endian" else ">"
    code = {"float": "f", "double": "d"}[coord]
    ccode = {"uchar": "B", "ushort": "H", "int": "i", "uint": "I", "char": "b"}[count]
    icode = {"int": "i", "uint": "I", "ushort": "H", "short": "h"}[index]
    out += np.asarray(points, dtype=order + {"f": "f4", "d": "f8"}[code]).tobytes()
    for f in faces:
        out += struct.pack(f"{order}{ccode}{len(f)}{icode}", len(f), *f)
    return bytes(out)


def write(tmp_path: Path, name: str, data: bytes | str) -> Path:
    path = tmp_path / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def faces_of(mesh) -> list[list[int]]:
    return [f.tolist() for f in mesh.faces()]


def error_of(path: Path) -> InputError:
    with pytest.raises(InputError) as caught:
        read_mesh(path)
    message = str(caught.value)
    assert "\n" not in message and message.startswith(f"{path}: ")
    return caught.value


# --- files that are right ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["cube.obj", "cube-ascii.ply", "cube-le.ply", "cube-be.ply"])
def test_cube_files_read_as_the_cube_primitive(name):
    mesh = read_mesh(DATA / name)
    reference = cube()
    np.testing.assert_array_equal(mesh.points, reference.points)
    assert faces_of(mesh) == CUBE_FACES
    assert mesh.points.dtype == np.float64 and mesh.face_vertices.dtype == np.int64


def test_obj_with_vt_vn_forms_and_negative_indices():
    mesh = read_mesh(DATA / "pyramid-vtvn.obj")
    np.testing.assert_array_equal(mesh.points, PYRAMID_POINTS)
    assert faces_of(mesh) == PYRAMID_FACES


def test_binary_ply_with_mixed_face_sizes_takes_the_row_path():
    mesh = read_mesh(DATA / "pyramid-mixed-le.ply")
    np.testing.assert_allclose(mesh.points, PYRAMID_POINTS)
    assert faces_of(mesh) == PYRAMID_FACES


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
@pytest.mark.parametrize("faces", [PYRAMID_FACES, [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]])
def test_ply_formats_agree(tmp_path, fmt, faces):
    path = write(tmp_path, "m.ply", ply_bytes(PYRAMID_POINTS, faces, fmt=fmt, coord="double"))
    mesh = read_mesh(path)
    np.testing.assert_array_equal(mesh.points, PYRAMID_POINTS)
    assert faces_of(mesh) == faces


def test_obj_forward_references_and_crlf(tmp_path):
    text = "f 1 2 3\r\nv 0 0 0\r\nv 1 0 0\r\nv 0 1 0 1.0\r\n"  # 4th component w is ignored
    mesh = read_mesh(write(tmp_path, "m.obj", text))
    assert faces_of(mesh) == [[0, 1, 2]]


def test_big_binary_ply_is_read_vectorised(tmp_path):
    rng = np.random.default_rng(1)
    points = rng.random((300_000, 3))
    faces = rng.integers(0, len(points), size=(600_000, 3))
    header = (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 300000\nproperty float x\n"
        b"property float y\nproperty float z\nelement face 600000\n"
        b"property list uchar int vertex_indices\nend_header\n"
    )
    rows = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rows["n"], rows["i"] = 3, faces
    path = write(tmp_path, "big.ply", header + points.astype("<f4").tobytes() + rows.tobytes())
    start = time.perf_counter()
    mesh = read_mesh(path)
    elapsed = time.perf_counter() - start
    assert mesh.face_count == 600_000
    np.testing.assert_array_equal(mesh.face_vertices.reshape(-1, 3), faces)
    np.testing.assert_array_equal(mesh.points, points.astype("<f4"))
    assert elapsed < 1.5, f"600k faces took {elapsed:.2f} s: the vectorised path was not taken"


def test_budget_is_taken_and_enforced(tmp_path):
    budget = MeshBudget(faces=10, vertices=100, corners=100)
    read_mesh(DATA / "cube.obj", budget=budget)
    assert (budget.faces, budget.vertices, budget.corners) == (4, 92, 76)
    with pytest.raises(InputError, match="expected at most 4 faces"):
        read_mesh(DATA / "cube-le.ply", budget=budget)


def test_ply_header_counts_are_checked_before_allocating(tmp_path):
    # a header claiming 10^12 faces over a file of a few bytes must fail at once
    data = ply_bytes(PYRAMID_POINTS, PYRAMID_FACES, declared_faces=10**12)
    path = write(tmp_path, "huge.ply", data)
    budget = MeshBudget(faces=2**22, vertices=2**22, corners=2**24)
    with pytest.raises(InputError) as caught:
        read_mesh(path, budget=budget)
    assert caught.value.key == "header line 7" and "expected at most 4194304 faces" in str(caught.value)


# --- files that lie -------------------------------------------------------------------------------


OBJ_CASES = [
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4", "expected vertex indices in 1..3, got 4"),
    (
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n",
        "line 4",
        "expected a vertex index in 1..n or -3..-1, got 0",
    ),
    ("v 0 0 0\nv 1 0 0\nf -1 -2 -3\nv 0 1 0\n", "line 3", "got -3"),
    (
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n",
        "line 4",
        "expected a face of at least 3 vertices, got 2",
    ),
    ("v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n", "line 2", "expected 'v x y z'"),
    ("v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n", "line 2", "expected three numbers after 'v'"),
    ("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", "line 2", "expected finite coordinates"),
    ("v 0 0 0\nv 1 inf 0\nv 0 1 0\nf 1 2 3\n", "line 2", "expected finite coordinates"),
    ("v 0 0 0\nv 1e12 0 0\nv 0 1 0\nf 1 2 3\n", "line 2", "expected coordinates in [-1e9, 1e9]"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "line 4", "expected a vertex index, got 'x'"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 /2 3\n", "line 4", "expected a vertex index, got '/2'"),
    ("v 0 0 0\n", "", "expected at least one face"),
    ("# nothing\n", "", "expected at least one vertex"),
]


@pytest.mark.parametrize("text, key, expected", OBJ_CASES)
def test_bad_obj(tmp_path, text, key, expected):
    error = error_of(write(tmp_path, "bad.obj", text))
    assert error.key == key
    assert expected in error.expected


def test_a_bad_obj_vertex_is_named_by_its_line_and_its_number(tmp_path):
    # comments, blank lines, faces and other records between the vertices: the line is the
    # one the vertex was written on; a non-finite vertex is reported before an earlier huge one
    text = "# a\nv 0 0 0\n\nvn 0 0 1\nv 1e12 0 0\nf 1 2 3\no thing\n  v 1 nan 0 # here\nv 0 1 0\n"
    error = error_of(write(tmp_path, "bad.obj", text))
    assert (error.key, error.expected) == ("line 8", "expected finite coordinates, got [1.0, nan, 0.0] (vertex 3)")
    error = error_of(write(tmp_path, "huge.obj", text.replace("nan", "0")))
    assert (error.key, error.expected) == ("line 5", "expected coordinates in [-1e9, 1e9], got [1000000000000.0, 0.0, 0.0] (vertex 2)")


def test_obj_not_utf8(tmp_path):
    error = error_of(write(tmp_path, "bad.obj", b"v 0 0 0\xff\n"))
    assert "expected a UTF-8 text OBJ file" in error.expected


def _ply_cases():
    good = ply_bytes(PYRAMID_POINTS, PYRAMID_FACES)
    tris = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]
    yield "truncated vertices", good[: good.index(b"end_header") + 40], "vertex[", "ends early"
    yield "truncated faces (mixed)", good[:-3], "face[4]", "ends early"
    yield "truncated faces (uniform)", ply_bytes(PYRAMID_POINTS, tris)[:-1], "face[3]", "ends early"
    yield "trailing bytes", good + b"\0\0\0\0", "", "4 bytes more"
    yield (
        "more faces declared",
        ply_bytes(PYRAMID_POINTS, tris, declared_faces=5),
        "face[4]",
        "ends early",
    )
    yield (
        "fewer faces declared",
        ply_bytes(PYRAMID_POINTS, tris, declared_faces=3),
        "",
        "13 bytes more",
    )
    yield (
        "index out of range",
        ply_bytes(PYRAMID_POINTS, [[0, 1, 5]]),
        "face[0][2]",
        "expected a vertex index in 0..4, got 5",
    )
    yield "negative index", ply_bytes(PYRAMID_POINTS, [[0, -1, 2]]), "face[0][1]", "got -1"
    yield (
        "uniform index out of range",
        ply_bytes(PYRAMID_POINTS, [[0, 1, 2], [0, 9, 2]]),
        "face[1][1]",
        "got 9",
    )
    yield (
        "two-vertex face",
        ply_bytes(PYRAMID_POINTS, [[0, 1, 2], [0, 1]]),
        "face[1]",
        "at least 3 vertices, got 2",
    )
    yield (
        "nan vertex",
        ply_bytes(np.array([[0, 0, 0], [1, np.nan, 0], [0, 1, 0]]), [[0, 1, 2]]),
        "vertex[1]",
        "expected finite coordinates",
    )
    yield (
        "inf vertex ascii",
        ply_bytes(np.array([[0, 0, 0], [1, 0, 0], [np.inf, 1, 0]]), [[0, 1, 2]], fmt="ascii"),
        "vertex[2]",
        "finite",
    )
    yield (
        "ascii short",
        ply_bytes(PYRAMID_POINTS, PYRAMID_FACES, fmt="ascii")[:-6],
        "face[4]",
        "ends early",
    )
    yield (
        "ascii extra",
        ply_bytes(PYRAMID_POINTS, PYRAMID_FACES, fmt="ascii") + b"7\n",
        "",
        "expected the end of the data",
    )
    yield (
        "ascii float index",
        ply_bytes(PYRAMID_POINTS, [[0, 1, 2]], fmt="ascii").replace(b"3 0 1 2", b"3 0 1.5 2"),
        "face[0]",
        "expected an integer, got '1.5'",
    )
    yield (
        "ascii word",
        ply_bytes(PYRAMID_POINTS, [[0, 1, 2]], fmt="ascii").replace(b"0.5 0.0", b"half 0.0", 1),
        "vertex[4]",
        "expected a number, got 'half'",
    )
    yield (
        "negative list length",
        ply_bytes(PYRAMID_POINTS, [[0, 1, 2]], count="char").replace(b"\x03\0\0\0\0", b"\xff\0\0\0\0"),
        "face[0]",
        "expected a list length >= 0, got -1",
    )
    yield "not ply", b"plx\nformat ascii 1.0\nend_header\n", "header", "starting with 'ply'"
    yield "no end_header", b"ply\nformat ascii 1.0\n", "header", "'end_header'"
    yield (
        "bad format",
        good.replace(b"binary_little_endian", b"binary_middle_endian"),
        "header",
        "format",
    )
    yield "bad version", good.replace(b" 1.0", b" 2.0"), "header line 2", "format"
    yield (
        "bad count",
        good.replace(b"element vertex 5", b"element vertex -5"),
        "header line 3",
        "count >= 0",
    )
    yield (
        "unknown type",
        good.replace(b"property float y", b"property quad y"),
        "header line 5",
        "property TYPE NAME",
    )
    yield (
        "float list length",
        good.replace(b"list uchar", b"list float"),
        "header line 8",
        "integer type for a list's length",
    )
    yield (
        "float indices",
        good.replace(b"uchar int", b"uchar float"),
        "header line 7",
        "integer type for vertex indices",
    )
    yield (
        "no z",
        good.replace(b"property float z", b"property float w"),
        "header line 3",
        "x, y and z",
    )
    yield (
        "no faces",
        good.replace(b"element face", b"element facet"),
        "header",
        "one 'element face'",
    )
    yield (
        "no list",
        good.replace(b"property list uchar int vertex_indices", b"property int vertex_indices"),
        "header line 7",
        "list property",
    )
    yield (
        "zero faces",
        ply_bytes(PYRAMID_POINTS, [], declared_faces=0),
        "header",
        "at least one vertex and one face",
    )
    yield (
        "junk keyword",
        good.replace(b"element face", b"elephant face"),
        "header line 7",
        "got 'elephant'",
    )


@pytest.mark.parametrize("data, key, expected", [c[1:] for c in _ply_cases()], ids=[c[0] for c in _ply_cases()])
def test_bad_ply(tmp_path, data, key, expected):
    error = error_of(write(tmp_path, "bad.ply", data))
    assert error.key.startswith(key) if key.endswith("[") else error.key == key, error
    assert expected in error.expected, error


def test_missing_unreadable_and_wrong_suffix(tmp_path):
    assert "mesh file not found" in error_of(tmp_path / "none.ply").expected
    folder = tmp_path / "folder.obj"
    folder.mkdir()
    assert error_of(folder).expected == "mesh file is not a regular file (a directory)"
    assert "ending in .obj or .ply" in error_of(write(tmp_path, "m.stl", b"solid")).expected


def test_fifo_and_device_are_not_regular_files(tmp_path):
    # issue 16 item 8: refused from os.stat, never opened (opening a FIFO blocks)
    os.mkfifo(tmp_path / "fifo.ply")
    (tmp_path / "null.obj").symlink_to(os.devnull)
    assert error_of(tmp_path / "fifo.ply").expected == "mesh file is not a regular file (a FIFO)"
    assert error_of(tmp_path / "null.obj").expected == "mesh file is not a regular file (a character device)"


def test_read_bounded_refuses_what_is_not_a_regular_file_once_opened(tmp_path):
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(NotRegularFileError, match="a FIFO"):
        read_bounded(tmp_path / "fifo", 100)  # opened without blocking, then refused


def _edge_count_by_rows(mesh: Mesh) -> int:
    """The oracle: every corner's edge to the next corner, as sorted rows, made unique."""
    edges = {tuple(sorted((int(f[c]), int(f[(c + 1) % len(f)])))) for f in mesh.faces() for c in range(len(f))}
    return len(edges)


@pytest.mark.parametrize("seed", range(5))
def test_edge_count_agrees_with_the_oracle(seed):
    rng = np.random.default_rng(seed)
    points = rng.random((30, 3))
    faces = [list(rng.choice(30, size=rng.integers(3, 7), replace=bool(seed % 2))) for _ in range(200)]
    mesh = mesh_from_faces(points, faces)
    assert mesh.edge_count == _edge_count_by_rows(mesh)
    assert cube().edge_count == 12 and mesh_from_faces(PYRAMID_POINTS, PYRAMID_FACES).edge_count == 8
    assert mesh_from_faces(np.zeros((0, 3)), []).edge_count == 0


def test_edge_count_of_a_million_faces_is_cheap(monkeypatch):
    # issue 16 item 10: np.unique on (C, 2) rows took 3-4 s here; packed int64 keys are sorted instead
    monkeypatch.setattr(np, "unique", lambda *a, **k: pytest.fail("edge_count sorts rows with np.unique"))
    n = 708  # 708 x 708 quads split in two: about 10^6 triangles
    i = (np.arange(n)[None, :] + (n + 1) * np.arange(n)[:, None]).ravel()
    triangles = np.concatenate([np.stack([i, i + 1, i + n + 2], 1), np.stack([i, i + n + 2, i + n + 1], 1)])
    mesh = Mesh(np.zeros(((n + 1) ** 2, 3)), np.arange(0, 3 * len(triangles) + 1, 3), triangles.ravel())
    start = time.perf_counter()
    assert mesh.edge_count == 2 * n * (n + 1) + n * n  # horizontal, vertical and diagonal edges
    assert time.perf_counter() - start < 2.0  # about 0.15 s; a safety margin for a loaded machine


def test_a_ply_files_vertex_normals_are_read_and_used(tmp_path):
    """nx, ny, nz as Mitsuba writes them: the corners use them instead of the crease-averaged
    face normals; a zero one keeps the computed normal; a NaN one is one line."""
    import scanline
    from scanline.errors import InputError
    from scanline.mesh_io import read_mesh
    from scanline.prepare import prepare_scene
    from tests.scene_text import light, scene_object, scene_text

    header = (
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "property float nx\nproperty float ny\nproperty float nz\nelement face 1\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    rows = ["0 0 0 0 0 2", "1 0 0 1 0 1", "1 1 0 0 0 0", "0 1 0 0 1 1"]
    path = tmp_path / "quad.ply"
    path.write_text(header + "\n".join(rows) + "\n4 0 1 2 3\n")
    mesh = read_mesh(path)
    np.testing.assert_array_equal(mesh.normals[1], [1.0, 0.0, 1.0])
    scene = scanline.parse_scene(
        scene_text(scene_object(mesh="quad.ply", type="open", shading="phong") + light("point", position=[0.5, 0.5, 2.0])),
        base=tmp_path,
    )
    corners = prepare_scene(scene).n_corner_world
    np.testing.assert_allclose(corners[0], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(corners[1], [2**-0.5, 0.0, 2**-0.5])
    np.testing.assert_allclose(corners[2], [0.0, 0.0, 1.0])  # zero in the file: the face's own
    path.write_text(header + "\n".join(rows[:2] + ["1 1 0 nan 0 1", rows[3]]) + "\n4 0 1 2 3\n")
    with pytest.raises(InputError) as caught:
        read_mesh(path)
    assert caught.value.key == "vertex[2].nx"
