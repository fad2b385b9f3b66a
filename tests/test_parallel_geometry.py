"""The clip and edge-table stages on every thread give the one-thread result bit for bit.

Above ``PARALLEL_MIN_ITEMS`` faces (polygons) the stages run in chunks on every thread
(scanline/clip.py ``_clip_and_project_parallel``, scanline/edges.py ``_build_parallel``) and
pack the chunks in order. Forced here onto small scenes with small chunks (many chunks, faces
cut by the near plane and the image border, empty chunks of culled faces), every array of
both stages and the rendered image must equal those of the serial kernels.
"""

from __future__ import annotations

import numpy as np
import pytest

import scanline
from scanline import clip, edges
from scanline.pipeline import build_geometry
from tests.scene_text import light, scene_object, scene_text

# the camera inside the sphere's bounds at one side: faces cross the near plane and the border
NEAR_CAMERA = "eye = [0.0, 0.2, 0.7]\nlook_at = [0.0, 0.0, 0.0]\nfov = 70.0\nnear = 0.25"
NEAR_SCENE = (
    scene_object(primitive="sphere", slices=48, stacks=24, type="open")
    + scene_object(primitive="cube", translate=[0.6, -0.4, -1.5], scale=0.5)
    + light("point", position=[0.5, 1.0, 2.0])
)


def _stages(monkeypatch, *, parallel: bool, chunk: int, shading: str):
    threshold = 0 if parallel else 10**12
    for module in (clip, edges):
        monkeypatch.setattr(module, "PARALLEL_MIN_ITEMS", threshold)
        monkeypatch.setattr(module, "CHUNK", chunk)
    scene = scanline.parse_scene(scene_text(NEAR_SCENE, width=96, height=64, camera=NEAR_CAMERA))
    options = scanline.RenderOptions(shading=shading, aovs=("depth", "face"))
    g = build_geometry(scene, options)
    return g.polygons, g.edges, scanline.render(scene, options)


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("chunk", [1, 7, 256])
def test_parallel_clip_and_edge_table_equal_the_serial_ones(monkeypatch, shading, chunk):
    serial = _stages(monkeypatch, parallel=False, chunk=chunk, shading=shading)
    parallel = _stages(monkeypatch, parallel=True, chunk=chunk, shading=shading)
    (sp, se, sf), (pp, pe, pf) = serial, parallel
    assert sp.count > 100 and se.count > 300  # a real workload, clipped faces among them
    for name in ("poly_start", "poly_face", "x_raster", "y_raster", "z_key", "attr"):
        np.testing.assert_array_equal(getattr(pp, name), getattr(sp, name), err_msg=name)
    for name in se._fields:
        np.testing.assert_array_equal(getattr(pe, name), getattr(se, name), err_msg=name)
    np.testing.assert_array_equal(pf.rgb, sf.rgb)
    np.testing.assert_array_equal(pf.aovs["depth"], sf.aovs["depth"])
    # the border did cut faces: the image clipper puts their new corners on it exactly
    x, y = sp.x_raster, sp.y_raster
    on_border = (np.abs(x) < 1e-6) | (np.abs(x - 96.0) < 1e-6) | (np.abs(y) < 1e-6) | (np.abs(y - 64.0) < 1e-6)
    assert np.count_nonzero(on_border) > 10
