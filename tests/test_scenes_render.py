"""Every scene of scenes/ loads and renders at a small size with each shadow technique.

A scene added to scenes/ is covered without being named here. Invariants checked (no
tolerance model beyond float rounding: shadows only ever remove light, CONVENTIONS.md,
Shadows): the image is finite, and with shadows (the scene's own technique, volumes, maps) no
pixel is brighter than without them, by more than 1e-6 in linear RGB.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import scanline
from scanline.scene.limits import SHADOW_TECHNIQUES
from tests.conftest import ROOT, assert_finite

SCENES = sorted((ROOT / "scenes").glob("*/*.toml"))
WIDTH, HEIGHT = 48, 36
#: Shadow maps at a small resolution: the scenes' 1024 would only cost time here.
MAP_RESOLUTION = 128


def test_scenes_are_found():
    assert {p.parent.name for p in SCENES} >= {"thesis", "technique"}
    assert any(scanline.load_scene(p).shadows != "none" for p in SCENES), "no scene with shadows"


@pytest.mark.parametrize("path", SCENES, ids=[f"{p.parent.name}/{p.stem}" for p in SCENES])
def test_scene_renders_with_every_shadow_technique_and_shadows_only_darken(path: Path):
    scene = scanline.load_scene(path)
    frames = {}
    for technique in (None, *SHADOW_TECHNIQUES):  # None: the scene's own [render] shadows
        options = scanline.RenderOptions(
            width_px=WIDTH, height_px=HEIGHT, shadows=technique, shadow_map_resolution=MAP_RESOLUTION
        )
        frames[technique] = scanline.render(scene, options)
        assert_finite(frames[technique])
        assert frames[technique].rgb.shape == (HEIGHT, WIDTH, 3)
    unshadowed = frames["none"].rgb
    for technique, frame in frames.items():
        excess = float(np.max(frame.rgb - unshadowed))
        assert excess <= 1e-6, f"shadows={technique}: a pixel {excess:.3g} brighter than without shadows"
    if scene.shadows == "none":  # no technique named: the scene's own is none
        np.testing.assert_array_equal(frames[None].rgb, unshadowed)
