"""The documented commands of the README work, from a subprocess as a user runs them."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import numpy as np
import pytest

import scanline
from tests.conftest import ROOT

SPHERES = ROOT / "scenes" / "thesis" / "spheres.toml"
SPOTS = ROOT / "scenes" / "thesis" / "cylinder-spots.toml"


def run(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-m", "scanline", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=300
    )


def test_render_png(tmp_path):
    out = tmp_path / "spheres.png"
    result = run("render", SPHERES, "-o", out, "--width", 90, "--height", 90)
    assert result.returncode == 0, result.stderr
    assert "90 x 90" in result.stdout
    image, names = scanline.read_image(out)
    assert image.shape == (90, 90, 3) and names == ["R", "G", "B"]
    assert image.max() > 0.5


def test_render_exr_with_shading_override(tmp_path):
    out = tmp_path / "spheres.exr"
    result = run("render", SPHERES, "-o", out, "--width", 64, "--height", 48, "--shading", "phong")
    assert result.returncode == 0, result.stderr
    image, _ = scanline.read_image(out)
    direct = scanline.render(
        scanline.load_scene(SPHERES), scanline.RenderOptions(width_px=64, height_px=48, shading="phong")
    )
    np.testing.assert_array_equal(image, direct.rgb)  # EXR keeps the float32 values exactly


def test_render_exr_with_aovs(tmp_path):
    out = tmp_path / "spots.exr"
    result = run("render", SPOTS, "-o", out, "--width", 60, "--height", 60, "--aov", "depth,normal,object")
    assert result.returncode == 0, result.stderr
    image, names = scanline.read_image(out)
    assert names == ["R", "G", "B", "depth.Z", "normal.X", "normal.Y", "normal.Z", "object.id"]
    objects = image[..., 7]
    assert set(np.unique(objects)) == {-1.0, 0.0, 1.0}  # background, cylinder, floor
    depth = image[..., 3]
    assert np.all(depth[objects >= 0] > 0) and np.all(depth[objects < 0] == 0)
    normal_length = np.linalg.norm(image[..., 4:7], axis=-1)
    np.testing.assert_allclose(normal_length[objects >= 0], 1.0, atol=1e-5)


def test_explain_prints_the_plan(tmp_path):
    result = run("render", SPHERES, "-o", tmp_path / "a.png", "--width", 32, "--height", 32, "--explain")
    assert result.returncode == 0, result.stderr
    assert "kernel 'opaque'" in result.stdout


def test_info_lists_objects_faces_edges_lights_and_plan():
    result = run("info", SPHERES)
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert "objects 3" in text and text.count("760 faces") == 3 and "1482 edges" in text
    assert "point: intensity" in text and "ambient" in text
    assert "scan edges" in text and "kernel 'opaque'" in text


def test_python_api_one_liner():
    code = (
        "import scanline; f = scanline.render(scanline.load_scene('scenes/thesis/spheres.toml')); "
        "print(f.rgb.shape)"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "(900, 900, 3)"


def test_png_with_aovs_is_refused_before_rendering(tmp_path):
    out = tmp_path / "x.png"
    result = run("render", SPHERES, "-o", out, "--aov", "depth")
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and "--aov" in result.stderr
    assert not out.exists()


def test_render_into_a_reused_frame_equals_a_fresh_render():
    scene = scanline.load_scene(SPOTS)
    options = scanline.RenderOptions(width_px=64, height_px=48, aovs=("depth", "normal", "object", "face"))
    first = scanline.render(scene, options)
    other = scanline.render(scanline.load_scene(SPHERES), options)  # different content, same buffers
    again = scanline.render(scene, options, out=other)
    assert again.rgb is other.rgb
    np.testing.assert_array_equal(again.rgb, first.rgb)
    for name in options.aovs:
        np.testing.assert_array_equal(again.aovs[name], first.aovs[name])


# --- issue 16: exits, output folders, printed times, warnings ---------------------------------

CAMERA_ONLY = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nwidth = 24\nheight = 16\n"
NO_LIGHT = CAMERA_ONLY + '[[objects]]\nprimitive = "cube"\n'


def test_face_aov_of_a_scene_without_faces_is_minus_one(tmp_path):
    (tmp_path / "camera.toml").write_text(CAMERA_ONLY)
    result = run("render", tmp_path / "camera.toml", "-o", tmp_path / "a.exr", "--aov", "face,object")
    assert result.returncode == 0, result.stderr
    image, names = scanline.read_image(tmp_path / "a.exr")
    assert sorted(names[3:]) == ["face.id", "object.id"] and np.all(image[..., 3:] == -1)


@pytest.mark.parametrize("arguments", [["info", SPHERES], ["render", SPHERES, "-o", "{out}", "--explain"]])
def test_a_closed_stdout_pipe_exits_quietly_with_141(tmp_path, arguments):
    # as `scanline info SCENE | true`: the reader is gone before anything is written
    arguments = [str(a).replace("{out}", str(tmp_path / "a.png")) for a in arguments]
    child = subprocess.Popen(
        [sys.executable, "-m", "scanline", *arguments, "--width", "32", "--height", "32"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    child.stdout.close()
    with child.stderr:
        stderr = child.stderr.read().decode()
    assert child.wait(timeout=300) == 141, stderr  # 128 + SIGPIPE, as the shell reports `yes | true`
    assert stderr == ""


def test_a_missing_output_folder_is_refused_and_mkdir_creates_it(tmp_path):
    out = tmp_path / "no" / "dir" / "x.png"
    result = run("render", SPHERES, "-o", out, "--width", 16, "--height", 16)
    assert result.returncode == 2
    message = f"{out.parent}: --output: expected an existing folder (create it, or pass --mkdir)"
    assert result.stderr == f"scanline: error: {message}\n"
    assert not (tmp_path / "no").exists()
    result = run("render", SPHERES, "-o", out, "--width", 16, "--height", 16, "--mkdir")
    assert result.returncode == 0, result.stderr
    assert out.is_file()


def test_render_prints_its_own_time_and_the_start_up_apart(tmp_path):
    result = run("render", SPHERES, "-o", tmp_path / "a.png", "--width", 40, "--height", 40)
    assert result.returncode == 0, result.stderr
    line = result.stdout.strip()
    assert re.fullmatch(
        rf"{re.escape(str(tmp_path / 'a.png'))}: 40 x 40, render [\d.]+ ms, written in \d+ ms "
        r"\(start-up \d+ ms: imports and scene \d+ ms, kernels loaded in \d+ ms\)",
        line,
    ), line
    assert "compiling" not in result.stderr  # a warm cache says nothing


def test_an_empty_kernel_cache_is_detected(tmp_path):
    code = "from scanline.startup import kernel_cache_empty; print(kernel_cache_empty())"
    for cache, expected in ((None, "False"), (tmp_path, "True")):
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        env.update({"NUMBA_CACHE_DIR": str(cache)} if cache else {})
        result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True)
        assert result.stdout.strip() == expected, result.stderr


def test_the_compile_notice_is_printed_once_when_the_cache_is_empty(tmp_path, capsys, monkeypatch):
    from scanline import cli, startup

    monkeypatch.setattr(startup, "kernel_cache_empty", lambda: True)
    assert cli.main(["info", str(SPHERES)]) == 0
    err = capsys.readouterr().err
    assert err.count("scanline: compiling the renderer's kernels") == 1 and "about 40 s" in err


def test_a_scene_without_direct_light_warns_once(tmp_path):
    (tmp_path / "dark.toml").write_text(NO_LIGHT)
    for arguments in (["info", tmp_path / "dark.toml"], ["render", tmp_path / "dark.toml", "-o", tmp_path / "a.png"]):
        result = run(*arguments)
        assert result.returncode == 0, result.stderr
        assert result.stderr == "scanline: warning: no direct light: only ambient light reaches the objects\n"


def test_aov_help_lists_every_aov():
    result = run("render", "--help")
    assert "depth,normal,object,face,coverage" in result.stdout


def test_transparency_off_renders_transparent_materials_opaque(tmp_path):
    scene = ROOT / "scenes" / "technique" / "transparent-spheres.toml"
    on, off = run("info", scene), run("info", scene, "--transparency", "off")
    assert on.returncode == 0 and off.returncode == 0, on.stderr + off.stderr
    assert "kernel 'layers'" in on.stdout and "kernel 'opaque'" in off.stdout
    assert "transparency off" in off.stdout
    images = {}
    for mode in ("on", "off"):
        out = tmp_path / f"{mode}.exr"
        result = run("render", scene, "-o", out, "--width", 64, "--height", 48, "--transparency", mode, "--explain")
        assert result.returncode == 0, result.stderr
        images[mode] = scanline.read_image(out)[0]
    assert not np.array_equal(images["on"], images["off"])
    bad = run("info", scene, "--transparency", "maybe")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
