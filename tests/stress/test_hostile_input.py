"""Hostile input: fuzz the scene loader and the mesh readers (issue 5, part 4).

Every input, however broken, must either load (and then hold only finite numbers within the
documented limits) or raise :class:`~scanline.errors.InputError` whose message is one line
naming the file. Any other exception is a crash, and an input that takes more than 3 s to load
or refuse is a hang. Every scene that loads is also rendered (at most 32 x 32) and must give
finite pixels: "either renders or ends with a one-line error". Four kinds of input:

- **structured mutations** of a valid scene: values replaced by wrong types, NaN, infinities,
  huge, tiny and negative numbers; keys deleted, unknown keys added, known keys added at the
  wrong level; values nested in arrays or tables where they should not be; entries duplicated;
- **legal extremes**: numbers replaced by numbers at the edges of what is allowed (1e9, 1e-9,
  0, ...), so that many scenes still load and reach the renderer;
- **byte-level mutations** of a valid scene file: bytes flipped, inserted, deleted, duplicated,
  the file truncated, TOML-significant tokens spliced in;
- **byte-level mutations** of mesh files (OBJ, ASCII PLY, binary PLY of both byte orders), plus
  header counts replaced by lies.

The fast form (the default, in CI) runs a bounded, derandomised number of examples; with
``STRESS_FULL=1`` (``make stress``) it runs many more, randomly, and writes the figures (inputs
tried, loaded, rendered, rejected, crashes) to ``benchmarks/results/fuzz.json``; the bombs
(inputs built to exhaust memory or time) run in both forms.
"""

from __future__ import annotations

import copy
import datetime
import json
import math
import os
import re
import shutil
import time
import tomllib
import tracemalloc
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scanline.errors import InputError, one_line
from scanline.scene import MAX_FACES, MAX_PIXELS, MAX_VERTICES, Scene, load_scene
from tests.scene_text import camera, light, scene_object, table, toml_document

FULL = os.environ.get("STRESS_FULL") == "1"
DATA = Path(__file__).parent.parent / "data"
RESULTS = Path(__file__).parent.parent.parent / "benchmarks" / "results" / "fuzz.json"

EXAMPLES = {"structured": 20000, "extremes": 3000, "scene_bytes": 10000, "mesh_bytes": 10000}
if not FULL:
    EXAMPLES = {"structured": 300, "extremes": 150, "scene_bytes": 200, "mesh_bytes": 250}

LOAD_DEADLINE_S = 3.0  # loading (or refusing) one input slower than this counts as a hang
SETTINGS = dict(
    deadline=None,  # the load is timed by _outcome; a render may first compile a kernel
    derandomize=not FULL,  # CI is deterministic; the full run explores
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

MESHES = ["cube.obj", "pyramid-vtvn.obj", "cube-ascii.ply", "cube-le.ply", "cube-be.ply",
          "pyramid-mixed-le.ply"]  # fmt: skip

# the seed of every mutation; the byte-level fuzz mutates this very text
SEED_TEXT = "\n" + "\n".join([
    camera(eye=[0, 1.5, 6], look_at=[0, 0, 0], up=[0, 1, 0], fov=40, width=48, height=32, background=[0.1, 0.1, 0.2]),
    table("[materials.red]", ka=0.1, kd=[0.8, 0.1, 0.1], ks=0.4, n=40),
    scene_object(primitive="sphere", slices=12, stacks=6, material="red"),
    scene_object(
        primitive="cube", scale=[1, 2, 0.5], rotate={"y": 30, "x": 10}, translate=[1, 0, 0], shading="flat",
        material={"kd": 0.5, "ks": [0.1, 0.2, 0.3], "n": 20, "kt": 0.2},
    ),
    scene_object(points=[[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0]], faces=[[0, 1, 2, 3, 4, 5]], type="open"),
    scene_object(mesh="meshes/cube.obj", rotate=[0, 45, 0], shading="gouraud", crease_angle=30),
    scene_object(mesh="meshes/pyramid-mixed-le.ply", scale=0.5),
    light("ambient", intensity=0.1),
    light("point", position=[2, 3, 4], attenuation=[0, 1, 0]),
    light("directional", direction=[0, -1, -1], intensity=[1, 0.9, 0.8]),
    light("spot", position=[0, 5, 0], direction=[0, -1, 0], exponent=5, cutoff=30, flaps={"x": [-1, 1], "z": [-2, 2]}),
    table("[render]", specular="blinn"),
])  # fmt: skip
SEED = tomllib.loads(SEED_TEXT)

# --- what happened, for the report -------------------------------------------------------------

FIGURES = ("tried", "loaded", "rendered", "rejected", "crashes")
COUNTS: dict[str, Counter] = {kind: Counter(dict.fromkeys(FIGURES, 0)) for kind in EXAMPLES}


@pytest.fixture(scope="module", autouse=True)
def _write_figures():
    yield
    if not FULL:
        return
    total = Counter()
    for counts in COUNTS.values():
        total.update(counts)
    figures = {
        "command": "make stress  (STRESS_FULL=1 python -m pytest -q tests/stress)",
        "kinds": {kind: dict(counts) for kind, counts in COUNTS.items()},
        "total": {key: total[key] for key in FIGURES},
        "examples_per_kind": EXAMPLES,
        "load_deadline_s": LOAD_DEADLINE_S,
        "meaning": "tried = inputs run; loaded = returned a Scene (whose numbers were all "
        "checked finite and within limits); rendered = of those, rendered at <= 32 x 32 with "
        "finite pixels; rejected = raised InputError with a one-line message; crashes = any "
        "other exception (the test fails on the first). mesh_bytes: each fuzzed mesh file is "
        "loaded through a scene that refers to it.",
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    temporary = RESULTS.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(figures, indent=2) + "\n")
    temporary.replace(RESULTS)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A folder with the mesh files the seed scene refers to; the renderer warmed up on it."""
    root = tmp_path_factory.mktemp("hostile")
    (root / "meshes").mkdir()
    for name in MESHES:
        shutil.copy(DATA / name, root / "meshes" / name)
    (root / "seed.toml").write_text(SEED_TEXT)
    _check_renders(load_scene(root / "seed.toml"))  # compiles the kernels outside the deadline
    return root


def _check_loaded(scene: Scene) -> None:
    """What a scene that loads must hold: finite numbers, within the limits."""
    cam = scene.camera
    assert 1 <= cam.width_px and 1 <= cam.height_px and cam.width_px * cam.height_px <= MAX_PIXELS
    for array in (cam.eye, cam.look_at, cam.up, cam.background_linear):
        assert np.isfinite(array).all()
    assert np.isfinite([cam.fov_deg, cam.view_height, cam.near]).all()
    faces = vertices = 0
    for obj in scene.objects:
        mesh = obj.mesh
        assert np.isfinite(mesh.points).all() and np.isfinite(obj.world_from_model).all()
        lengths = np.diff(mesh.face_start)
        assert (lengths >= 3).all()
        assert len(mesh.face_vertices) == 0 or (
            mesh.face_vertices.min() >= 0 and mesh.face_vertices.max() < len(mesh.points)
        )
        for value in (obj.material.ka, obj.material.kd, obj.material.ks, obj.material.kt):
            assert np.isfinite(value).all() and (value >= 0).all()
        assert (obj.material.kt <= 1).all()
        faces += mesh.face_count
        vertices += len(mesh.points)
    assert faces <= MAX_FACES and vertices <= MAX_VERTICES
    for lamp in scene.lights:
        assert np.isfinite(lamp.intensity).all() and np.isfinite(lamp.position).all()
        assert np.isfinite(lamp.direction).all() and np.isfinite(lamp.attenuation).all()
        if lamp.kind in ("directional", "spot"):
            assert math.isclose(float(np.linalg.norm(lamp.direction)), 1.0, rel_tol=1e-9)


def _outcome(kind: str, action, file: Path) -> None:
    """Run one input; count it; anything but a Scene or a one-line InputError fails the test."""
    COUNTS[kind]["tried"] += 1
    start = time.perf_counter()
    try:
        result = action()
    except InputError as error:
        _check_time(start, file)
        message = str(error)
        assert "\n" not in message and "\r" not in message, message
        assert message.startswith(one_line(error.file)), message
        COUNTS[kind]["rejected"] += 1
        return
    except BaseException:
        COUNTS[kind]["crashes"] += 1
        raise
    _check_time(start, file)
    COUNTS[kind]["loaded"] += 1
    if isinstance(result, Scene):
        _check_loaded(result)
        _check_renders(result)
        COUNTS[kind]["rendered"] += 1


def _check_time(start: float, file: Path) -> None:
    elapsed = time.perf_counter() - start
    assert elapsed < LOAD_DEADLINE_S, f"{file} took {elapsed:.1f} s to load or refuse (a hang)"


def _check_renders(scene: Scene) -> None:
    """A scene that loads renders (at most 32 x 32 here), with finite values in every pixel."""
    from scanline.pipeline import RenderOptions, render

    options = RenderOptions(width_px=min(scene.camera.width_px, 32), height_px=min(scene.camera.height_px, 32))
    frame = render(scene, options)
    assert frame.rgb.shape == (options.height_px, options.width_px, 3)
    assert np.isfinite(frame.rgb).all(), "a loaded scene rendered NaN or infinity"


# --- writing TOML (the standard library only reads it) -----------------------------------------


def test_toml_writer_round_trips_the_seed():
    assert tomllib.loads(toml_document(SEED)) == SEED


# --- structured mutations ----------------------------------------------------------------------

HOSTILE_VALUES = st.one_of(
    st.sampled_from(
        [
            math.nan,
            math.inf,
            -math.inf,
            1e308,
            -1e308,
            5e-324,
            1e-300,
            0,
            0.0,
            -0.0,
            -1,
            1,
            2,
            2**31,
            2**63 - 1,
            -(2**63),
            10**30,
            True,
            False,
            "",
            "nan",
            "1",
            "phong",
            "spot",
            "sphere",
            "point",
            "../../etc/passwd",
            "/dev/zero",
            "meshes/cube.obj",
            "meshes/cube-be.ply",
            "meshes",
            "a\x00b",
            "\u00e9\u7403",
            datetime.date(1979, 5, 27),
            datetime.time(7, 32),
            [],
            {},
            [0, 0, 0],
            [1, 2],
            [[1, 2, 3]],
            [math.nan] * 3,
            [0, 1, 0],
            {"type": "point"},
            {"x": 1},
            [[0, 1, 2]],
            [[0, 1]],
            [[0, 1, 99]],
        ]
    ),  # fmt: skip
    st.integers(-10, 100),
    st.floats(),
    st.text(max_size=12),
    st.lists(st.floats(-10, 10), max_size=5),
    st.lists(st.integers(-3, 10), max_size=5),
    st.dictionaries(st.text(max_size=6), st.integers(-2, 5), max_size=3),
)
# numbers that a scene may legally hold, at the edges of what is allowed
EXTREME_NUMBERS = st.one_of(
    st.sampled_from([1e9, -1e9, 1e-9, -1e-9, 1e-300, 0, 0.0, 1, 179.999, 1e6, 3, 2]),
    st.floats(-1e9, 1e9),
    st.integers(-5, 64),
)
KNOWN_KEYS = sorted(
    {"type", "eye", "look_at", "up", "width", "height", "fov", "mesh", "points", "faces",
     "primitive", "slices", "stacks", "sides", "divisions", "material", "kd", "kt", "n",
     "direction", "position", "attenuation", "cutoff", "exponent", "flaps", "x", "rotate",
     "scale", "specular", "camera", "objects", "lights", "materials", "render", "view_height"}
)  # fmt: skip


def _places(node, path=()) -> list[tuple]:
    """Every (path) to a value inside the scene data, containers included."""
    out = [path]
    if isinstance(node, dict):
        for key, value in node.items():
            out += _places(value, (*path, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            out += _places(value, (*path, index))
    return out


def _get(node, path):
    for part in path:
        node = node[part]
    return node


OPERATIONS = ["replace", "renumber", "delete", "add", "wrap_array", "wrap_table", "duplicate"]


def _mutate(scene: dict, data, operations: list[str] = OPERATIONS) -> None:
    places = _places(scene)
    if operations == ["renumber"]:
        places = [p for p in places if isinstance(_get(scene, p), int | float)] or places
    path = data.draw(st.sampled_from(places), label="path")
    target = _get(scene, path)
    operation = data.draw(st.sampled_from(operations), label="operation")
    if operation in ("add", "duplicate") or not path:
        if isinstance(target, dict):
            key = data.draw(st.one_of(st.sampled_from(KNOWN_KEYS), st.text(max_size=8)), label="key")
            target[key] = copy.deepcopy(data.draw(HOSTILE_VALUES, label="value"))
        elif isinstance(target, list) and target:
            count = data.draw(st.integers(1, 40), label="copies")
            target.extend(copy.deepcopy(target[-1]) for _ in range(count))
        return
    parent, last = _get(scene, path[:-1]), path[-1]
    if operation == "delete":
        del parent[last]
    elif operation == "renumber" and isinstance(target, int | float):
        parent[last] = data.draw(EXTREME_NUMBERS, label="number")  # often still valid
    elif operation in ("replace", "renumber"):
        parent[last] = copy.deepcopy(data.draw(HOSTILE_VALUES, label="value"))
    elif operation == "wrap_array":
        parent[last] = [target]
    else:
        parent[last] = {data.draw(st.sampled_from(KNOWN_KEYS), label="key"): target}


@settings(max_examples=EXAMPLES["structured"], **SETTINGS)
@given(data=st.data())
def test_structured_mutations_load_or_are_rejected(workdir, data):
    scene = copy.deepcopy(SEED)
    for _ in range(data.draw(st.integers(1, 4), label="mutations")):
        _mutate(scene, data)
    path = workdir / "structured.toml"
    path.write_text(toml_document(scene), encoding="utf-8")
    _outcome("structured", lambda: load_scene(path), path)


@settings(max_examples=EXAMPLES["extremes"], **SETTINGS)
@given(data=st.data())
def test_legal_extremes_load_and_render_or_are_rejected(workdir, data):
    scene = copy.deepcopy(SEED)
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        _mutate(scene, data, ["renumber"])
    path = workdir / "extremes.toml"
    path.write_text(toml_document(scene), encoding="utf-8")
    _outcome("extremes", lambda: load_scene(path), path)


# --- byte-level mutations ----------------------------------------------------------------------

TOKENS = [
    b"[", b"]", b"[[", b"]]", b"{", b"}", b"=", b",", b".", b'"', b"'", b"\n", b"#", b"-",
    b"nan", b"inf", b"-inf", b"1e999", b"0", b"-1", b"99999999999999999999", b"true",
    b"\x00", b"\xff", b"\xef\xbb\xbf", b"\xe9", b"\n[[objects]]\n", b"\n[[lights]]\n",
    b"\n[camera]\n", b'mesh = "meshes/cube.obj"\n', b"type = ", b"\\u0000", b"1979-05-27",
]  # fmt: skip


@st.composite
def mutated_bytes(draw, seed: bytes, tokens: list[bytes]) -> bytes:
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, 6), label="edits")):
        at = draw(st.integers(0, len(data)), label="at")
        edit = draw(st.sampled_from(["flip", "insert", "token", "delete", "duplicate", "truncate"]))
        if edit == "flip" and at < len(data):
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif edit == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif edit == "token":
            data[at:at] = draw(st.sampled_from(tokens))
        elif edit == "delete":
            del data[at : at + draw(st.integers(1, 16))]
        elif edit == "duplicate":
            data[at:at] = data[at : at + draw(st.integers(1, 64))]
        elif edit == "truncate":
            del data[at:]
    return bytes(data)


@settings(max_examples=EXAMPLES["scene_bytes"], **SETTINGS)
@given(blob=mutated_bytes(SEED_TEXT.encode(), TOKENS))
def test_byte_mutations_of_scene_files_load_or_are_rejected(workdir, blob):
    path = workdir / "bytes.toml"
    path.write_bytes(blob)
    _outcome("scene_bytes", lambda: load_scene(path), path)


MESH_TOKENS = [
    b"\n", b" ", b"-", b"nan", b"inf", b"1e999", b"0", b"-1", b"4294967295", b"/", b"//",
    b"\nf 1 2 99\n", b"\nf 0 0 0\n", b"\nf -9 1 2\n", b"\nv 1 2\n", b"\nv nan 0 0\n",
    b"\x00", b"\xff", b"element face 99999999\n", b"property list uchar int vertex_indices\n",
    b"end_header\n", b"format ascii 1.0\n", b"comment \n",
]  # fmt: skip


@st.composite
def lying_mesh(draw) -> tuple[str, bytes]:
    name = draw(st.sampled_from(MESHES), label="mesh")
    blob = (DATA / name).read_bytes()
    counts = list(re.finditer(rb"(element \w+ )(\d+)", blob))  # PLY headers only
    if counts and draw(st.booleans(), label="lie about a count"):
        match = draw(st.sampled_from(counts))
        lie = str(draw(st.sampled_from([0, 1, 2, 7, 9, 2**31, 2**40, 10**15]))).encode()
        blob = blob[: match.start(2)] + lie + blob[match.end(2) :]
    return name, draw(mutated_bytes(blob, MESH_TOKENS))


@settings(max_examples=EXAMPLES["mesh_bytes"], **SETTINGS)
@given(mesh=lying_mesh())
def test_byte_mutations_of_mesh_files_load_or_are_rejected(workdir, mesh):
    name, blob = mesh
    path = workdir / f"fuzzed{Path(name).suffix}"
    path.write_bytes(blob)
    scene = workdir / "fuzzed-mesh.toml"
    scene.write_text(CAMERA + f'[[objects]]\nmesh = "{path.name}"\n')
    _outcome("mesh_bytes", lambda: load_scene(scene), path)  # checked, then rendered


# --- bombs: inputs built to exhaust memory or time are refused at once -------------------------

CAMERA = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n"
BIG_SPHERE = '[[objects]]\nprimitive = "sphere"\nslices = 2048\nstacks = 1100\n'  # 2 252 800 faces: two pass the cap
PLY_HEADER = (
    "ply\nformat {fmt} 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nelement face {faces}\nproperty list {count} int vertex_indices\nend_header\n"
)


def _bomb(workdir: Path, name: str) -> Path:
    folder = workdir / "bombs"
    folder.mkdir(exist_ok=True)
    scene = folder / f"{name}.toml"
    if name == "primitive of 16M faces":
        scene.write_text(CAMERA + '[[objects]]\nprimitive = "sphere"\nslices = 4096\nstacks = 4096\n')
    elif name == "two 2048 x 1100 spheres":
        scene.write_text(CAMERA + BIG_SPHERE * 2)
    elif name == "image of 2^28 pixels":
        scene.write_text(CAMERA.replace("[camera]\n", "[camera]\nwidth = 16384\nheight = 16384\n"))
    elif name == "sparse 4 GiB scene file":
        scene.write_bytes(CAMERA.encode())
        os.truncate(scene, 2**32)
    elif name == "arrays nested 10^5 deep":
        scene.write_text(CAMERA + "background = " + "[" * 100_000 + "]" * 100_000 + "\n")
    else:
        mesh = folder / f"{name}.ply"
        if name == "sparse 4 GiB mesh file":
            mesh.write_bytes(PLY_HEADER.format(fmt="ascii", faces=1, count="uchar").encode())
            os.truncate(mesh, 2**32)
        elif name == "PLY header claiming 2^40 faces":
            header = PLY_HEADER.format(fmt="binary_little_endian", faces=2**40, count="uchar")
            mesh.write_bytes(header.encode() + bytes(36 + 13))
        elif name == "PLY list of 2^32-1 indices":
            header = PLY_HEADER.format(fmt="binary_little_endian", faces=1, count="uint")
            mesh.write_bytes(header.encode() + bytes(36) + b"\xff\xff\xff\xff" + bytes(12))
        scene.write_text(CAMERA + f'[[objects]]\nmesh = "{mesh.name}"\n')
    return scene


BOMBS = [
    "primitive of 16M faces", "two 2048 x 1100 spheres", "image of 2^28 pixels",
    "sparse 4 GiB scene file", "arrays nested 10^5 deep", "sparse 4 GiB mesh file",
    "PLY header claiming 2^40 faces", "PLY list of 2^32-1 indices",
]  # fmt: skip


@pytest.mark.parametrize("name", BOMBS)
def test_bombs_are_refused_at_once_and_without_memory(workdir, name):
    scene = _bomb(workdir, name)
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(InputError) as caught:
            load_scene(scene)
        elapsed = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert "\n" not in str(caught.value)
    assert elapsed < 2.0, f"{name}: {elapsed:.2f} s to refuse ({caught.value})"
    assert peak < 64 * 2**20, f"{name}: {peak / 2**20:.0f} MiB allocated to refuse it"
