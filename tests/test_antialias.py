"""Antialiasing (scan.antialias_row): adaptive m x n subpixel coverage, checked in closed form.

Samples sit at (i + (a + 0.5)/m, j + (b + 0.5)/n) and a pixel is their mean (CONVENTIONS.md).
Interior pixels keep the one-sample value bit for bit; an edge pixel blends the surfaces its
samples see by their share; with per-sample shading it is the box filter of a render m x n
times larger.
"""

from __future__ import annotations

import numpy as np
import pytest

import scanline
from scanline.errors import InputError
from tests.conftest import assert_finite
from tests.scene_text import camera, light, polygon_object, scene_object, scene_text, write_scene

SIZE = 16
AMBIENT = 1.0
PARALLEL = camera(
    eye=[0.0, 0.0, 4.0], look_at=[0.0, 0.0, 0.0], projection="parallel", view_height=float(SIZE),
    width=SIZE, height=SIZE, background=[0.0, 0.0, 0.0],
)  # fmt: skip


def _quad(x0, x1, y0, y1, ka, z=0.0, kt=0.0):
    """A flat, ambient-lit rectangle in pixel units (the parallel view maps 1 world unit to 1 pixel,
    the image's centre at the origin, y up)."""
    h = SIZE / 2
    points = [[x0 - h, h - y1, z], [x1 - h, h - y1, z], [x1 - h, h - y0, z], [x0 - h, h - y0, z]]
    material = {"ka": ka, "kd": 0.0, "kt": kt}
    return polygon_object(points, [[0, 1, 2, 3]], type="open", shading="flat", material=material)


def _render(body, **options):
    scene = scanline.parse_scene(PARALLEL + body + light("ambient", intensity=AMBIENT))
    frame = scanline.render(scene, scanline.RenderOptions(**options))
    assert_finite(frame)
    return frame


@pytest.mark.parametrize("m", [2, 4, 8])
def test_a_pixel_half_covered_by_a_vertical_edge_reads_the_mean_of_the_two_colours(m):
    # the edge at x = 5.5 splits pixel 5 in two halves; even m puts m/2 samples on each side
    body = _quad(0.0, 5.5, 0.0, 16.0, [1.0, 0.0, 0.0]) + _quad(5.5, 16.0, 0.0, 16.0, [0.0, 0.0, 1.0])
    frame = _render(body, antialias=(m, m))
    np.testing.assert_array_equal(frame.rgb[:, 5], np.float32([[0.5, 0.0, 0.5]] * SIZE))
    np.testing.assert_array_equal(frame.rgb[:, 4], np.float32([[1.0, 0.0, 0.0]] * SIZE))  # interior
    np.testing.assert_array_equal(frame.rgb[:, 6], np.float32([[0.0, 0.0, 1.0]] * SIZE))


@pytest.mark.parametrize("aa", [(2, 2), (4, 4), (8, 8), (4, 2), (3, 5)])
def test_an_edge_pixel_is_the_area_weighted_mean_within_one_sample(aa):
    # a slanted edge between a red and a green polygon over the whole image
    h = SIZE / 2
    red = polygon_object([[-h, -h, 0], [3.3 - h, -h, 0], [9.1 - h, h, 0], [-h, h, 0]], [[0, 1, 2, 3]],
                         type="open", shading="flat", material={"ka": [1.0, 0.0, 0.0], "kd": 0.0})  # fmt: skip
    green = polygon_object([[3.3 - h, -h, 0], [h, -h, 0], [h, h, 0], [9.1 - h, h, 0]], [[0, 1, 2, 3]],
                           type="open", shading="flat", material={"ka": [0.0, 1.0, 0.0], "kd": 0.0})  # fmt: skip
    frame = _render(red + green, antialias=aa)
    m, n = aa
    # the red share of each pixel, exactly: the area left of x = 3.3 + (9.1 - 3.3) * (16 - y) / 16
    ys = np.linspace(0, 1, 2001)
    for j in range(SIZE):
        for i in range(SIZE):
            x_edge = 3.3 + (9.1 - 3.3) * (SIZE - (j + ys)) / SIZE
            red_share = float(np.clip(x_edge - i, 0.0, 1.0).mean())
            assert abs(frame.rgb[j, i, 0] - red_share) <= 1.0 / (m * n) + 1e-3, (i, j)
            assert abs(frame.rgb[j, i, 0] + frame.rgb[j, i, 1] - 1.0) < 1e-6  # the two shares sum to one


@pytest.mark.parametrize("aa", [(2, 2), (4, 4), (3, 2)])
def test_shared_edges_cover_every_sample_exactly_once(aa):
    frame = scanline.render(
        scanline.parse_scene(scene_text(scene_object(primitive="sphere", slices=17, stacks=9, scale=1.6)
                                        + light("point", position=[1.0, 2.0, 3.0]), width=40, height=36)),
        scanline.RenderOptions(antialias=aa, aovs=("coverage",)),
    )  # fmt: skip
    coverage = frame.aovs["coverage"]
    m, n = aa
    assert coverage.max() == m * n  # no sample counted twice along the sphere's shared edges
    inside = coverage == m * n
    assert inside.sum() > 200 and (coverage[~inside] < m * n).all()


@pytest.mark.parametrize("m", [2, 3, 4])
def test_interior_pixels_keep_the_one_sample_value_bit_for_bit_and_per_sample_is_the_box_filter(m):
    text = scene_text(
        scene_object(primitive="sphere", slices=20, stacks=10, scale=1.5, shading="gouraud")
        + scene_object(primitive="cube", scale=0.6, translate=[1.2, 0.3, 0.4], shading="phong")  # apart: see below
        + light("point", position=[1.0, 2.0, 3.0]) + light("ambient", intensity=0.1),
        width=48, height=40,
    )  # fmt: skip
    scene = scanline.parse_scene(text)
    plain = scanline.render(scene)
    # the same view m times finer (m x m keeps the aspect): what each sample sees
    big = scanline.render(scene, scanline.RenderOptions(width_px=48 * m, height_px=40 * m, aovs=("object", "face")))
    seen = big.aovs["object"].astype(np.int64) * 100000 + big.aovs["face"]
    blocks = seen.reshape(40, m, 48, m).transpose(0, 2, 1, 3).reshape(40, 48, m * m)
    one_surface = (blocks == blocks[..., :1]).all(axis=2)
    # pixels next to a change may see the finer raster's rounding otherwise: leave a pixel's margin
    uniform = one_surface.copy()
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            uniform &= np.roll(np.roll(one_surface, dj, axis=0), di, axis=1)
    box = big.rgb.reshape(40, m, 48, m, 3).mean(axis=(1, 3))
    for mode in ("centre", "centroid", "per-sample"):
        aa = scanline.render(scene, scanline.RenderOptions(antialias=(m, m), antialias_shading=mode))
        changed = (aa.rgb != plain.rgb).any(axis=2)
        assert not (changed & uniform).any(), mode  # a pixel whose samples all see one surface keeps its value
        assert changed.sum() > 20
        if mode == "per-sample":
            # the box filter, but where the finer raster's rounding moves a sample across an edge
            d = np.abs(aa.rgb - box)
            assert (d <= 2e-4).mean() > 0.995 and d.max() <= big.rgb.max() / (m * m) + 2e-4
        else:  # one shading per surface and pixel: within a sample's weight of the box filter
            assert np.abs(aa.rgb - box).max() < 0.25


def test_two_surfaces_crossing_in_depth_inside_a_pixel_are_not_subdivided_in_the_opaque_kernel():
    """Edge pixels are found from span boundaries (an edge or a span end inside the pixel), so
    where two polygons cross each other in depth with no edge inside a pixel, the pixel keeps its
    one sample (docs/scene-format.md says so): the intersection line stays aliased."""
    h = SIZE / 2
    tilted = polygon_object([[-h, -h, -3.0], [h, -h, 3.0], [h, h, 3.0], [-h, h, -3.0]], [[0, 1, 2, 3]],
                            type="open", shading="flat", material={"ka": [1.0, 0.0, 0.0], "kd": 0.0})  # fmt: skip
    flat = _quad(0.0, 16.0, 0.0, 16.0, [0.0, 0.0, 1.0])  # z = 0: the tilted quad crosses it at x = 8.0 + 0
    plain = _render(tilted + flat)
    np.testing.assert_array_equal(_render(tilted + flat, antialias=(4, 4)).rgb, plain.rgb)


def test_a_sliver_thinner_than_a_pixel_contributes_its_coverage():
    # 0.25 px wide, between two columns of pixel centres: invisible without antialiasing
    body = _quad(6.6, 6.85, 2.0, 14.0, [1.0, 1.0, 1.0])
    assert _render(body).rgb.max() == 0.0
    frame = _render(body, antialias=(8, 8))
    np.testing.assert_allclose(frame.rgb[2:14, 6, 0], 0.25, atol=1e-6)  # 2 of 8 sample columns
    assert frame.rgb[:, [5, 7]].max() == 0.0


def test_a_tiny_triangle_between_scanline_centres_is_not_lost():
    h = SIZE / 2
    # inside pixel (4, 4) above and left of its centre: no pixel centre inside it
    tri = polygon_object([[4.05 - h, h - 4.05, 0], [4.45 - h, h - 4.05, 0], [4.05 - h, h - 4.45, 0]], [[0, 1, 2]],
                         type="open", shading="flat", material={"ka": 1.0, "kd": 0.0})  # fmt: skip
    assert _render(tri).rgb.max() == 0.0
    frame = _render(tri, antialias=(8, 8))
    assert 0.0 < frame.rgb[4, 4, 0] < 0.2 and frame.rgb.sum() == pytest.approx(frame.rgb[4, 4].sum())


def test_transparent_layers_are_resolved_per_sample():
    # a transparent quad over half of an opaque one; the edge between them splits pixel column 8
    body = _quad(0.0, 16.0, 0.0, 16.0, [1.0, 0.0, 0.0], z=-1.0) + _quad(8.5, 16.0, 0.0, 16.0, [0.0, 0.0, 1.0], kt=0.5)
    body = body.replace(
        "material = { ka = [0.0, 0.0, 1.0], kd = 0.0 }", "material = { ka = [0.0, 0.0, 1.0], kd = 0.0, kt = 0.5 }"
    )
    plain = _render(body)
    frame = _render(body, antialias=(4, 4))
    assert frame.plan.kernel == "layers"
    np.testing.assert_array_equal(frame.rgb[:, :8], plain.rgb[:, :8])
    np.testing.assert_array_equal(frame.rgb[:, 9:], plain.rgb[:, 9:])
    np.testing.assert_allclose(frame.rgb[:, 8], 0.5 * plain.rgb[:, 7] + 0.5 * plain.rgb[:, 9], atol=1e-6)


def test_the_same_image_on_one_thread_and_many_and_with_any_band_height():
    text = scene_text(scene_object(primitive="sphere", slices=23, stacks=11, scale=1.4) + light("point", position=[1.0, 2.0, 3.0]),
                      width=300, height=240)  # fmt: skip
    scene = scanline.parse_scene(text)
    one = scanline.render(scene, scanline.RenderOptions(antialias=(3, 3), threads=1))
    many = scanline.render(scene, scanline.RenderOptions(antialias=(3, 3), threads=2, band_height=7))
    np.testing.assert_array_equal(one.rgb, many.rgb)


def test_scene_keys_and_options():
    text = scene_text(scene_object(primitive="sphere") + light("point", position=[1.0, 2.0, 3.0]))
    scene = scanline.parse_scene(text + '[render]\nantialias = [4, 2]\nantialias_shading = "per-sample"\n')
    assert (scene.antialias, scene.antialias_shading) == ((4, 2), "per-sample")
    plan = scanline.render(scene).plan
    assert plan.antialias == (4, 2) and plan.antialias_shading == "per-sample"
    assert any("antialiasing 4 x 2" in r for r in plan.reasons)
    assert scanline.render(scene, scanline.RenderOptions(antialias=(1, 1))).plan.antialias == (1, 1)


@pytest.mark.parametrize(
    "render, key, expected",
    [
        ("antialias = [0, 2]", "render.antialias[0]", "expected"),
        ("antialias = [9, 9]", "render.antialias[0]", "expected"),
        ("antialias = [8, 9]", "render.antialias[1]", "expected"),
        ("antialias = 4", "render.antialias", "expected"),
        ('antialias_shading = "middle"', "render.antialias_shading", "expected one of"),
    ],
)
def test_bad_antialias_keys_are_one_line(tmp_path, render, key, expected):
    path = write_scene(tmp_path, scene_text(scene_object(primitive="sphere")) + f"[render]\n{render}\n")
    with pytest.raises(InputError) as caught:
        scanline.load_scene(path)
    assert caught.value.key == key, caught.value


def test_options_take_m_by_n_each_1_to_8():
    scene = scanline.parse_scene(scene_text("") + "[render]\nantialias = [8, 8]\n")  # 64 samples: the most
    assert scene.antialias == (8, 8)
    assert scanline.RenderOptions(antialias=[2, 3]).antialias == (2, 3)
    for bad in ((9, 7), (0, 1), (True, 2), (2.0, 2), (4,), "4x4"):
        with pytest.raises(InputError) as caught:
            scanline.RenderOptions(antialias=bad)
        assert caught.value.key == "antialias"
    with pytest.raises(InputError):
        scanline.RenderOptions(antialias_shading="middle")


def test_the_command_line_takes_aa(tmp_path, capsys):
    from scanline.cli import main

    path = write_scene(
        tmp_path, scene_text(scene_object(primitive="sphere") + light("point", position=[1.0, 2.0, 3.0]))
    )
    assert main(["render", str(path), "-o", str(tmp_path / "a.png"), "--aa", "4x4", "-q"]) == 0
    assert main(["info", str(path), "--aa", "2x3", "--aa-shading", "centre"]) == 0
    assert "antialiasing 2 x 3" in capsys.readouterr().out
    for bad in ("4", "4x", "ax4", "0x4", "9x9"):
        try:  # a malformed value is argparse's (SystemExit), an out-of-range one the options' (exit status)
            status = main(["render", str(path), "-o", str(tmp_path / "b.png"), "--aa", bad])
        except SystemExit as caught:
            status = caught.code
        assert status == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "--aa" in err, err
    assert not (tmp_path / "b.png").exists()


def _diagonal_pair(shading):
    """A square from (2, 2) to (14, 14) px in two triangles meeting on its diagonal, lit by a
    point light so that its colour varies; its outer edges lie on pixel borders (no pixel there
    is split)."""
    h = SIZE / 2
    points = [[2.0 - h, h - 2.0, 0.0], [14.0 - h, h - 2.0, 0.0], [14.0 - h, h - 14.0, 0.0], [2.0 - h, h - 14.0, 0.0]]
    return polygon_object(points, [[0, 1, 2], [0, 2, 3]], type="open", shading=shading,
                          material={"ka": 0.1, "kd": 0.8}) + light("point", position=[3.0, 2.0, 6.0])  # fmt: skip


@pytest.mark.parametrize("mode", ["centroid", "centre"])
@pytest.mark.parametrize("shading", ["gouraud", "phong"])
def test_a_smooth_mesh_edge_leaves_its_pixels_interior(shading, mode):
    """The diagonal is shared by two faces of one smooth object with the same normals at both
    ends: the shading is continuous across it, so its pixels keep their one sample, bit for bit."""
    plain = _render(_diagonal_pair(shading))
    aa = _render(_diagonal_pair(shading), antialias=(4, 4), antialias_shading=mode)
    assert aa.plan.antialias_smooth
    assert any("not subdivided" in reason for reason in aa.plan.reasons)
    np.testing.assert_array_equal(aa.rgb, plain.rgb)


def test_a_flat_crease_and_per_sample_shading_still_subdivide_the_edge():
    # flat faces: a step in colour across the diagonal; its pixels blend the two faces
    plain = _render(_diagonal_pair("flat"))
    aa = _render(_diagonal_pair("flat"), antialias=(4, 4))
    assert not aa.plan.antialias_smooth
    changed = (aa.rgb != plain.rgb).any(axis=2)
    jj, ii = np.nonzero(changed)
    assert len(jj) >= 8 and (np.abs(jj - ii) <= 1).all()  # along the diagonal only
    # per-sample shading asks for the box filter everywhere: no edge is left out
    per_sample = _render(_diagonal_pair("gouraud"), antialias=(4, 4), antialias_shading="per-sample")
    assert not per_sample.plan.antialias_smooth
    assert any("subdivided too (per-sample shading)" in reason for reason in per_sample.plan.reasons)


def test_smooth_edges_leave_a_sphere_s_silhouette_antialiased_and_its_coverage_exact():
    text = scene_text(scene_object(primitive="sphere", slices=24, stacks=12, scale=1.6, shading="phong")
                      + light("point", position=[1.0, 2.0, 3.0]), width=48, height=40)  # fmt: skip
    scene = scanline.parse_scene(text)
    plain = scanline.render(scene)
    smooth = scanline.render(scene, scanline.RenderOptions(antialias=(4, 4), aovs=("coverage",)))
    every = scanline.render(scene, scanline.RenderOptions(antialias=(4, 4), antialias_shading="per-sample",
                                                          aovs=("coverage",)))  # fmt: skip
    assert smooth.plan.antialias_smooth and not every.plan.antialias_smooth
    # what each sample sees: the same view 4 x 4 times finer (its pixel centres are the samples)
    big = scanline.render(scene, scanline.RenderOptions(width_px=48 * 4, height_px=40 * 4, aovs=("object",)))
    blocks = big.aovs["object"].reshape(40, 4, 48, 4).transpose(0, 2, 1, 3).reshape(40, 48, 16)
    silhouette = (blocks < 0).any(axis=2) & (blocks >= 0).any(axis=2)
    interior = (blocks >= 0).all(axis=2)
    changed = (smooth.rgb != plain.rgb).any(axis=2)
    changed_every = (every.rgb != plain.rgb).any(axis=2)
    # the silhouette blends sphere and background wherever the box filter does visibly (on the
    # unlit side both are black)
    visibly = (np.abs(every.rgb - plain.rgb) > 1e-3).any(axis=2)
    assert silhouette.sum() > 50 and visibly[silhouette].sum() > 30
    assert changed[silhouette & visibly].all()
    # inside it only the vertices' pixels may still be subdivided (four faces meet there, two of
    # them across a corner only): far fewer than the mesh edges' pixels
    assert changed[interior].sum() < 0.3 * changed_every[interior].sum()
    coverage = smooth.aovs["coverage"]
    np.testing.assert_array_equal(coverage, every.aovs["coverage"])  # every sample counted as before
    assert coverage.max() == 16 and (coverage[interior] == 16).all()


def test_smooth_twins_are_the_faces_across_an_edge_with_the_same_normals():
    from scanline.prepare import prepare_scene

    def twins(text):
        return prepare_scene(scanline.parse_scene(text)).corner_twin

    sphere = twins(scene_text(scene_object(primitive="sphere", slices=24, stacks=12, shading="gouraud")))
    assert (sphere >= 0).all()  # a closed smooth mesh: every edge has its twin
    # coarser, a vertex's faces fall on both sides of the crease angle and its corners get
    # other normals in other faces: no twin there (the colour steps across the edge)
    coarse = twins(scene_text(scene_object(primitive="sphere", slices=8, stacks=4, shading="gouraud")))
    assert 0 < (coarse < 0).sum() < len(coarse)
    cube = twins(scene_text(scene_object(primitive="cube", shading="phong")))  # creased at every edge
    assert (cube < 0).all()
    flat = twins(scene_text(scene_object(primitive="sphere", slices=8, stacks=4, shading="flat")))
    assert (flat < 0).all()
    # an edge three faces share has no twin; the fan's other edges keep theirs
    fin = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.5, -1.0, 0.0], [0.5, 0.0, 1.0]]
    three = twins(scene_text(polygon_object(fin, [[0, 1, 2], [1, 0, 3], [1, 0, 4]], type="open", shading="phong")))
    assert three[0] == -1 and three[3] == -1 and three[6] == -1


@pytest.mark.parametrize("seed", range(4))
def test_smooth_edge_flags_mark_an_edge_whose_twin_is_seen_from_the_same_side_this_frame(seed):
    """The compiled flags against the rule written out in NumPy: a whole (unclipped) polygon's
    edge is smooth where its corner has a twin face seen from the same side (not culled: side
    0) that has a polygon this frame; a clipped polygon's edges never are."""
    from types import SimpleNamespace

    from scanline.clip import RasterPolygons
    from scanline.pipeline import smooth_edge_flags

    rng = np.random.default_rng(seed)
    n_faces = 60
    sizes = rng.integers(3, 5, n_faces)
    face_start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    prepared = SimpleNamespace(face_start=face_start, corner_twin=rng.integers(-1, n_faces, face_start[-1]))
    face_side = rng.choice(np.array([-1, 0, 1], np.int8), n_faces, p=[0.2, 0.2, 0.6])
    faces = np.sort(rng.choice(n_faces, 45, replace=False))  # some faces have no polygon this frame
    clipped = rng.random(len(faces)) < 0.25
    counts = np.where(clipped, rng.integers(3, 7, len(faces)), sizes[faces])  # a clipped one: any count
    poly_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    n = poly_start[-1]
    polygons = RasterPolygons(poly_start, faces.astype(np.int64), rng.random(n), rng.random(n), rng.random(n),
                              np.zeros((n, 0)), clipped)  # fmt: skip
    flags = smooth_edge_flags(prepared, face_side, polygons)

    whole = ~clipped & (counts == sizes[faces])
    vertex_poly = np.repeat(np.arange(len(faces)), counts)
    local = np.arange(n) - poly_start[vertex_poly]
    corner = np.where(whole[vertex_poly], face_start[faces[vertex_poly]] + local, 0)
    twin = np.where(whole[vertex_poly], prepared.corner_twin[corner], -1)
    side = face_side[faces[vertex_poly]]
    present = np.isin(np.arange(n_faces), faces)
    at = np.maximum(twin, 0)
    expected = (twin >= 0) & (side != 0) & (side == face_side[at]) & present[at]
    assert 0 < expected.sum() < n  # the case holds both
    np.testing.assert_array_equal(flags, expected.astype(np.float64))
