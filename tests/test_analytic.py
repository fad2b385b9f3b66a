"""Analytic scenes: the illumination model in closed form (CONVENTIONS.md).

Each scene has an answer that follows from the model by hand; every covered pixel must read
it to 1e-5 (the output is float32 linear RGB).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import scanline
from tests.conftest import assert_finite
from tests.scene_text import camera, light, polygon_object, scene_object, table

TOL = 1e-5
def parallel_camera(size: int) -> str:
    """A parallel camera looking down -z at the origin: V = +z everywhere, pixel -> world is affine."""
    return camera(
        eye=[0.0, 0.0, 5.0], look_at=[0.0, 0.0, 0.0], projection="parallel", view_height=2.5, width=size, height=size
    )


def quad_scene(lights: str, *, shading="phong", ka=0.0, kd=0.8, ks=0.0, n=10.0, size=41, specular="blinn"):
    """The 2 x 2 quad at z = 0 facing +z, seen by a parallel camera of ``size`` x ``size`` pixels."""
    text = (
        parallel_camera(size)
        + polygon_object(
            [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]], [[0, 1, 2, 3]],
            shading=shading, material={"ka": ka, "kd": kd, "ks": ks, "n": n},
        )
        + lights
        + table("[render]", specular=specular)
    )  # fmt: skip
    return scanline.parse_scene(text)


def world_xy(size: int, view_height: float = 2.5):
    """World x, y of every pixel centre of the parallel camera above."""
    centres = (np.arange(size) + 0.5) / size * view_height - view_height / 2
    return np.meshgrid(centres, -centres)  # x grows right, y grows up (rows go down)


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_lambertian_quad_at_60_degrees(shading):
    angle = math.radians(60.0)
    travel = [-math.sin(angle), 0.0, -math.cos(angle)]
    scene = quad_scene(
        light("directional", direction=travel, intensity=1.5), shading=shading
    )
    frame = scanline.render(scene, scanline.RenderOptions(aovs=("object",)))
    assert_finite(frame)
    inside = frame.aovs["object"] == 0
    assert inside.sum() > 0.5 * inside.size
    np.testing.assert_allclose(frame.rgb[inside], 1.5 * 0.8 * 0.5, atol=TOL)
    assert np.all(frame.rgb[~inside] == 0.0)


def test_point_light_linear_law_at_the_foot_point():
    d, k, intensity, kd = 2.0, 0.7, 3.0, 0.8
    scene = quad_scene(
        light("point", position=[0.0, 0.0, d], intensity=intensity, attenuation=[0.0, k, 0.0])
    )
    frame = scanline.render(scene)
    centre = frame.rgb[20, 20]  # odd size: pixel (20, 20) is centred on the origin
    np.testing.assert_allclose(centre, intensity * kd / (k * d), atol=TOL)
    # and everywhere else: att = 1/(k r), cos(beta) = d / r
    x, y = world_xy(41)
    r = np.sqrt(x * x + y * y + d * d)
    expected = intensity * kd * (d / r) / (k * r)
    inside = (np.abs(x) < 1.0) & (np.abs(y) < 1.0)
    np.testing.assert_allclose(frame.rgb[..., 0][inside], expected[inside], atol=TOL)


@pytest.mark.parametrize("exponent", [1.0, 8.0, 40.0])
def test_phong_spot_falloff(exponent):
    d = 1.5
    scene = quad_scene(
        light(
            "spot", position=[0.0, 0.0, d], direction=[0.0, 0.0, -1.0], intensity=2.0, attenuation=[1.0, 0.0, 0.0],
            exponent=exponent,
        )
    )
    frame = scanline.render(scene)
    x, y = world_xy(41)
    r = np.sqrt(x * x + y * y + d * d)
    cos_gamma = d / r  # also cos(beta): the quad's normal is the spot axis
    expected = 2.0 * 0.8 * cos_gamma**exponent * cos_gamma
    inside = (np.abs(x) < 1.0) & (np.abs(y) < 1.0)
    np.testing.assert_allclose(frame.rgb[..., 1][inside], expected[inside], atol=TOL)


def test_warn_cone_cuts_off_at_its_half_angle():
    d, cutoff = 1.5, 30.0
    scene = quad_scene(
        light("ambient", intensity=0.5)
        + light(
            "spot", position=[0.0, 0.0, d], direction=[0.0, 0.0, -1.0], intensity=1.0, attenuation=[1.0, 0.0, 0.0],
            cutoff=cutoff,
        ),
        ka=0.2,
    )
    frame = scanline.render(scene)
    x, y = world_xy(41)
    gamma = np.degrees(np.arctan2(np.sqrt(x * x + y * y), d))
    inside = (np.abs(x) < 1.0) & (np.abs(y) < 1.0)
    lit = inside & (gamma < cutoff - 0.5)
    dark = inside & (gamma > cutoff + 0.5)
    assert lit.sum() > 20 and dark.sum() > 20
    np.testing.assert_allclose(frame.rgb[..., 0][dark], 0.5 * 0.2, atol=TOL)
    expected = 0.5 * 0.2 + 0.8 * np.cos(np.radians(gamma))
    np.testing.assert_allclose(frame.rgb[..., 0][lit], expected[lit], atol=TOL)


def test_flaps_limit_the_spot_to_their_ranges():
    scene = quad_scene(
        light(
            "spot", position=[0.0, 0.0, 1.0], direction=[0.0, 0.0, -1.0], intensity=1.0, attenuation=[1.0, 0.0, 0.0],
            flaps={"x": [-0.5, 0.25], "y": [0.0, 2.0]},
        )
    )
    frame = scanline.render(scene)
    x, y = world_xy(41)
    inside = (np.abs(x) < 1.0) & (np.abs(y) < 1.0)
    in_flaps = (x >= -0.5) & (x <= 0.25) & (y >= 0.0)
    assert np.all(frame.rgb[..., 0][inside & ~in_flaps] == 0.0)
    assert np.all(frame.rgb[..., 0][inside & in_flaps] > 0.1)


@pytest.mark.parametrize("specular", ["blinn", "phong"])
@pytest.mark.parametrize("theta_deg", [20.0, 50.0])
def test_specular_models_at_a_known_angle(specular, theta_deg):
    theta = math.radians(theta_deg)
    travel = [-math.sin(theta), 0.0, -math.cos(theta)]
    n, ks, kd = 12.0, 0.6, 0.3
    scene = quad_scene(
        light("directional", direction=travel, intensity=1.0),
        kd=kd, ks=ks, n=n, specular=specular,
    )  # fmt: skip
    frame = scanline.render(scene)
    # V = N = +z: blinn's N.H = cos(theta / 2); phong's R.V = cos(theta)
    spec = math.cos(theta / 2) if specular == "blinn" else math.cos(theta)
    expected = kd * math.cos(theta) + ks * spec**n
    np.testing.assert_allclose(frame.rgb[20, 20], expected, atol=TOL)


def test_light_behind_the_surface_adds_nothing():
    scene = quad_scene(
        light("point", position=[0.0, 0.0, -1.0], intensity=5.0) + light("ambient", intensity=1.0),
        ka=0.25, ks=0.9,
    )  # fmt: skip
    frame = scanline.render(scene, scanline.RenderOptions(aovs=("object",)))
    np.testing.assert_allclose(frame.rgb[frame.aovs["object"] == 0], 0.25, atol=TOL)


def test_ambient_only_sphere_is_a_flat_disc():
    """The thesis' remark: a sphere lit only by ambient light looks like a flat disc."""
    text = (
        parallel_camera(33)
        + scene_object(primitive="sphere", shading="phong", scale=2.0, material={"ka": [0.3, 0.2, 0.1], "kd": 0.9, "ks": 0.9})
        + light("ambient", intensity=2.0)
    )
    frame = scanline.render(scanline.parse_scene(text), scanline.RenderOptions(aovs=("object",)))
    disc = frame.rgb[frame.aovs["object"] == 0]
    np.testing.assert_allclose(disc, np.broadcast_to([0.6, 0.4, 0.2], disc.shape), atol=TOL)
