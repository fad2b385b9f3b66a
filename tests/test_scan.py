"""The scan stage phase by phase, each from hand-built records, then the whole kernel.

The phases (``scanline/scan.py``) are Numba kernels over plain NamedTuples of arrays, so each
can be fed a record written here by hand and checked against what the thesis' algorithm must
do on it: the active list stays sorted and exact, crossings pair into even-odd spans, the
nearest fragment wins with the documented tie rule and fill rule, and shading reads the
right attribute columns.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import scanline
from scanline.camera import VIEW_COLUMNS, make_view
from scanline.edges import EDGE_ATTR, EDGE_X, EDGE_Z, EdgeTable, build_edge_table, edge_table
from scanline.illumination import LIGHT_COLUMNS, MATERIAL_COLUMNS, RUN_CHUNK, RUN_SCRATCH, LightTable
from scanline.pipeline import RenderOptions, build_geometry
from scanline.scan import (
    FLAT,
    GOURAUD,
    RGB_COLUMN,
    ActiveEdges,
    Fragments,
    FrameBuffers,
    Layers,
    ScanParams,
    Spans,
    Surfaces,
    advance_active,
    enter_edges,
    layer_spans,
    pair_spans,
    place_layers,
    resolve_visibility,
    scan,
    shade_line,
    sort_active,
)
from tests.scene_text import scene_text

BACKGROUND = np.array([0.1, 0.2, 0.3])
PARALLEL_CAMERA = 'eye = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nprojection = "parallel"\nview_height = 2.0'


def _active(capacity: int, n_columns: int) -> ActiveEdges:
    return ActiveEdges(
        np.empty(capacity, np.int64), np.empty((capacity, n_columns)),
        np.empty(capacity, np.int64), np.empty((capacity, n_columns)),
    )  # fmt: skip


def _spans(rows_left, rows_right, polys) -> Spans:
    left, right = np.array(rows_left, float), np.array(rows_right, float)
    width = right[:, EDGE_X] - left[:, EDGE_X]
    inv = np.where(width > 0, 1.0 / np.where(width > 0, width, 1.0), 0.0)
    n = len(polys)
    return Spans(np.array(polys, np.int64), left, right, inv, np.empty(n, np.int64), np.empty(n))


def _fragments(width: int, k: int = 1, *, masks: bool = True) -> Fragments:
    return Fragments(
        np.empty((k, width)), np.empty((k, width), np.int64), np.empty((k if masks else 0, width), np.uint64),
        np.zeros(width, np.int64), np.empty(RUN_SCRATCH), np.empty((2, RUN_CHUNK), np.int64),
    )  # fmt: skip


def _layers(width: int, pool: int) -> Layers:
    return Layers(np.full(width, -1, np.int64), np.empty(pool), np.empty(pool, np.int64), np.empty(pool, np.int64))


def _layer_list(layers: Layers, i: int) -> list[tuple[float, int]]:
    """Pixel ``i``'s layers nearest first, as (depth key, span)."""
    out, node = [], int(layers.head[i])
    while node >= 0:
        out.append((float(layers.depth[node]), int(layers.span[node])))
        node = int(layers.next[node])
    return out


def _faces(poly_face, layered=()) -> Surfaces:
    """The surfaces resolve_visibility reads: polygon p is face poly_face[p] of object p."""
    n = max(poly_face) + 1
    object_layered = np.zeros(n, bool)
    object_layered[list(layered)] = True
    return Surfaces(
        poly_face=np.array(poly_face), face_object=np.arange(n), face_side=np.ones(n, np.int8),
        n_face=np.zeros((n, 3)), face_rgb=np.zeros((n, 3)), object_shading=np.zeros(n, np.int64),
        object_layered=object_layered,
    )  # fmt: skip


def _buffers(height: int, width: int, *, aovs: bool = True) -> FrameBuffers:
    h, w = (height, width) if aovs else (0, 0)
    return FrameBuffers(
        rgb=np.full((height, width, 3), -1.0, np.float32), depth=np.full((h, w), -1.0, np.float32),
        normal=np.full((h, w, 3), -1.0, np.float32), object=np.full((h, w), -7, np.int32),
        face=np.full((h, w), -7, np.int32), coverage=np.zeros((h, w), np.int32),
    )  # fmt: skip


def _no_lights(n_objects: int) -> LightTable:
    return LightTable(
        rows=np.zeros((0, LIGHT_COLUMNS)), materials=np.zeros((n_objects, MATERIAL_COLUMNS)), ambient=np.zeros(3),
        object_light_start=np.zeros(n_objects + 1, np.int64), object_light=np.zeros(0, np.int64),
        specular_phong=False, object_run=np.ones(n_objects, bool),
    )  # fmt: skip


def _parallel_view(width: int, height: int) -> np.ndarray:
    camera = scanline.parse_scene(scene_text("", width=width, height=height, camera=PARALLEL_CAMERA)).camera
    view = make_view(camera).as_array()
    assert view.shape == (VIEW_COLUMNS,)
    return view


def _params(*, normal_column=-1, n_polys=4, n_threads=1, band_height=8, samples=1, layer_pool=None) -> ScanParams:
    return ScanParams(
        band_height=band_height, n_threads=n_threads, n_polys=n_polys, normal_column=normal_column,
        fragments_per_pixel=1, layer_pool=layer_pool, samples_per_pixel=samples, background=BACKGROUND,
    )  # fmt: skip


# --- 1, 2, 6: the active edge list -------------------------------------------------------


def _real_edge_table(band_height: int) -> tuple[EdgeTable, int]:
    body = (
        '[[objects]]\nprimitive = "sphere"\nslices = 17\nstacks = 9\nscale = 2.2\nrotate = [20.0, 10.0, 5.0]\n'
        '[[objects]]\nprimitive = "cube"\nscale = 1.4\nrotate = [35.0, 45.0, 0.0]\ntranslate = [0.4, 0.1, 0.2]\n'
        'shading = "gouraud"\n'
    )
    scene = scanline.parse_scene(scene_text(body, width=80, height=70))
    geometry = build_geometry(scene, RenderOptions(band_height=band_height))
    assert geometry.edges.start.shape[1] == EDGE_ATTR + 3  # x, depth key, the Gouraud rgb
    return geometry.edges, geometry.plan.height_px


@pytest.mark.parametrize("band_height", [5, 64])
def test_active_edge_list_is_sorted_and_exact_after_every_update(band_height):
    edges, height = _real_edge_table(band_height)
    active = _active(len(edges.line_edge), edges.start.shape[1])
    crossings_seen = 0
    for band_start in range(0, height, band_height):
        n = 0
        for j in range(band_start, min(height, band_start + band_height)):
            n_old = n
            n = enter_edges(j, edges, active, n)
            sort_active(active, n_old, n)
            # sorted by x, and holding exactly the edges active on this line
            assert np.all(np.diff(active.row[:n, EDGE_X]) >= 0.0)
            expected = np.flatnonzero((edges.first_line <= j) & (edges.last_line >= j))
            np.testing.assert_array_equal(np.sort(active.edge[:n]), expected)
            # every column (x, depth key, attributes) where the exact start plus steps puts it
            held = active.edge[:n]
            exact = edges.start[held] + (j - edges.first_line[held])[:, None] * edges.step[held]
            np.testing.assert_allclose(active.row[:n], exact, rtol=1e-12, atol=1e-9)
            crossings_seen += n
            n = advance_active(j, edges, active, n)
    assert crossings_seen > 1000


def test_sort_active_merges_entering_edges_into_crossing_old_ones():
    # old slots 0-2 out of order (two edges crossed), slots 3-4 entering (sorted among themselves)
    active = _active(8, EDGE_ATTR + 1)
    xs = [5.0, 2.0, 9.0, 1.0, 7.0]
    for a, x in enumerate(xs):
        active.edge[a] = 10 + a
        active.row[a] = [x, -x, 100.0 + a]  # every column moves with its edge
    sort_active(active, 3, 5)
    np.testing.assert_array_equal(active.row[:5, EDGE_X], sorted(xs))
    np.testing.assert_array_equal(active.edge[:5], [13, 11, 10, 14, 12])
    np.testing.assert_array_equal(active.row[:5, EDGE_Z], [-1.0, -2.0, -5.0, -7.0, -9.0])
    np.testing.assert_array_equal(active.row[:5, EDGE_ATTR], [103.0, 101.0, 100.0, 104.0, 102.0])


def test_advance_active_steps_every_column_and_drops_ended_edges():
    edges = edge_table(
        poly=np.zeros(3, np.int64), first_line=np.zeros(3, np.int64), last_line=np.array([4, 2, 9]),
        start=np.zeros((3, 3)), step=np.array([[1.0, 0.5, -2.0], [9.0, 9.0, 9.0], [-1.0, 0.25, 3.0]]),
        line_start=np.zeros(11, np.int64), line_edge=np.zeros(0, np.int64),
    )  # fmt: skip
    active = _active(3, 3)
    active.edge[:3] = [0, 1, 2]
    active.row[:3] = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]]
    kept = advance_active(2, edges, active, 3)
    assert kept == 2  # edge 1 ends on line 2
    np.testing.assert_array_equal(active.edge[:2], [0, 2])
    np.testing.assert_array_equal(active.row[:2], [[2.0, 2.5, 1.0], [6.0, 8.25, 12.0]])


def test_enter_edges_seeds_a_band_start_from_the_exact_start_values():
    # edge 0 starts on line 0; entering on line 6 (a band start) it is seeded, not stepped
    edges = edge_table(
        poly=np.zeros(1, np.int64), first_line=np.zeros(1, np.int64), last_line=np.array([9]),
        start=np.array([[0.1, -0.5, 2.0]]), step=np.array([[0.3, 0.01, -0.2]]),
        line_start=np.array([0, 1, 1, 1, 1, 1, 1, 2, 2, 2, 2]), line_edge=np.array([0, 0]),
    )  # fmt: skip
    active = _active(2, 3)
    assert enter_edges(6, edges, active, 0) == 1
    np.testing.assert_array_equal(active.row[0], edges.start[0] + 6 * edges.step[0])
    assert enter_edges(5, edges, active, 1) == 1  # nothing enters on line 5


# --- 3: spans ----------------------------------------------------------------------------


def test_pair_spans_pairs_crossings_even_odd_per_polygon():
    # polygon 0 concave (four crossings: two spans), polygon 1 nested inside its gap
    edge_poly = np.array([0, 0, 0, 0, 1, 1])
    active = _active(6, EDGE_ATTR + 1)
    order = [(0, 1.0), (4, 2.0), (1, 3.0), (5, 3.5), (2, 6.0), (3, 8.0)]  # (edge, x), sorted by x
    for a, (e, x) in enumerate(order):
        active.edge[a] = e
        active.row[a] = [x, 10.0 * x, x * x]
    spans = Spans(
        np.empty(4, np.int64), np.empty((4, 3)), np.empty((4, 3)), np.empty(4), np.empty(0, np.int64), np.empty(0)
    )
    open_slot = np.full(2, -1, np.int64)
    n = pair_spans(edge_poly, active, 6, open_slot, spans)
    assert n == 3
    got = sorted((int(spans.poly[s]), spans.left[s, EDGE_X], spans.right[s, EDGE_X]) for s in range(n))
    assert got == [(0, 1.0, 3.0), (0, 6.0, 8.0), (1, 2.0, 3.5)]
    for s in range(n):
        assert spans.left[s, EDGE_ATTR] == spans.left[s, EDGE_X] ** 2  # whole rows travel
        assert spans.inv_width[s] == 1.0 / (spans.right[s, EDGE_X] - spans.left[s, EDGE_X])
    assert np.all(open_slot == -1)  # left clean for the next line


# --- 4: visibility -----------------------------------------------------------------------


def test_resolve_keeps_the_nearest_fragment_and_applies_the_fill_rule():
    width = 10
    # span 0 (face 0) covers x in [1, 6) at depth key 5; span 1 (face 1) covers [3.5, 9) nearer (2)
    spans = _spans([[1.0, 5.0], [3.5, 2.0]], [[6.0, 5.0], [9.0, 2.0]], [0, 1])
    fragments = _fragments(width)
    coverage = np.zeros((1, width), np.int32)
    resolve_visibility(0, spans, 2, _faces([0, 1]), fragments, coverage)
    # pixel i is covered when x_l <= i + 0.5 < x_r
    np.testing.assert_array_equal(fragments.count, [0, 1, 1, 1, 1, 1, 1, 1, 1, 0])
    np.testing.assert_array_equal(fragments.span[0, 1:9], [0, 0, 1, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(fragments.depth[0, 1:9], [5.0, 5.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0])
    np.testing.assert_array_equal(fragments.mask[0, 1:9], np.full(8, 2**64 - 1, np.uint64))  # all samples
    np.testing.assert_array_equal(coverage[0], [0, 1, 1, 2, 2, 2, 1, 1, 1, 0])  # centre 3.5 is in span 1


def test_resolve_breaks_depth_ties_toward_the_lower_face_whatever_the_span_order():
    width = 6
    for polys, faces in (([0, 1], [3, 7]), ([1, 0], [3, 7])):
        z = 4.0
        spans = _spans([[0.0, z], [0.0, z * (1 + 1e-12)]], [[6.0, z], [6.0, z * (1 + 1e-12)]], polys)
        fragments = _fragments(width)
        resolve_visibility(0, spans, 2, _faces(faces), fragments, np.zeros((0, 0), np.int32))
        winner = int(np.flatnonzero(np.array(polys) == 0)[0])  # the span of polygon 0 (face 3)
        np.testing.assert_array_equal(fragments.span[0], np.full(width, winner))


def test_resolve_empties_the_buffer_of_the_previous_line():
    fragments = _fragments(4, masks=False)  # the opaque kernel's buffer: no masks
    spans = _spans([[0.0, 1.0]], [[4.0, 1.0]], [0])
    resolve_visibility(0, spans, 1, _faces([0]), fragments, np.zeros((0, 0), np.int32))
    assert fragments.count.tolist() == [1, 1, 1, 1]
    resolve_visibility(1, spans, 0, _faces([0]), fragments, np.zeros((0, 0), np.int32))
    assert fragments.count.tolist() == [0, 0, 0, 0]


def test_layers_are_placed_nearest_first_and_cut_at_the_opaque_base():
    width = 8
    # span 0: opaque (face 0) at depth 5 over x in [0, 8); spans 1-3 transparent (faces 1-3)
    # at depths 2, 7 (behind the base: never kept) and 3, entered in the file in that order
    spans = _spans(
        [[0.0, 5.0], [0.0, 2.0], [0.0, 7.0], [2.0, 3.0]], [[8.0, 5.0], [8.0, 2.0], [8.0, 7.0], [6.0, 3.0]], [0, 1, 2, 3]
    )  # fmt: skip
    surfaces = _faces([0, 1, 2, 3], layered=[1, 2, 3])
    fragments = _fragments(width, masks=False)
    resolve_visibility(0, spans, 4, surfaces, fragments, np.zeros((0, 0), np.int32))
    np.testing.assert_array_equal(fragments.span[0], np.zeros(width))  # the base: the opaque span
    n_layers, needed = layer_spans(spans, 4, surfaces, width, _layers(width, 1))
    assert (n_layers, needed) == (3, 8 + 8 + 4)
    layers = _layers(width, needed)
    used = place_layers(spans, n_layers, surfaces.poly_face, fragments, layers)
    assert used == 8 + 4  # span 2 lies behind every base
    assert _layer_list(layers, 0) == [(2.0, 1)]
    assert _layer_list(layers, 3) == [(2.0, 1), (3.0, 3)]


def test_layers_over_no_base_and_an_opaque_kernel_without_layers():
    width = 4
    spans = _spans([[0.0, 4.0], [0.0, 1.0]], [[4.0, 4.0], [4.0, 1.0]], [0, 1])
    surfaces = _faces([0, 1], layered=[0, 1])
    fragments = _fragments(width, masks=False)
    resolve_visibility(0, spans, 2, surfaces, fragments, np.zeros((0, 0), np.int32))
    assert fragments.count.tolist() == [0, 0, 0, 0]  # nothing opaque: the background is the base
    n_layers, needed = layer_spans(spans, 2, surfaces, width, _layers(width, 1))
    layers = _layers(width, needed)
    place_layers(spans, n_layers, surfaces.poly_face, fragments, layers)
    assert _layer_list(layers, 2) == [(1.0, 1), (4.0, 0)]
    assert layer_spans(spans, 2, surfaces, width, None) == (0, 0)  # the opaque kernel's type
    assert place_layers(spans, 2, surfaces.poly_face, fragments, None) == 0


# --- 5: shading --------------------------------------------------------------------------


def test_shade_line_reads_flat_colours_gouraud_columns_and_writes_background():
    width = 8
    # polygon 0 -> face 0 (flat, object 0); polygon 1 -> face 1 (gouraud, object 1)
    surfaces = Surfaces(
        poly_face=np.array([0, 1]), face_object=np.array([0, 1]), face_side=np.array([1, -1], np.int8),
        n_face=np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]), face_rgb=np.array([[0.25, 0.5, 0.75], [0, 0, 0]]),
        object_shading=np.array([FLAT, GOURAUD]), object_layered=np.zeros(2, bool),
    )  # fmt: skip
    rgb, normal = RGB_COLUMN, EDGE_ATTR + 3  # the normal may sit anywhere: read from params
    left = np.zeros((2, EDGE_ATTR + 6))
    right = np.zeros((2, EDGE_ATTR + 6))
    left[1, [EDGE_X, EDGE_Z]], right[1, [EDGE_X, EDGE_Z]] = [4.0, 0.5], [8.0, 0.5]
    left[1, rgb : rgb + 3], right[1, rgb : rgb + 3] = [0.0, 1.0, 0.5], [1.0, 0.0, 0.5]
    left[1, normal : normal + 3], right[1, normal : normal + 3] = [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]
    left[0, [EDGE_X, EDGE_Z]], right[0, [EDGE_X, EDGE_Z]] = [0.0, 0.25], [3.0, 0.25]
    spans = Spans(np.array([0, 1]), left, right, np.array([1 / 3.0, 1 / 4.0]), np.empty(0, np.int64), np.empty(0))
    fragments = _fragments(width)
    fragments.count[:] = [1, 1, 1, 0, 1, 1, 1, 1]
    fragments.span[0] = [0, 0, 0, 0, 1, 1, 1, 1]
    fragments.depth[0] = [0.25, 0.25, 0.25, 0, 0.5, 0.5, 0.5, 0.5]
    out = _buffers(1, width)
    params = _params(normal_column=normal, n_polys=2)
    shade_line(
        0,
        0,
        spans,
        fragments,
        None,
        None,
        None,
        surfaces,
        _no_lights(2),
        _parallel_view(width, 1),
        params,
        out,
        0,
        width,
        True,
        None,
        None,
    )

    np.testing.assert_array_equal(out.rgb[0, :3], np.float32([[0.25, 0.5, 0.75]] * 3))
    np.testing.assert_array_equal(out.rgb[0, 3], np.float32(BACKGROUND))
    t = (np.arange(4, 8) + 0.5 - 4.0) / 4.0  # where each pixel centre lies along the Gouraud span
    np.testing.assert_allclose(out.rgb[0, 4:], np.stack([t, 1 - t, np.full(4, 0.5)], axis=1), atol=1e-7)
    # ids, depth (parallel: the key is the depth) and background AOVs
    np.testing.assert_array_equal(out.object[0], [0, 0, 0, -1, 1, 1, 1, 1])
    np.testing.assert_array_equal(out.face[0], [0, 0, 0, -1, 1, 1, 1, 1])
    np.testing.assert_array_equal(out.depth[0], np.float32([0.25] * 3 + [0.0] + [0.5] * 4))
    np.testing.assert_array_equal(out.normal[0, 3], [0.0, 0.0, 0.0])
    assert np.all(np.isclose(np.linalg.norm(out.normal[0, [0, 1, 2, 4, 5, 6, 7]], axis=1), 1.0))


# --- the whole kernel --------------------------------------------------------------------


def _rectangle_edges(x0, x1, y0, y1, *, z_key, height) -> EdgeTable:
    """The two non-horizontal edges of an axis-aligned rectangle, bucketed by hand."""
    first, last = int(np.ceil(y0 - 0.5)), int(np.ceil(y1 - 0.5)) - 1
    line_start = np.zeros(height + 1, np.int64)
    line_start[first + 1 :] = 2
    return edge_table(
        poly=np.zeros(2, np.int64), first_line=np.array([first, first]), last_line=np.array([last, last]),
        start=np.array([[x0, z_key], [x1, z_key]]), step=np.zeros((2, 2)),
        line_start=line_start, line_edge=np.array([0, 1]),
    )  # fmt: skip


def _one_flat_face(rgb) -> Surfaces:
    """One polygon, one flat face of object 0, facing the camera, of colour ``rgb``."""
    return Surfaces(
        poly_face=np.array([0]), face_object=np.array([0]), face_side=np.array([1], np.int8),
        n_face=np.array([[0.0, 0.0, 1.0]]), face_rgb=np.array([rgb], float), object_shading=np.array([FLAT]),
        object_layered=np.zeros(1, bool),
    )  # fmt: skip


@pytest.mark.parametrize("n_threads", [1, 2])
def test_scan_fills_a_hand_built_rectangle_by_the_fill_rule(n_threads):
    width, height = 12, 9
    edges = _rectangle_edges(2.5, 7.0, 1.5, 6.0, z_key=0.75, height=height)
    surfaces = _one_flat_face([1.0, 0.5, 0.25])
    out = _buffers(height, width)
    params = _params(n_polys=1, n_threads=n_threads, band_height=4)  # line 4 re-enters at a band start
    edges = edges._replace(line_start=np.array([0, 0, 2, 2, 2, 4, 4, 4, 4, 4]), line_edge=np.array([0, 1, 0, 1]))
    scan(edges, surfaces, _no_lights(1), _parallel_view(width, height), params, out)
    inside = np.zeros((height, width), bool)
    inside[1:6, 2:7] = True  # centres (i + 0.5, j + 0.5) with 2.5 <= x < 7 and 1.5 <= y < 6
    np.testing.assert_array_equal(out.coverage, inside.astype(np.int32))
    np.testing.assert_array_equal(out.rgb[inside], np.float32([[1.0, 0.5, 0.25]] * int(inside.sum())))
    np.testing.assert_array_equal(out.rgb[~inside], np.float32([BACKGROUND] * int((~inside).sum())))
    np.testing.assert_array_equal(out.depth, np.where(inside, 0.75, 0.0).astype(np.float32))
    np.testing.assert_array_equal(out.object, np.where(inside, 0, -1))


def test_scan_without_aovs_writes_only_the_image():
    width, height = 6, 5
    edges = _rectangle_edges(0.0, 6.0, 0.0, 5.0, z_key=1.0, height=height)
    surfaces = _one_flat_face([0.5, 0.5, 0.5])
    out = _buffers(height, width, aovs=False)
    scan(edges, surfaces, _no_lights(1), _parallel_view(width, height), _params(n_polys=1), out)
    np.testing.assert_array_equal(out.rgb, np.full((height, width, 3), 0.5, np.float32))


def test_build_edge_table_rows_hold_x_depth_and_attributes_at_the_first_centre():
    body = (
        "[[objects]]\npoints = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]\nfaces = [[0, 1, 2]]\n"
        'type = "open"\nshading = "phong"\n'
    )
    scene = scanline.parse_scene(scene_text(body, width=20, height=20, camera=PARALLEL_CAMERA))
    g = build_geometry(scene, RenderOptions())
    edges = g.edges
    assert edges.start.shape == edges.step.shape == (edges.count, EDGE_ATTR + 3)
    polygons = g.polygons
    for k in range(edges.count):
        v = polygons.poly_start[edges.poly[k]] + np.arange(3)
        ys = polygons.y_raster[v]
        y = edges.first_line[k] + 0.5
        assert ys.min() <= y < ys.max()
    # on a parallel camera the depth key is the depth: the plane z = 0 lies 5 units away
    np.testing.assert_allclose(edges.start[:, EDGE_Z], 5.0)
    np.testing.assert_allclose(edges.step[:, EDGE_Z], 0.0, atol=1e-15)
    # the Phong normal (0, 0, 1) in the normal slot, constant along every edge
    np.testing.assert_allclose(edges.start[:, EDGE_ATTR:], np.tile([0.0, 0.0, 1.0], (edges.count, 1)))
    assert build_edge_table(polygons, height_px=20, band_height=4).count == edges.count


#: The kernels compiled without reference counting (docs/design.md, "The Numba rules").
UNCOUNTED_KERNELS = (
    "scan.shade_phong_line", "scan._mark_and_represent", "scan._resolve_edge_samples", "scan.opaque_antialias_row",
    "scan._antialias_pixels", "clip._clip_range", "scan._opaque_band_lines", "scan._clear_line",
    "scan.shade_line_plain",
)  # fmt: skip

#: Run in a fresh process with an empty Numba cache: a kernel loaded from the cache does not
#: compile its callees, so their signatures (and return types) are only known to a compilation.
UNCOUNTED_CHECK = """
import importlib
import sys
from numba.core import types
import scanline


def holds_array(numba_type):
    if isinstance(numba_type, types.Array):
        return True
    return isinstance(numba_type, types.BaseTuple) and any(holds_array(t) for t in numba_type.types)


scene = scanline.load_scene(sys.argv[1])
options = scanline.RenderOptions(width_px=48, height_px=32, shading="phong", antialias=(2, 2), threads=1)
scanline.render(scene, options)
for name in sys.argv[2:]:
    module, function = name.split(".")
    kernel = getattr(importlib.import_module(f"scanline.{module}"), function)
    if kernel.targetoptions.get("_nrt") is not False:
        sys.exit(f"{name} is compiled with reference counting")
    if not kernel.overloads:
        sys.exit(f"{name} was not compiled by the render")
    for compiled in kernel.overloads.values():
        if holds_array(compiled.signature.return_type):
            sys.exit(f"{name} returns {compiled.signature.return_type}")
"""


def test_uncounted_kernels_return_no_array(tmp_path):
    """The per-line shading kernels and the clipper's per-face loop run with ``_nrt=False`` (a fifth
    of a Phong frame was reference counting), which is safe only while none returns an array: its caller would release a
    reference that was never taken. (An allocation inside one does not compile at all.) Every
    signature they are compiled for in an antialiased Phong render is checked, in a fresh process
    with an empty kernel cache (about a minute of compiling)."""
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), PYTHONPATH=str(root))
    done = subprocess.run(
        [sys.executable, "-c", UNCOUNTED_CHECK, str(root / "scenes" / "thesis" / "timing-sphere.toml"),
         *UNCOUNTED_KERNELS],
        env=env, cwd=root, capture_output=True, text=True, timeout=1200,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr.strip().splitlines()[-1:] or done.stdout
