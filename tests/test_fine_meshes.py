"""Meshes finer than the pixels: what the geometry stages skip changes no pixel.

- The clip stage drops every polygon that crosses no scanline centre, nor, antialiased, any
  sub-line centre (scanline/clip.py, ``sub_rows``): such a polygon has no edge and covers no
  sample. Rendering with every polygon kept must give the same frame bit for bit.
- The edge table sorts each line's bucket by insertion, handing a bucket that needs too many
  moves to a merge sort (scanline/edges.py ``_sort_bucket``): the order must be the stable
  sort's in every case.
"""

from __future__ import annotations

import numpy as np
import pytest

import scanline
from scanline import clip, edges, pipeline
from tests.scene_text import light, scene_object, scene_text

FINE = (
    scene_object(primitive="sphere", slices=160, stacks=80, shading="gouraud", translate=[-0.6, 0.0, 0.0])
    + scene_object(primitive="sphere", slices=120, stacks=120, shading="phong", scale=0.7, translate=[0.7, 0.2, 0.0])
    + scene_object(primitive="plane", shading="flat", type="open", rotate=[-80.0, 0.0, 0.0], translate=[0.0, -1.2, 0.0])
    + light("point", position=[1.0, 2.0, 3.0])
    + light("ambient", intensity=0.1)
)  # fmt: skip


def _render(monkeypatch, antialias, *, keep_all: bool):
    if keep_all:
        original = clip.clip_and_project

        def keep_every_polygon(*args, sub_rows=0, **kwargs):
            return original(*args, sub_rows=0, **kwargs)

        monkeypatch.setattr(pipeline, "clip_and_project", keep_every_polygon)
    scene = scanline.parse_scene(scene_text(FINE, width=72, height=40))
    options = scanline.RenderOptions(antialias=antialias, aovs=("depth", "face", "coverage"))
    frame = scanline.render(scene, options)
    polygons = pipeline.build_geometry(scene, options).polygons.count
    monkeypatch.undo()
    return frame, polygons


@pytest.mark.parametrize("antialias", [(1, 1), (2, 2), (3, 2), (1, 3)], ids=lambda a: f"{a[0]}x{a[1]}")
def test_dropping_polygons_that_cross_no_line_changes_no_pixel(monkeypatch, antialias):
    dropped, kept_polygons = _render(monkeypatch, antialias, keep_all=False)
    every, all_polygons = _render(monkeypatch, antialias, keep_all=True)
    assert kept_polygons < 0.8 * all_polygons  # the fine spheres lose many polygons between lines
    np.testing.assert_array_equal(dropped.rgb, every.rgb)
    for name in ("depth", "face", "coverage"):
        np.testing.assert_array_equal(dropped.aovs[name], every.aovs[name], err_msg=name)


def test_an_antialiased_render_keeps_the_polygons_between_scanlines_that_cross_a_sub_line():
    scene = scanline.parse_scene(scene_text(FINE, width=72, height=40))
    aliased = pipeline.build_geometry(scene, scanline.RenderOptions()).polygons.count
    finer = pipeline.build_geometry(scene, scanline.RenderOptions(antialias=(2, 4))).polygons.count
    assert finer > aliased


def _stable(keys):
    return np.argsort(keys, kind="stable")


@pytest.mark.parametrize(
    "keys",
    [
        np.repeat(np.arange(40.0), 2)[::-1].copy(),  # pairs out of order, ties
        np.arange(100.0) + np.tile([0.5, 0.0], 50),  # neighbours swapped: insertion sort's case
        np.random.default_rng(1).normal(size=500),  # far moves: past the budget, merge sort
        np.round(np.random.default_rng(2).normal(size=300), 1),  # far moves and many ties
        np.array([3.0]),
        np.array([2.0, 2.0, 1.0, 2.0]),
    ],
    ids=["reversed-pairs", "swapped-neighbours", "random", "random-ties", "one", "ties"],
)
def test_bucket_sort_is_the_stable_sort(keys):
    items = np.arange(len(keys), dtype=np.int64) * 7 + 3
    line_edge = np.concatenate([[-1, -1], items, [-1]])
    edges._sort_bucket(keys.copy(), line_edge, 2, 2 + len(keys))
    np.testing.assert_array_equal(line_edge[2 : 2 + len(keys)], items[_stable(keys)])
    assert list(line_edge[:2]) == [-1, -1] and line_edge[-1] == -1
