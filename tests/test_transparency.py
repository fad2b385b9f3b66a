"""Transparency (the layers kernel): analytic scenes whose blend is known in closed form.

CONVENTIONS.md: back to front, ``I_n = (1 - kt_n) R_n + kt_n I_(n-1)``, ``I_0`` the nearest
opaque layer or the background; Kay-Greenberg ``kt = (kt_max - kt_min)(1 - (1 - |Nz|)^p) +
kt_min``. The scenes use ambient light only (``R = Ia * ka``) or a parallel camera, so every
layer's own colour is known exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import scanline
from scanline.errors import InputError
from tests.conftest import assert_finite
from tests.scene_text import camera, light, polygon_object, scene_object, scene_text

SIZE = 32
PARALLEL = camera(
    eye=[0.0, 0.0, 4.0], look_at=[0.0, 0.0, 0.0], projection="parallel", view_height=3.0, width=SIZE, height=SIZE,
    background=[0.1, 0.2, 0.3],
)  # fmt: skip
AMBIENT = np.array([0.8, 0.6, 0.4])
BACKGROUND = np.array([0.1, 0.2, 0.3])


def quad(z: float, half: float = 1.0, **material) -> str:
    """An open, flat-shaded square at depth ``z`` facing the camera, lit by ambient light only."""
    corners = [[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]]
    return polygon_object(corners, [[0, 1, 2, 3]], type="open", shading="flat", material={"kd": 0.0, **material})


def render(body: str, **options) -> scanline.Frame:
    text = PARALLEL + body + light("ambient", intensity=AMBIENT.tolist())
    frame = scanline.render(scanline.parse_scene(text), scanline.RenderOptions(**options))
    assert_finite(frame)
    return frame


def centre(frame) -> np.ndarray:
    return frame.rgb[SIZE // 2, SIZE // 2].astype(np.float64)


def test_one_transparent_quad_over_an_opaque_one_is_the_blend_formula():
    kt = np.array([0.25, 0.5, 0.75])
    ka_front, ka_back = np.array([0.5, 0.2, 0.1]), np.array([1.0, 0.9, 0.3])
    frame = render(quad(-1.0, 1.4, ka=ka_back.tolist()) + quad(0.5, ka=ka_front.tolist(), kt=kt.tolist()))
    assert frame.plan.kernel == "layers"
    expected = (1 - kt) * (AMBIENT * ka_front) + kt * (AMBIENT * ka_back)
    np.testing.assert_allclose(centre(frame), expected, rtol=0, atol=1e-7)  # float32 output


def test_a_transparent_quad_over_the_background_blends_with_the_background():
    kt = 0.4
    frame = render(quad(0.0, ka=0.5, kt=kt))
    np.testing.assert_allclose(centre(frame), (1 - kt) * AMBIENT * 0.5 + kt * BACKGROUND, atol=1e-7)
    np.testing.assert_allclose(frame.rgb[0, 0], BACKGROUND.astype(np.float32))  # outside: background


@pytest.mark.parametrize("order", [(0, 1, 2), (2, 1, 0), (1, 2, 0), (2, 0, 1)])
def test_three_layers_composite_in_depth_order_whatever_their_order_in_the_file(order):
    layers = [(-0.5, 0.9, [1.0, 0.0, 0.0], 0.3), (0.0, 0.8, [0.0, 1.0, 0.0], 0.5), (0.5, 0.7, [0.0, 0.0, 1.0], 0.7)]
    body = quad(-1.0, 1.4, ka=[0.3, 0.3, 0.3])  # the opaque base
    for k in order:
        z, half, ka, kt = layers[k]
        body += quad(z, half, ka=ka, kt=kt)
    expected = AMBIENT * 0.3
    for _, _, ka, kt in layers:  # back (z = -0.5) to front (z = 0.5)
        expected = (1 - kt) * AMBIENT * np.array(ka) + kt * expected
    np.testing.assert_allclose(centre(render(body)), expected, atol=2e-7)


def test_layers_behind_the_nearest_opaque_surface_are_hidden():
    body = quad(-0.8, ka=[0.0, 1.0, 0.0], kt=0.5) + quad(-0.2, 1.2, ka=0.6) + quad(0.4, ka=[1.0, 0.0, 0.0], kt=0.5)
    expected = 0.5 * AMBIENT * np.array([1.0, 0.0, 0.0]) + 0.5 * AMBIENT * 0.6
    np.testing.assert_allclose(centre(render(body)), expected, atol=1e-7)


def test_kt_zero_and_transparency_off_render_as_opaque_pixel_for_pixel():
    body = quad(-1.0, 1.4, ka=[1.0, 0.9, 0.3]) + quad(0.5, ka=[0.5, 0.2, 0.1], kt=0.0)
    opaque = render(body)
    assert opaque.plan.kernel == "opaque"
    see_through = render(body.replace("kt = 0.0", "kt = 0.6"))
    off = render(body.replace("kt = 0.0", "kt = 0.6"), transparency="off")
    assert see_through.plan.kernel == "layers" and off.plan.kernel == "opaque"
    np.testing.assert_array_equal(off.rgb, opaque.rgb)
    assert not np.array_equal(see_through.rgb, opaque.rgb)


def test_a_transparent_object_outside_the_view_changes_nothing():
    body = quad(-1.0, 1.4, ka=0.7) + quad(0.0, ka=0.2)
    far = polygon_object([[30, 30, 0], [31, 30, 0], [31, 31, 0], [30, 31, 0]], [[0, 1, 2, 3]], type="open",
                         material={"kt": 0.5})  # fmt: skip
    with_it = render(body + far, aovs=("depth", "object"))
    without = render(body, aovs=("depth", "object"))
    np.testing.assert_array_equal(with_it.rgb, without.rgb)
    np.testing.assert_array_equal(with_it.aovs["depth"], without.aovs["depth"])


def test_the_aovs_are_the_nearest_surface_s():
    frame = render(quad(-1.0, 1.4, ka=0.7) + quad(0.5, ka=0.2, kt=0.5), aovs=("depth", "object", "normal"))
    assert frame.aovs["object"][SIZE // 2, SIZE // 2] == 1  # the transparent quad, in front
    assert frame.aovs["depth"][SIZE // 2, SIZE // 2] == pytest.approx(3.5)
    assert frame.aovs["object"][1, 1] == 0  # only the opaque one out there


def test_back_faces_of_a_transparent_closed_object_are_layers():
    # a cube seen straight on along z: the front face (z = +0.5) over the back face (z = -0.5)
    # over the background; with ambient light both faces read Ia * ka
    kt = 0.5
    body = scene_object(primitive="cube", shading="flat", material={"ka": 0.5, "kd": 0.0, "ks": 0.0, "kt": kt})
    frame = render(body)
    r = AMBIENT * 0.5
    expected = (1 - kt) * r + kt * ((1 - kt) * r + kt * BACKGROUND)
    np.testing.assert_allclose(centre(frame), expected, atol=1e-7)
    # the same cube opaque shows its front face only
    np.testing.assert_allclose(centre(render(body.replace(f"kt = {kt}", "kt = 0.0"))), r, atol=1e-7)


def _kay_greenberg(kt_min, kt_max, p, cos_view):
    return (kt_max - kt_min) * (1 - (1 - abs(cos_view)) ** p) + kt_min


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_kay_greenberg_gives_kt_max_facing_the_camera(shading):
    material = {"ka": 0.5, "kd": 0.0, "ks": 0.0, "transparency": "kay-greenberg", "kt_min": 0.1, "kt_max": 0.8,
                "kt_power": 3.0}  # fmt: skip
    body = polygon_object([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2, 3]], type="open",
                          shading=shading, material=material)  # fmt: skip
    kt = _kay_greenberg(0.1, 0.8, 3.0, 1.0)
    assert kt == pytest.approx(0.8)
    np.testing.assert_allclose(centre(render(body)), (1 - kt) * AMBIENT * 0.5 + kt * BACKGROUND, atol=1e-6)


@pytest.mark.parametrize("tilt_deg", [0.0, 40.0, 70.0, 85.0])
def test_kay_greenberg_follows_the_slant_and_tends_to_kt_min_at_the_silhouette(tilt_deg):
    material = {"ka": 0.5, "kd": 0.0, "ks": 0.0, "transparency": "kay-greenberg", "kt_min": [0.05, 0.1, 0.2],
                "kt_max": 0.9, "kt_power": 2.0}  # fmt: skip
    body = polygon_object([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2, 3]], type="open",
                          shading="flat", material=material, rotate={"y": tilt_deg})  # fmt: skip
    kt = _kay_greenberg(np.array([0.05, 0.1, 0.2]), 0.9, 2.0, math.cos(math.radians(tilt_deg)))
    np.testing.assert_allclose(centre(render(body)), (1 - kt) * AMBIENT * 0.5 + kt * BACKGROUND, atol=1e-6)
    if tilt_deg == 85.0:
        assert np.all(np.abs(kt - [0.05, 0.1, 0.2]) < 0.17)  # near edge-on: close to kt_min


def test_a_pixel_with_256_layers_renders_the_blend_of_all_of_them():
    depth = 256
    kt = 0.97
    body = "".join(quad(-1.0 + 2.0 * k / depth, ka=0.5, kt=kt) for k in range(depth))
    frame = render(body, threads=2, band_height=5)
    r = AMBIENT * 0.5
    expected = BACKGROUND * kt**depth + r * (1 - kt**depth)  # the geometric sum of equal layers
    np.testing.assert_allclose(centre(frame), expected, rtol=1e-5)


def test_coplanar_transparent_faces_blend_in_a_fixed_order_at_any_thread_count_and_band():
    body = quad(0.0, ka=[1.0, 0.0, 0.0], kt=0.3) + quad(0.0, ka=[0.0, 0.0, 1.0], kt=0.6)
    frames = [render(body, threads=t, band_height=b) for t, b in ((1, 3), (2, 5), (2, 64))]
    for frame in frames[1:]:
        np.testing.assert_array_equal(frame.rgb, frames[0].rgb)
    # ties go to the lower face index: object 0 counts as nearer
    expected = 0.7 * AMBIENT * [1, 0, 0] + 0.3 * (0.4 * AMBIENT * [0, 0, 1] + 0.6 * BACKGROUND)
    np.testing.assert_allclose(centre(frames[0]), expected, atol=1e-7)


@pytest.mark.parametrize(
    "material, key",
    [
        ({"transparency": "kay-greenberg", "kt_min": 0.8, "kt_max": 0.2}, "kt_min"),
        ({"transparency": "kay-greenberg", "kt_max": 0.5, "kt_power": 0.0}, "kt_power"),
        ({"transparency": "kay-greenberg", "kt_max": 0.5, "kt_power": -1.0}, "kt_power"),
        ({"kt": 1.5}, "kt"),
        ({"kt": [0.5, -0.1, 0.2]}, "kt[1]"),
        ({"transparency": "linear", "kt_min": 0.1}, "kt_min"),
        ({"transparency": "frosted"}, "transparency"),
    ],
)
def test_inconsistent_transparency_is_one_input_error_naming_the_key(material, key):
    text = scene_text(scene_object(primitive="cube", material=material))
    with pytest.raises(InputError) as caught:
        scanline.parse_scene(text)
    assert f"objects[0].material.{key}" in str(caught.value)
    assert "\n" not in str(caught.value)
