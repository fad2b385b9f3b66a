"""The documented commands of the README work, from a subprocess as a user runs them."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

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
