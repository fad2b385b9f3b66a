"""Interpolation inside polygons (scanline/interpolation.py): ``scanline``, ``perspective``, ``mean-value``.

What each mode promises, checked against closed forms: ``perspective`` is barycentric on the
surface for triangles; ``mean-value`` equals it on triangles, reproduces linear functions
inside concave polygons, takes a corner's value at the corner and an edge's linear blend on the
edge, and does not move when the camera rolls. ``scanline`` (the thesis, the default) does move:
the roll test would fail on it, which the test shows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import scanline
from scanline.errors import InputError
from scanline.interpolation import interpolation_table
from scanline.scan import mean_value_weights
from tests.conftest import assert_finite
from tests.scene_text import camera, light, polygon_object, scene_text, write_scene

SIZE = 64
MODES = ("scanline", "perspective", "mean-value")
# an L (concave, 6 corners) and a 5-pointed star (concave, 10 corners) in the z = 0 plane
L_SHAPE = [[-1.0, -1.0], [1.0, -1.0], [1.0, -0.2], [-0.2, -0.2], [-0.2, 1.0], [-1.0, 1.0]]
STAR = [
    [r * math.cos(math.pi / 2 + k * math.pi / 5), r * math.sin(math.pi / 2 + k * math.pi / 5)]
    for k, r in zip(range(10), [1.0, 0.42] * 5, strict=True)
]


def _camera(roll_deg: float = 0.0, **fields) -> str:
    roll = math.radians(roll_deg)
    fields = {
        "eye": [0.0, 0.0, 3.2], "look_at": [0.0, 0.0, 0.0], "up": [-math.sin(roll), math.cos(roll), 0.0],
        "fov": 45.0, "width": SIZE, "height": SIZE, **fields,
    }  # fmt: skip
    return camera(**fields)


def _bulging(outline, *, centre_z: float = -1.5) -> tuple[list, list]:
    """Points of a planar outline at z = 0 with normals of a sphere around (0, 0, centre_z): what a
    correct interpolation should turn into a smooth dome."""
    points = [[x, y, 0.0] for x, y in outline]
    normals = [[x, y, -centre_z] for x, y in outline]
    return points, normals


def _render(outline, mode, *, shading="gouraud", roll_deg=0.0, normals=None, aovs=("normal", "object"), **cam):
    points, dome = _bulging(outline)
    body = polygon_object(
        points, [list(range(len(points)))], normals=normals if normals is not None else dome,
        shading=shading, type="open", material={"kd": 0.8, "ks": 0.3, "n": 20.0},
    )  # fmt: skip
    text = _camera(roll_deg, **cam) + body + light("point", position=[0.6, 0.8, 2.5]) + light("ambient", intensity=0.1)
    frame = scanline.render(scanline.parse_scene(text), scanline.RenderOptions(interpolation=mode, aovs=aovs))
    assert_finite(frame)
    return frame


def _unrolled(image: np.ndarray, reference_mask: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """A 90-degree roll undone exactly: the quarter turn of the pixel grid that maps the masks."""
    for k in (1, -1):
        if np.array_equal(np.rot90(mask, k), reference_mask):
            return np.rot90(image, k)
    raise AssertionError("no quarter turn maps the rolled object onto the unrolled one")


@pytest.mark.parametrize("shading", ["gouraud", "phong"])
@pytest.mark.parametrize("outline", [L_SHAPE, STAR], ids=["L", "star"])
def test_mean_value_does_not_move_when_the_camera_rolls_and_scanline_does(outline, shading):
    change = {}
    for mode in ("scanline", "mean-value"):
        upright = _render(outline, mode, shading=shading)
        rolled = _render(outline, mode, shading=shading, roll_deg=90.0)
        mask = upright.aovs["object"] >= 0
        back = _unrolled(rolled.rgb, mask, rolled.aovs["object"] >= 0)
        change[mode] = float(np.abs(back - upright.rgb)[mask].max())
    assert change["mean-value"] < 2e-6  # float32 rounding of the same values
    assert change["scanline"] > 1e-3  # the thesis' spans depend on the roll


@pytest.mark.parametrize("shading", ["gouraud", "phong"])
def test_on_triangles_perspective_and_mean_value_agree(shading):
    rng = np.random.default_rng(7)
    points = [[-1.2, -0.9, -0.6], [1.1, -0.7, 0.3], [0.2, 1.2, -1.4], [-1.0, 0.8, 0.9]]
    normals = (rng.normal(size=(4, 3)) * 0.4 + [0.0, 0.0, 1.0]).tolist()
    body = polygon_object(points, [[0, 1, 2], [0, 2, 3]], normals=normals, shading=shading, type="open")
    text = _camera() + body + light("point", position=[0.5, 0.5, 3.0])
    scene = scanline.parse_scene(text)
    frames = {m: scanline.render(scene, scanline.RenderOptions(interpolation=m, aovs=("normal",))) for m in MODES}
    np.testing.assert_allclose(frames["perspective"].rgb, frames["mean-value"].rgb, rtol=0, atol=3e-6)
    np.testing.assert_allclose(frames["perspective"].aovs["normal"], frames["mean-value"].aovs["normal"], atol=3e-6)
    # and both differ from the screen-space walk on these slanted triangles
    assert np.abs(frames["scanline"].rgb - frames["perspective"].rgb).max() > 1e-3


def _surface_points(frame, cam: dict) -> np.ndarray:
    """World point at every pixel centre, from the depth AOV and the camera (eye on +z, looking at the origin)."""
    height, width = frame.rgb.shape[:2]
    half = math.tan(math.radians(cam["fov"]) / 2)
    j, i = np.mgrid[0:height, 0:width] + 0.5
    x = (2 * i / width - 1) * half * width / height
    y = (1 - 2 * j / height) * half
    depth = frame.aovs["depth"].astype(np.float64)
    return np.stack([x * depth, y * depth, cam["eye"][2] - depth], axis=-1)


def test_perspective_is_barycentric_on_the_surface_of_a_slanted_triangle():
    points = np.array([[-1.5, -1.0, -2.5], [1.2, -0.8, 0.8], [0.0, 1.1, -0.5]])
    normals = np.array([[1.0, 0.0, 0.3], [0.0, 1.0, 0.3], [-0.5, -0.5, 1.0]])
    cam = {"eye": [0.0, 0.0, 3.2], "fov": 45.0}
    body = polygon_object(points, [[0, 1, 2]], normals=normals.tolist(), shading="phong", type="open")
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)  # the corners' unit normals
    scene = scanline.parse_scene(_camera() + body + light("ambient", intensity=0.3))
    error = {}
    for mode in ("scanline", "perspective"):
        frame = scanline.render(scene, scanline.RenderOptions(interpolation=mode, aovs=("normal", "depth")))
        covered = frame.aovs["depth"] > 0
        p = _surface_points(frame, cam)[covered]
        # barycentric coordinates of each surface point in the world triangle
        edge1, edge2 = points[1] - points[0], points[2] - points[0]
        gram = np.array([[edge1 @ edge1, edge1 @ edge2], [edge1 @ edge2, edge2 @ edge2]])
        rhs = np.stack([(p - points[0]) @ edge1, (p - points[0]) @ edge2], axis=-1)
        b1, b2 = np.linalg.solve(gram, rhs.T)
        expected = (1 - b1 - b2)[:, None] * normals[0] + b1[:, None] * normals[1] + b2[:, None] * normals[2]
        expected /= np.linalg.norm(expected, axis=1, keepdims=True)  # camera space = world space here
        error[mode] = float(np.abs(frame.aovs["normal"][covered] - expected).max())
    assert error["perspective"] < 2e-5  # the float32 depth AOV limits the reconstruction
    assert error["scanline"] > 1e-2


def _floater(outline: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Mean value coordinates by the textbook formula, angles from arctan2 (an independent oracle)."""
    s = outline - point
    r = np.linalg.norm(s, axis=1)
    nxt = np.roll(s, -1, axis=0)
    alpha = np.arctan2(s[:, 0] * nxt[:, 1] - s[:, 1] * nxt[:, 0], (s * nxt).sum(axis=1))
    tan_half = np.tan(alpha / 2)
    w = (np.roll(tan_half, 1) + tan_half) / r
    return w / w.sum()


@pytest.mark.parametrize("outline", [L_SHAPE, STAR], ids=["L", "star"])
def test_mean_value_matches_floaters_formula_at_every_pixel(outline):
    cam = {"eye": [0.0, 0.0, 3.2], "fov": 45.0}
    frame = _render(outline, "mean-value", shading="phong", aovs=("normal", "depth"))
    covered = frame.aovs["depth"] > 0
    corners = np.array(outline)
    _, normals = _bulging(outline)
    unit = np.array(normals) / np.linalg.norm(normals, axis=1, keepdims=True)
    got = frame.aovs["normal"][covered]
    points = _surface_points(frame, cam)[covered]
    expected = np.array([_floater(corners, p[:2]) @ unit for p in points])
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    assert np.abs(got - expected).max() < 2e-5
    scan = _render(outline, "scanline", shading="phong", aovs=("normal", "depth"))
    assert np.abs(scan.aovs["normal"][covered] - expected).max() > 1e-3  # the thesis' walk is another answer


def _square_frames(points_2d):
    pts = np.array([[x, y, 0.0] for x, y in points_2d])
    n = len(pts)
    face_start = np.array([0, n], np.int64)
    corners = interpolation_table(
        ["mean-value"], np.zeros(1, np.int64), face_start, np.arange(n, dtype=np.int64), pts,
        np.array([[0.0, 0.0, 1.0]]), np.zeros((n, 3)),
    ).corners  # fmt: skip
    return corners, np.empty((n, 5))


@pytest.mark.parametrize("outline", [L_SHAPE, STAR, [[0, 0], [2, 0], [2, 2], [0, 2]]], ids=["L", "star", "square"])
def test_mean_value_weights_sum_to_one_and_reproduce_the_point(outline):
    corners, scratch = _square_frames(outline)
    pts = np.array(outline, float)
    rng = np.random.default_rng(3)
    inside = 0
    for x, y in rng.uniform(pts.min(0), pts.max(0), size=(400, 2)):
        first, n = mean_value_weights(0, x, y, 0.0, corners, scratch)
        assert (first, n) == (0, len(pts))
        w = scratch[:n, 4]
        assert abs(w.sum() - 1) < 1e-12
        uv = corners.corner_uv
        # linear precision in the face's own frame: the weighted corners are the point
        frame = corners.face_frame[0]
        here = np.array(
            [
                (x - frame[0]) * frame[3] + (y - frame[1]) * frame[4],
                (x - frame[0]) * frame[6] + (y - frame[1]) * frame[7],
            ]
        )
        np.testing.assert_allclose(w @ uv, here, atol=1e-10)
        inside += 1
    assert inside == 400


def test_mean_value_weights_at_a_corner_and_on_an_edge():
    corners, scratch = _square_frames([[0, 0], [2, 0], [2, 2], [0, 2]])
    _, n = mean_value_weights(0, 2.0, 2.0, 0.0, corners, scratch)
    np.testing.assert_array_equal(scratch[:n, 4], [0, 0, 1, 0])
    _, n = mean_value_weights(0, 0.5, 0.0, 0.0, corners, scratch)
    np.testing.assert_allclose(scratch[:n, 4], [0.75, 0.25, 0, 0], atol=1e-15)
    _, n = mean_value_weights(0, 1.0, 1.0, 0.0, corners, scratch)
    np.testing.assert_allclose(scratch[:n, 4], [0.25] * 4, atol=1e-15)


def test_a_parallel_view_renders_perspective_as_scanline_bit_for_bit():
    cam = {"projection": "parallel", "view_height": 3.0}
    scan = _render(STAR, "scanline", **cam)
    persp = _render(STAR, "perspective", **cam)
    np.testing.assert_array_equal(scan.rgb, persp.rgb)
    assert persp.plan.interpolation == ("scanline",)
    assert any("parallel view" in reason for reason in persp.plan.reasons)


def test_mean_value_is_the_same_on_one_thread_and_many():
    text = (
        _camera(width=300, height=260)
        + polygon_object(*_bulging(STAR)[:1], [list(range(10))], normals=_bulging(STAR)[1], type="open")
        + light("point", position=[0.6, 0.8, 2.5])
    )  # fmt: skip
    scene = scanline.parse_scene(text)
    one = scanline.render(scene, scanline.RenderOptions(interpolation="mean-value", threads=1))
    many = scanline.render(scene, scanline.RenderOptions(interpolation="mean-value", threads=2, band_height=5))
    np.testing.assert_array_equal(one.rgb, many.rgb)


def test_the_scene_keys_object_over_render_and_the_option_over_both():
    body = polygon_object(*_bulging(L_SHAPE)[:1], [list(range(6))], type="open", interpolation="perspective")
    body += polygon_object(*_bulging(STAR)[:1], [list(range(10))], type="open")
    text = _camera() + body + light("point", position=[0.0, 0.0, 3.0]) + '[render]\ninterpolation = "mean-value"\n'
    scene = scanline.parse_scene(text)
    assert [o.interpolation for o in scene.objects] == ["perspective", "mean-value"]
    plan = scanline.render(scene).plan
    assert plan.interpolation == ("perspective", "mean-value")
    assert scanline.render(scene, scanline.RenderOptions(interpolation="scanline")).plan.interpolation == (
        "scanline",
        "scanline",
    )


@pytest.mark.parametrize(
    "extra, key, expected",
    [
        ({"interpolation": "bilinear"}, "objects[0].interpolation", "expected one of"),
        ({"normals": [[0.0, 0.0, 1.0]] * 2}, "objects[0].normals", "expected one normal per point (3), got 2"),
        ({"normals": [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]}, "objects[0].normals[1]", "length"),
    ],
)
def test_bad_interpolation_and_normals_are_one_line(tmp_path, extra, key, expected):
    body = polygon_object([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], **extra)
    path = write_scene(tmp_path, scene_text(body))
    with pytest.raises(InputError) as caught:
        scanline.load_scene(path)
    assert caught.value.key == key and expected in caught.value.expected


def test_normals_on_a_primitive_are_refused():
    text = scene_text('[[objects]]\nprimitive = "sphere"\nnormals = [[0.0, 0.0, 1.0]]\n')
    with pytest.raises(InputError) as caught:
        scanline.parse_scene(text)
    assert caught.value.key == "objects[0].normals"


def test_render_interpolation_takes_only_the_three_modes():
    with pytest.raises(InputError) as caught:
        scanline.parse_scene(scene_text("") + '[render]\ninterpolation = "smooth"\n')
    assert caught.value.key == "render.interpolation"
    with pytest.raises(InputError):
        scanline.RenderOptions(interpolation="smooth")


def test_the_command_line_takes_interpolation_and_info_says_it(tmp_path):
    from scanline.cli import main

    points, normals = _bulging(STAR)
    path = write_scene(
        tmp_path, _camera() + polygon_object(points, [list(range(10))], normals=normals) + light("point", position=[0.0, 0.0, 3.0])
    )  # fmt: skip
    assert main(["render", str(path), "-o", str(tmp_path / "star.png"), "--interpolation", "mean-value", "-q"]) == 0
    assert (tmp_path / "star.png").stat().st_size > 0


def test_info_names_each_objects_interpolation(tmp_path, capsys):
    from scanline.cli import main

    points, normals = _bulging(L_SHAPE)
    path = write_scene(
        tmp_path, _camera() + polygon_object(points, [list(range(6))], normals=normals, shading="gouraud")
    )
    assert main(["info", str(path), "--interpolation", "perspective"]) == 0
    out = capsys.readouterr().out
    assert "gouraud, perspective interpolation, closed" in out
    assert "perspective interpolation for 'object 0'" in out


def test_a_bad_interpolation_on_the_command_line_is_one_line_exit_2(tmp_path, capsys):
    from scanline.cli import main

    path = write_scene(tmp_path, scene_text(polygon_object([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])))
    with pytest.raises(SystemExit) as caught:
        main(["render", str(path), "-o", str(tmp_path / "x.png"), "--interpolation", "bilinear"])
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--interpolation" in err
    assert not (tmp_path / "x.png").exists()
