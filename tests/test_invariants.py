"""Invariants of the scan: exact coverage, the sorted active edge list, Gouraud = flat on a plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

import scanline
from scanline.camera import make_view
from scanline.clip import clip_and_project
from scanline.cull import cull_faces
from scanline.edges import build_edge_table
from scanline.prepare import prepare_scene
from scanline.scan import advance_active, enter_edges, sort_active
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


def _edge_table(text: str, band_height: int):
    scene = scanline.parse_scene(text)
    prepared = prepare_scene(scene)
    view = make_view(scene.camera)
    side = cull_faces(prepared, view)
    attr = np.zeros((len(prepared.corner_vertex), 3))
    polygons = clip_and_project(side, prepared.face_start, prepared.corner_vertex, prepared.p_world, attr, view)
    return build_edge_table(polygons, height_px=view.height_px, band_height=band_height), view


@pytest.mark.parametrize("band_height", [5, 64])
def test_active_edge_list_is_sorted_and_exact_after_every_update(band_height):
    body = scene_object(
        primitive="sphere", slices=17, stacks=9, scale=2.2, rotate=[20.0, 10.0, 5.0]
    ) + scene_object(primitive="cube", scale=1.4, rotate=[35.0, 45.0, 0.0], translate=[0.4, 0.1, 0.2])
    edges, view = _edge_table(scene_text(body, width=80, height=70), band_height)
    cap = len(edges.line_edge)
    act_edge, act_x, act_z = np.empty(cap, np.int64), np.empty(cap), np.empty(cap)
    act_a = np.empty((cap, edges.a0.shape[1]))
    tmp = (np.empty(cap, np.int64), np.empty(cap), np.empty(cap), np.empty_like(act_a))
    crossings_seen = 0
    for band_start in range(0, view.height_px, band_height):
        n = 0
        for j in range(band_start, min(view.height_px, band_start + band_height)):
            n_old = n
            n = enter_edges(j, edges.line_start, edges.line_edge, edges.first_line, edges.x0, edges.z0,
                            edges.dx, edges.dz, edges.a0, edges.da, act_edge, act_x, act_z, act_a, n)  # fmt: skip
            sort_active(act_edge, act_x, act_z, act_a, n_old, n, *tmp)
            # sorted by x, and holding exactly the edges active on this line
            assert np.all(np.diff(act_x[:n]) >= 0.0)
            expected = np.flatnonzero((edges.first_line <= j) & (edges.last_line >= j))
            np.testing.assert_array_equal(np.sort(act_edge[:n]), expected)
            exact_x = edges.x0[act_edge[:n]] + (j - edges.first_line[act_edge[:n]]) * edges.dx[act_edge[:n]]
            np.testing.assert_allclose(act_x[:n], exact_x, atol=1e-9)
            crossings_seen += n
            n = advance_active(j, edges.last_line, edges.dx, edges.dz, edges.da, act_edge, act_x, act_z, act_a, n)
    assert crossings_seen > 1000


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
