"""The shadows suite's peer: two-pass OpenGL shadow maps on llvmpipe draw the shadows ours do.

The suite times :mod:`benchmarks.peers.llvmpipe_shadows` beside ``shadows = "map"``; the
comparison is only fair if it draws the same image. Tolerance model: an opaque square over an
open floor under a spot, read more than 3 pixels (5 map texels) from the shadow's outline, must
be dark exactly where the square hides the spot (the ambient term alone, to 1e-3) and lit to
1e-3 of our render elsewhere; on the cylinder-spots-shadows scene the PSNR against our map
render must exceed 45 dB (the outline pixels, where the two 2 x 2 filters and the depth biases
differ, and Phong over quads against triangles, are the difference).
"""

from __future__ import annotations

import numpy as np

import scanline
from benchmarks.peers import llvmpipe_shadows
from benchmarks.suites import psnr
from scanline.scene import parse_scene
from tests.test_peers import gl_available  # noqa: F401  (the fixture)

SQUARE_OVER_FLOOR = """
[camera]
eye = [0.0, 6.0, 0.001]
look_at = [0.0, 0.0, 0.0]
fov = 50.0
width = 96
height = 96

[render]
shadows = "map"

[[objects]]
name = "square"
primitive = "plane"
scale = [1.0, 1.0, 1.0]
translate = [0.0, 2.0, 0.0]
shading = "phong"
type = "open"
material = { ka = 0.0, kd = 0.0, ks = 0.0, n = 1.0 }

[[objects]]
name = "floor"
primitive = "plane"
scale = [6.0, 1.0, 6.0]
shading = "phong"
type = "open"
material = { ka = 0.5, kd = 0.8, ks = 0.0, n = 1.0 }

[[lights]]
type = "ambient"
intensity = 0.2

[[lights]]
type = "spot"
position = [0.0, 3.0, 0.0]
direction = [0.0, -1.0, 0.0]
intensity = 2.0
attenuation = [1.0, 0.0, 0.0]
exponent = 0.0
cutoff = 60.0
"""


def _peer(scene, resolution: int) -> np.ndarray:
    renderer = llvmpipe_shadows.ShadowMapRenderer(scene, resolution=resolution)
    try:
        return renderer.render()
    finally:
        renderer.release()


def test_a_square_hides_the_spot_from_the_floor_below_it(gl_available):  # noqa: F811
    scene = parse_scene(SQUARE_OVER_FLOOR)
    peer = _peer(scene, 512)
    ours = scanline.render(scene, scanline.RenderOptions(shadows="map", shadow_map_resolution=512)).rgb
    # the square (1 x 1 at height 2, the spot at 3) shades a 3 x 3 square of the floor, seen
    # from above around the square itself: there the floor reads its ambient term 0.2 * 0.5
    y, x = np.mgrid[0:96, 0:96]
    r = np.maximum(np.abs(x + 0.5 - 48), np.abs(y + 0.5 - 48))  # pixels from the centre
    half = 48 * 1.5 / (6.0 * np.tan(np.radians(25.0)))  # the shadow's half side in pixels
    shadow = (r < half - 3) & (r > 48 * 0.5 / (4.0 * np.tan(np.radians(25.0))) + 2)
    assert shadow.sum() > 50
    np.testing.assert_allclose(peer[shadow], 0.1, atol=1e-3)
    lit = r > half + 3
    assert np.abs(peer[lit] - ours[lit]).max() < 1e-3
    assert np.abs(peer[lit] - 0.1).min() > 0.5  # lit: the spot's term is there


def test_the_peer_draws_our_map_image_of_the_cylinder_scene(gl_available):  # noqa: F811
    from benchmarks.shadows import cylinder_path

    scene = scanline.load_scene(cylinder_path())
    options = dict(width_px=300, height_px=300, shading="phong")
    ours = scanline.render(scene, scanline.RenderOptions(**options, shadows="map", shadow_map_resolution=256)).rgb
    none = scanline.render(scene, scanline.RenderOptions(**options, shadows="none")).rgb
    renderer = llvmpipe_shadows.ShadowMapRenderer(scene, 300, 300, resolution=256)
    try:
        peer = renderer.render()
        assert renderer.info()["map_faces"] == 7  # a cube map for the wide spot, a frustum for the narrow one
    finally:
        renderer.release()
    assert psnr(peer, ours) > 45.0
    assert psnr(peer, none) < 35.0  # the shadows are there
