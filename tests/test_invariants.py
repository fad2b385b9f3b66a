"""Invariants of the scan: exact coverage, the sorted active edge list, Gouraud = flat on a plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

import scanline
from tests.scene_text import light, polygon_object, scene_object, scene_text


def coverage(body: str, *, camera: str = "", width=64, height=48) -> np.ndarray:
    scene = scanline.parse_scene(scene_text(body, width=width, height=height, camera=camera))
    return scanline.render(scene, scanline.RenderOptions(aovs=("coverage",))).aovs["coverage"]


def polygon(points, faces) -> str:
    """An open, flat-shaded object of explicit polygons."""
    return polygon_object(points, faces, type="open", shading="flat")


def fan(n: int, radius: float, centre=(0.013, -0.021), phase=0.1):
    angles = phase + 2 * math.pi * np.arange(n) / n
    rim = [(centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a), 0.0) for a in angles]
    points = [(*centre, 0.0), *rim]
    faces = [[0, 1 + k, 1 + (k + 1) % n] for k in range(n)]
    return points, faces, [list(range(1, n + 1))]


@pytest.mark.parametrize("n", [3, 7, 24, 97])
def test_triangle_fan_covers_each_pixel_once(n):
    points, triangles, outline = fan(n, 1.3)
    fan_cover = coverage(polygon(points, triangles))
    outline_cover = coverage(polygon(points, outline))
    assert fan_cover.max() == 1, "double hit: a pixel on a shared edge was covered twice"
    np.testing.assert_array_equal(fan_cover, outline_cover)  # no cracks either
    assert fan_cover.sum() > 500


@pytest.mark.parametrize("rotate", [0.0, 17.0, 45.0, 90.0])
def test_grid_of_quads_covers_each_pixel_once(rotate):
    def grid(divisions: int) -> str:
        return scene_object(
            primitive="plane", divisions=divisions, scale=2.4, rotate={"x": 90.0, "z": rotate}, type="open", shading="flat"
        )

    single = grid(1)
    grid_cover = coverage(grid(9))
    assert grid_cover.max() == 1
    np.testing.assert_array_equal(grid_cover, coverage(single))


def test_pixel_centres_exactly_on_edges_follow_the_top_left_rule():
    # parallel camera, 8 x 8 pixels of 0.25 world units: world x = -1 + (i + 0.5) / 4
    camera = 'eye = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nprojection = "parallel"\nview_height = 2.0'
    # a square whose edges pass exactly through pixel centres of columns 2..5, rows 2..5
    left, right = -1 + 2.5 / 4, -1 + 5.5 / 4
    square = [(left, -right, 0), (right, -right, 0), (right, -left, 0), (left, -left, 0)]
    cover = coverage(polygon(square, [[0, 1, 2, 3]]), camera=camera, width=8, height=8)
    expected = np.zeros((8, 8), np.int32)
    expected[2:5, 2:5] = 1  # left and top edges in, right and bottom out
    np.testing.assert_array_equal(cover, expected)
    # its four quarters tile it exactly
    mid = (left + right) / 2
    quads = [
        [(left, -mid, 0), (mid, -mid, 0), (mid, -left, 0), (left, -left, 0)],
        [(mid, -mid, 0), (right, -mid, 0), (right, -left, 0), (mid, -left, 0)],
        [(left, -right, 0), (mid, -right, 0), (mid, -mid, 0), (left, -mid, 0)],
        [(mid, -right, 0), (right, -right, 0), (right, -mid, 0), (mid, -mid, 0)],
    ]
    body = "".join(polygon(q, [[0, 1, 2, 3]]) for q in quads)
    np.testing.assert_array_equal(coverage(body, camera=camera, width=8, height=8), expected)


def test_gouraud_equals_flat_on_a_planar_face_under_a_directional_light():
    camera = 'eye = [0.3, 0.2, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nprojection = "parallel"\nview_height = 3.0'
    def body(shading: str) -> str:
        return (
            scene_object(
                primitive="plane", divisions=4, scale=2.0, rotate={"x": 70.0, "y": 20.0}, type="open",
                shading=shading, material={"ka": 0.1, "kd": [0.8, 0.5, 0.3], "ks": 0.5, "n": 9.0},
            )
            + light("directional", direction=[-0.3, -0.5, -1.0], intensity=1.2)
            + light("ambient", intensity=0.4)
        )  # fmt: skip

    frames = {
        s: scanline.render(scanline.parse_scene(scene_text(body(s), camera=camera))) for s in ("flat", "gouraud", "phong")
    }
    assert frames["flat"].rgb.max() > 0.3
    np.testing.assert_allclose(frames["gouraud"].rgb, frames["flat"].rgb, atol=1e-6)
    np.testing.assert_allclose(frames["phong"].rgb, frames["flat"].rgb, atol=1e-6)
