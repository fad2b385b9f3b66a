"""Bad input through the real command line: exit status 2, one line on stderr, nothing written.

Each case runs ``python -m scanline render SCENE -o OUT`` (and some ``info``) in a fresh
process, as a user would. The processes run concurrently (they spend their time importing),
so the whole file takes a few seconds.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.scene_text import camera, light, scene_object

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).parent.parent

# the cases below edit this text by string replacement: its lines are the ones they name
GOOD = "\n" + "\n".join([
    camera(eye=[0, 0, 4], look_at=[0, 0, 0], width=16, height=16),
    scene_object(points=[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], faces=[[0, 1, 2, 3]]),
    light("directional", direction=[0, 0, -1]),
])  # fmt: skip

# (case, scene text or None for a special file, extra arguments, key path in the message)
CASES = [
    ("unknown key", GOOD.replace("width = 16", "widht = 16"), [], "camera.widht: unknown key"),
    ("wrong type", GOOD.replace("width = 16", 'width = "16"'), [], "camera.width: expected an integer"),
    ("nan", GOOD.replace("eye = [0, 0, 4]", "eye = [0, nan, 4]"), [], "camera.eye[1]: expected a finite number"),
    ("infinity", GOOD.replace("direction = [0, 0, -1]", "direction = [0, 0, -inf]"), [], "lights[0].direction[2]: expected a finite number"),
    ("negative resolution", GOOD.replace("width = 16", "width = -16"), [], "camera.width: expected an integer in [1, 16384], got -16"),
    ("absurd resolution", GOOD.replace("width = 16", "width = 1000000"), [], "camera.width: expected an integer in [1, 16384]"),
    ("too many pixels", GOOD.replace("width = 16\nheight = 16", "width = 16384\nheight = 16384"), [], "camera.width: expected width * height at most"),
    ("face index out of range", GOOD.replace("[[0, 1, 2, 3]]", "[[0, 1, 2, 4]]"), [], "objects[0].faces[0][3]: expected a point index in 0..3, got 4"),
    ("face of two vertices", GOOD.replace("[[0, 1, 2, 3]]", "[[0, 1, 2], [2, 3]]"), [], "objects[0].faces[1]: expected a face of at least 3"),
    ("missing mesh file", GOOD.replace("points = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]\nfaces = [[0, 1, 2, 3]]", 'mesh = "nowhere.ply"'), [], "objects[0].mesh: expected an existing mesh file"),
    ("truncated mesh file", GOOD.replace("points = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]\nfaces = [[0, 1, 2, 3]]", 'mesh = "truncated.ply"'), [], "truncated.ply: face[5]: expected more data"),
    ("mesh index out of range", GOOD.replace("points = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]\nfaces = [[0, 1, 2, 3]]", 'mesh = "bad.obj"'), [], "bad.obj: line 4: expected vertex indices in 1..3, got 9"),
    ("light without type", GOOD.replace('type = "directional"\n', ""), [], "lights[0].type: required key is missing"),
    ("unknown light type", GOOD.replace('"directional"', '"laser"'), [], 'lights[0].type: expected one of "ambient", "point", "directional", "spot", got "laser"'),
    ("zero direction", GOOD.replace("[0, 0, -1]", "[0, 0, 0]"), [], "lights[0].direction: expected a non-zero direction"),
    ("up parallel to the view", GOOD.replace("eye = [0, 0, 4]", "eye = [0, 4, 0]"), [], "camera.up: expected up not parallel"),
    ("bad toml", GOOD.replace("width = 16", "width = = 16"), [], "expected valid TOML"),
    ("not utf-8", None, [], "expected a UTF-8 TOML file"),
    ("a folder", None, [], "scene file is not a regular file (a directory)"),
    ("a FIFO", None, [], "scene file is not a regular file (a FIFO)"),
    ("empty inline mesh", GOOD.replace("points = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]\nfaces = [[0, 1, 2, 3]]", "points = []\nfaces = []"), [], "objects[0].faces: expected at least one face"),
    ("no such file", None, [], "scene file not found"),
    ("absurd width option", GOOD, ["--width", "100000"], "--width"),
]  # fmt: skip


def _scene_path(case: str, text: str | None, folder: Path) -> Path:
    folder.mkdir(parents=True)
    shutil.copy(DATA / "cube-le.ply", folder / "whole.ply")
    (folder / "truncated.ply").write_bytes((DATA / "cube-le.ply").read_bytes()[:-20])
    (folder / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    path = folder / "scene.toml"
    if case == "not utf-8":
        path.write_bytes(GOOD.replace("[camera]", "# caf\xe9\n[camera]").encode("latin-1"))
    elif case == "a folder":
        path.mkdir()
    elif case == "a FIFO":
        os.mkfifo(path)  # opening it would block: refused from os.stat
    elif case == "no such file":
        pass
    else:
        path.write_text(text, encoding="utf-8")
    return path


def _run(arguments: list[str]) -> subprocess.CompletedProcess:
    environment = {k: v for k, v in os.environ.items() if k != "SCANLINE_DEBUG"}
    return subprocess.run(
        [sys.executable, "-m", "scanline", *arguments],
        capture_output=True, text=True, timeout=120, cwd=ROOT, env=environment,
    )  # fmt: skip


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Every case through ``render`` (and ``info``), run four processes at a time."""
    root = tmp_path_factory.mktemp("cli")
    jobs = {}
    for index, (case, text, extra, _) in enumerate(CASES):
        folder = root / f"case{index}"
        scene = _scene_path(case, text, folder)
        out = folder / "out" / "image.png"
        out.parent.mkdir()
        jobs[("render", case)] = (["render", str(scene), "-o", str(out), *extra], out.parent)
        jobs[("info", case)] = (["info", str(scene), *extra], None)
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {key: pool.submit(_run, arguments) for key, (arguments, _) in jobs.items()}
        return {key: (futures[key].result(), jobs[key][1]) for key in jobs}


@pytest.mark.parametrize("command", ["render", "info"])
@pytest.mark.parametrize("case, key", [(c[0], c[3]) for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(results, command, case, key):
    process, out_folder = results[(command, case)]
    assert process.returncode == 2, process.stderr
    assert "Traceback" not in process.stderr
    lines = process.stderr.splitlines()
    assert len(lines) == 1 and process.stderr.endswith("\n"), process.stderr
    assert lines[0].startswith("scanline: error: "), lines[0]
    assert key in lines[0], lines[0]
    assert process.stdout == ""
    if out_folder is not None:
        assert list(out_folder.iterdir()) == [], "a failed render wrote something"


def test_a_good_scene_is_accepted_by_info(tmp_path):
    # the control: the same command line with the good scene succeeds
    (tmp_path / "good.toml").write_text(GOOD)
    process = _run(["info", str(tmp_path / "good.toml")])
    assert process.returncode == 0, process.stderr
