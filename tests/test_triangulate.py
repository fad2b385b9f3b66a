"""Triangulation of prepared polygons (used by Mitsuba and the GPU peers)."""

from __future__ import annotations

import numpy as np
import pytest

import scanline
from scanline.prepare import prepare_scene
from scanline.triangulate import _convex_faces, triangulate
from tests.scene_text import scene_text


def _area(points: np.ndarray) -> float:
    """Area of a planar 3D polygon (half the Newell normal's length)."""
    q = np.roll(points, -1, axis=0)
    return 0.5 * float(np.linalg.norm(np.cross(points, q).sum(axis=0)))


def _triangulated_area(prepared, corners) -> float:
    p = prepared.p_world[prepared.corner_vertex[corners]]
    return float(sum(0.5 * np.linalg.norm(np.cross(t[1] - t[0], t[2] - t[0])) for t in p))


@pytest.mark.parametrize("primitive", ["sphere", "cylinder", "cone", "cube", "plane"])
def test_convex_faces_are_fans_whatever_their_orientation(primitive):
    scene = scanline.parse_scene(scene_text(f'[[objects]]\nprimitive = "{primitive}"\nrotate = [30.0, 70.0, 10.0]\n'))
    prepared = prepare_scene(scene)
    assert _convex_faces(prepared).all()
    corners, owner = triangulate(prepared)
    assert len(corners) == int((np.diff(prepared.face_start) - 2).sum())


def test_concave_polygon_is_ear_clipped_to_its_own_area():
    body = (
        "[[objects]]\npoints = [[-1.3, -0.8, 0.0], [-0.2, -0.8, 0.0], [-0.2, -0.4, 0.0], [-0.8, -0.4, 0.0], "
        "[-0.8, 0.9, 0.0], [-1.3, 0.9, 0.0]]\nfaces = [[0, 1, 2, 3, 4, 5]]\nrotate = [0.0, 180.0, 0.0]\n"
    )
    prepared = prepare_scene(scanline.parse_scene(scene_text(body)))
    assert not _convex_faces(prepared)[0]
    corners, _ = triangulate(prepared)
    assert len(corners) == 4
    polygon = prepared.p_world[prepared.corner_vertex]
    assert _triangulated_area(prepared, corners) == pytest.approx(_area(polygon), rel=1e-12)
