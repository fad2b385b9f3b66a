"""The plain scene data: NumPy only, and the light-packing facts written once on it."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from scanline.scene import parse_scene
from scanline.scene.model import NO_CUTOFF, Camera, Light, Scene
from tests.scene_text import camera, light

SCENE = (
    camera(eye=[0, 1, 6], look_at=[0, 0, 0], width=8, height=8)
    + light("ambient", intensity=[0.1, 0.2, 0.3])
    + light("spot", position=[0, 5, 0], direction=[0, -1, 0], cutoff=30)
    + light("spot", position=[0, 5, 0], direction=[0, -1, 0])
    + light("ambient", intensity=0.7)
)


@pytest.mark.parametrize(
    "statement",
    [
        "import scanline.scene.model",
        "from scanline.scene import Camera, Light, Material, Scene, SceneObject, MAX_PIXELS, SHADING_TECHNIQUES",
        "import scanline.pipeline",
    ],
)
def test_the_data_the_stages_import_needs_no_pydantic(statement):
    code = f"{statement}; import sys; assert 'pydantic' not in sys.modules, sorted(sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]


def test_cos_cutoff_is_the_cone_cosine_or_no_cutoff():
    ambient, cone, no_cone, _ = parse_scene(SCENE).lights
    assert cone.cos_cutoff == math.cos(math.radians(30.0))
    assert no_cone.cos_cutoff == NO_CUTOFF == -2.0
    assert ambient.cos_cutoff == NO_CUTOFF
    assert NO_CUTOFF < -1.0  # below every cos(gamma): nothing is cut


def test_ambient_is_the_sum_of_the_ambient_lights_in_scene_order():
    scene = parse_scene(SCENE)
    expected = np.zeros(3)
    expected += np.array([0.1, 0.2, 0.3])
    expected += np.array([0.7, 0.7, 0.7])
    assert scene.ambient.dtype == np.float64 and scene.ambient.shape == (3,)
    assert scene.ambient.tobytes() == expected.tobytes()  # bit for bit, in the same order


def test_a_scene_without_ambient_lights_has_zero_ambient():
    camera = parse_scene(SCENE).camera
    scene = Scene(camera=camera, objects=(), lights=(Light("point", np.ones(3)),))
    np.testing.assert_array_equal(scene.ambient, np.zeros(3))
    assert isinstance(camera, Camera)
