"""The scan kernel against the independent per-pixel oracle (tests/oracle.py).

Depth, coverage and colour must agree on small scenes chosen for what can go wrong in a
scanline Z-buffer: concave polygons, interpenetrating objects, polygons clipped by the near
plane, parallel projection, and each shading technique.
"""

from __future__ import annotations

import numpy as np
import pytest

import scanline
from scanline.prepare import prepare_scene
from tests.conftest import assert_finite
from tests.oracle import render_oracle
from tests.scene_text import light, polygon_object, scene_object, scene_text

LIGHTS = (
    light("ambient", intensity=0.3)
    + light("point", position=[1.7, 2.3, 3.1], intensity=4.0)
    + light("directional", direction=[0.3, -0.2, -1.0], intensity=0.5)
)

SCENES = {
    # a concave "L" and a concave star, side by side, each one face
    "concave": polygon_object(
        [[-1.3, -0.8, 0.0], [-0.2, -0.8, 0.0], [-0.2, -0.4, 0.0], [-0.8, -0.4, 0.0], [-0.8, 0.9, 0.0], [-1.3, 0.9, 0.0]],
        [[0, 1, 2, 3, 4, 5]],
        shading="flat",
        material={"kd": [0.8, 0.2, 0.1], "ks": 0.4, "n": 12.0},
    )
    + polygon_object(
        [[0.71, 0.93, 0.1], [0.86, 0.31, 0.1], [1.43, 0.21, 0.1], [0.95, -0.12, 0.1], [1.12, -0.83, 0.1],
         [0.71, -0.37, 0.1], [0.29, -0.83, 0.1], [0.46, -0.12, 0.1], [-0.02, 0.21, 0.1], [0.55, 0.31, 0.1]],
        [[0, 9, 8, 7, 6, 5, 4, 3, 2, 1]],
        type="open",
        shading="phong",
        material={"kd": [0.2, 0.7, 0.3], "ks": 0.5, "n": 20.0},
    ),  # fmt: skip
    # two cubes pushed into each other and rotated: the intersection line is per pixel
    "interpenetrating": scene_object(
        primitive="cube", rotate=[25.0, 35.0, 0.0], translate=[-0.25, 0.0, 0.0], shading="flat",
        material={"kd": [0.9, 0.3, 0.2]},
    )
    + scene_object(
        primitive="cube", scale=[0.8, 1.3, 0.8], rotate={"y": -20.0, "x": 10.0}, translate=[0.3, 0.05, 0.1],
        shading="flat", material={"kd": [0.2, 0.4, 0.9], "ks": 0.3, "n": 8.0},
    ),  # fmt: skip
    "gouraud-sphere": scene_object(
        primitive="sphere", slices=11, stacks=7, scale=2.1, rotate=[13.0, 7.0, 0.0], shading="gouraud",
        material={"kd": [0.7, 0.5, 0.2], "ks": 0.6, "n": 15.0},
    ),  # fmt: skip
    "phong-cylinder": scene_object(
        primitive="cylinder", sides=9, scale=[1.5, 2.0, 1.5], rotate=[31.0, 17.0, 0.0], shading="phong",
        crease_angle=60.0, material={"kd": [0.3, 0.5, 0.8], "ks": 0.7, "n": 25.0},
    ),  # fmt: skip
}

PARALLEL = 'eye = [0.4, 0.7, 4.0]\nlook_at = [0.0, 0.0, 0.0]\nprojection = "parallel"\nview_height = 3.1'
# the eye just above a floor that runs far behind it: faces cross the near plane
NEAR_CLIP = 'eye = [0.05, 0.31, 0.0]\nlook_at = [0.3, 0.0, -3.0]\nfov = 60.0\nnear = 0.01'
FLOOR = scene_object(
    primitive="plane", divisions=3, scale=[6.3, 1.0, 6.1], translate=[0.07, 0.0, -0.4], type="open",
    shading="flat", material={"kd": [0.6, 0.6, 0.5]},
) + scene_object(
    primitive="cube", scale=0.6, rotate=[0.0, 30.0, 0.0], translate=[0.4, 0.3, -2.2], shading="phong",
    material={"kd": [0.8, 0.3, 0.3], "ks": 0.4, "n": 10.0},
)  # fmt: skip

CASES = [
    *[(name, body, "") for name, body in SCENES.items()],
    ("parallel-cubes", SCENES["interpenetrating"], PARALLEL),
    ("parallel-sphere", SCENES["gouraud-sphere"].replace("gouraud", "phong"), PARALLEL),
    ("near-clipped", FLOOR, NEAR_CLIP),
]


@pytest.mark.parametrize(("name", "body", "camera"), CASES, ids=[c[0] for c in CASES])
def test_kernel_matches_oracle(name, body, camera):
    scene = scanline.parse_scene(scene_text(body + LIGHTS, camera=camera))
    frame = scanline.render(scene, scanline.RenderOptions(aovs=("depth", "object", "face")))
    assert_finite(frame)
    expected_rgb, expected_depth, expected_face, defined = render_oracle(scene)

    prepared = prepare_scene(scene)
    ours = np.full(frame.aovs["face"].shape, -1, np.int64)
    covered = frame.aovs["object"] >= 0
    # the oracle names prepared (global) faces: map ours (object, local face) to them
    first_face = np.searchsorted(prepared.face_object, np.arange(len(scene.objects)))
    ours[covered] = first_face[frame.aovs["object"][covered]] + frame.aovs["face"][covered]

    # the same pixels are covered, by the same face
    assert covered.sum() > 0.1 * covered.size, "scene too empty to test anything"
    mismatch = ours != expected_face
    assert mismatch.sum() == 0, f"{mismatch.sum()} pixels see another face, first at {np.argwhere(mismatch)[:3]}"
    # depth: exact plane intersection vs screen-space interpolation of 1/depth
    np.testing.assert_allclose(frame.aovs["depth"], expected_depth, rtol=1e-6, atol=1e-9)
    # colour wherever the oracle defines it
    check = defined
    assert check.sum() > 0.5 * covered.sum()
    np.testing.assert_allclose(frame.rgb[check], expected_rgb[check], rtol=2e-6, atol=2e-6)
