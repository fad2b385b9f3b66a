"""The Mitsuba plugins reproduce CONVENTIONS' model exactly: analytic scenes against an oracle.

Facts from the issue checked here: Python plugins run in ``llvm_ad_rgb``; the BSDF with
``kd cos + ks spec^n`` and the custom light reproduce the model to float32 precision; the
built-in directional light is exact; the camera conventions (vertical fov, top-left raster,
pixel centres, parallel view height) hold; one centred sample per pixel is deterministic; the
per-scene numbers are opaque (a second scene reuses the compiled kernels).
"""

from __future__ import annotations

import numpy as np
import pytest
from oracle_model import render_sphere

from scanline.scene import parse_scene

LIGHTS = """
[[lights]]
type = "ambient"
intensity = [0.3, 0.25, 0.2]

[[lights]]
type = "point"
position = [2.5, 2.0, 3.5]
intensity = [4.0, 3.5, 3.0]
attenuation = [0.1, 0.9, 0.05]

[[lights]]
type = "spot"
position = [-2.0, 0.5, 3.0]
direction = [0.6, -0.1, -1.0]
intensity = 3.0
exponent = 6.0
cutoff = 14.0
attenuation = [0.0, 1.0, 0.0]
flaps = { y = [-0.6, 10.0] }

[[lights]]
type = "directional"
direction = [0.3, -1.0, -0.4]
intensity = [0.5, 0.6, 0.9]
"""


def sphere_scene(*, projection: str, specular: str) -> str:
    camera = (
        "eye = [0.4, 0.3, 3.0]\nlook_at = [0.1, 0.0, 0.0]\nfov = 38.0\n"
        if projection == "perspective"
        else 'eye = [0.4, 0.3, 3.0]\nlook_at = [0.1, 0.0, 0.0]\nprojection = "parallel"\nview_height = 1.9\n'
    )
    return f"""
[camera]
{camera}width = 72
height = 54
background = [0.05, 0.1, 0.2]

[[objects]]
primitive = "sphere"
scale = 1.6
rotate = {{ y = 30.0 }}
translate = [0.15, -0.05, 0.0]
material = {{ ka = [0.3, 0.2, 0.1], kd = [0.6, 0.4, 0.3], ks = [0.5, 0.6, 0.7], n = 17.0 }}

[render]
specular = "{specular}"
{LIGHTS}
"""


@pytest.mark.parametrize("projection", ["perspective", "parallel"])
@pytest.mark.parametrize("specular", ["blinn", "phong"])
def test_analytic_sphere_matches_the_oracle(mitsuba, projection, specular):
    from crosscheck import to_mitsuba as tm

    scene = parse_scene(sphere_scene(projection=projection, specular=specular))
    expected, sure = render_sphere(scene)
    got = tm.render(tm.mitsuba_scene(scene, reference="true-surface"))
    assert got.shape == expected.shape
    err = np.abs(got - expected)[sure]
    # float32 ray tracing against a float64 oracle: 1e-5 of the brightest value
    # (measured: 2.4e-6 absolute on a maximum of 1.5)
    assert err.max() <= 1e-5 * expected.max(), err.max()
    # every light kind actually contributed somewhere (the scene is not trivially dark)
    assert (expected[sure] > 0.5).any()


def test_background_and_coverage_follow_the_raster_convention(mitsuba):
    """Raster origin top-left: a sphere moved up and right appears up and right."""
    from crosscheck import to_mitsuba as tm

    text = sphere_scene(projection="perspective", specular="blinn").replace(
        "translate = [0.15, -0.05, 0.0]", "translate = [0.6, 0.4, 0.0]"
    )
    scene = parse_scene(text)
    got = tm.render(tm.mitsuba_scene(scene, reference="true-surface"))
    covered = np.any(got != scene.camera.background_linear.astype(np.float32), axis=-1)
    rows, cols = np.nonzero(covered)
    assert rows.mean() < got.shape[0] / 2 and cols.mean() > got.shape[1] / 2
    expected, _ = render_sphere(scene)
    expected_covered = np.any(expected != scene.camera.background_linear, axis=-1)
    # coverage agrees except on a few silhouette pixels
    assert np.mean(covered != expected_covered) < 0.01


def test_lambertian_quad_at_sixty_degrees(mitsuba):
    """A quad lit at 60 degrees by a directional light reads kd cos 60 (+ ambient) exactly."""
    from crosscheck import to_mitsuba as tm

    scene = parse_scene(
        """
[camera]
eye = [0.0, 3.0, 0.0]
look_at = [0.0, 0.0, 0.0]
up = [0.0, 0.0, -1.0]
projection = "parallel"
view_height = 0.5
width = 8
height = 8

[[objects]]
primitive = "plane"
material = { ka = 0.2, kd = 0.8, ks = 0.0 }

[[lights]]
type = "ambient"
intensity = 0.5

[[lights]]
type = "directional"
direction = [0.8660254037844386, -0.5, 0.0]
intensity = 1.0
"""
    )
    for reference in ("same-mesh", "true-surface"):
        got = tm.render(tm.mitsuba_scene(scene, reference=reference, shading="flat"))
        np.testing.assert_allclose(got, 0.2 * 0.5 + 0.8 * 0.5, rtol=1e-6)


def test_one_centred_sample_is_deterministic(mitsuba):
    from crosscheck import to_mitsuba as tm

    scene = parse_scene(sphere_scene(projection="perspective", specular="blinn"))
    mi_scene = tm.mitsuba_scene(scene, reference="same-mesh", shading="phong")
    a, b = tm.render(mi_scene, seed=0), tm.render(mi_scene, seed=7)
    assert np.array_equal(a, b)


def test_per_scene_numbers_are_opaque_kernels_are_reused(mitsuba):
    """A scene differing only in numbers (material, light) runs the already-compiled kernels."""
    import drjit as dr

    from crosscheck import to_mitsuba as tm

    text = sphere_scene(projection="perspective", specular="blinn")
    # numbers never seen before, so that a kernel with them baked in could not be cached
    r = np.random.default_rng().uniform(0.1, 0.9, size=4)
    other = (
        text.replace("kd = [0.6, 0.4, 0.3]", f"kd = [{r[0]}, {r[1]}, 0.2]")
        .replace("position = [2.5, 2.0, 3.5]", f"position = [1.0, {2.0 + r[2]}, 2.0]")
        .replace("exponent = 6.0", f"exponent = {5.0 + r[3]}")
    )
    first = tm.render(tm.mitsuba_scene(parse_scene(text), reference="true-surface"))
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()  # clear
        second = tm.render(tm.mitsuba_scene(parse_scene(other), reference="true-surface"))
        history = [k for k in dr.kernel_history() if k.get("type") == dr.KernelType.JIT]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert not np.array_equal(first, second)  # the numbers did change the image
    assert history, "expected the render to launch kernels"
    # in-memory cache hits: the very kernels of the first render, not new ones from disk
    compiled = [k for k in history if not k.get("cache_hit")]
    assert not compiled, f"{len(compiled)} kernels were compiled anew for new numbers"
