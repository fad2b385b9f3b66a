"""crosscheck/antialias.py: the area-coverage reference, edge pixels, small objects, claim 8's study."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import scanline
from crosscheck import antialias as study
from crosscheck.claims import settle_claims
from crosscheck.evaluate import Evaluation
from crosscheck.locations import scenes_folder
from tests.scene_text import camera, light, polygon_object

# --- box downsampling --------------------------------------------------------------------------


def test_a_half_covered_block_reads_the_mean_of_its_two_values():
    k = 16
    block = np.full((k, k, 3), 0.25, np.float32)
    block[:, : k // 2] = 0.75  # the left half covered
    np.testing.assert_array_equal(study.downsample(block, k), np.full((1, 1, 3), 0.5, np.float32))


def test_downsampling_is_the_mean_of_each_block():
    rng = np.random.default_rng(10)
    image = rng.random((3 * 4, 5 * 4, 3))
    out = study.downsample(image, 4)
    assert out.shape == (3, 5, 3) and out.dtype == np.float32
    for j in range(3):
        for i in range(5):
            np.testing.assert_allclose(out[j, i], image[4 * j : 4 * j + 4, 4 * i : 4 * i + 4].mean(axis=(0, 1)),
                                       rtol=1e-6)  # fmt: skip


def test_downsampling_refuses_sides_that_are_not_multiples():
    with pytest.raises(ValueError, match="multiples of k = 4"):
        study.downsample(np.zeros((8, 10, 3)), 4)


# --- the reference, on an analytic scene ---------------------------------------------------------

SIDE = 8  # pixels; the view is 2 units high: a pixel is 0.25 units


def _half_covered_scene():
    """A flat quad over columns 0-3 and half of column 4 (its right edge at raster x = 4.5)."""
    edge_x = -1.0 + 4.5 * (2.0 / SIDE)
    text = (
        camera(eye=[0.0, 0.0, 4.0], look_at=[0.0, 0.0, 0.0], projection="parallel", view_height=2.0,
               width=SIDE, height=SIDE, background=[0.1, 0.1, 0.1])
        + polygon_object([[-2.0, -2.0, 0.0], [edge_x, -2.0, 0.0], [edge_x, 2.0, 0.0], [-2.0, 2.0, 0.0]],
                         [[0, 1, 2, 3]], type="open", shading="flat", material={"ka": 0.0, "kd": 0.8, "ks": 0.0})
        + light("directional", direction=[0.0, 0.0, -1.0], intensity=1.0)
    )  # fmt: skip
    return scanline.parse_scene(text)


def test_area_coverage_of_a_half_covered_pixel_is_the_mean(mitsuba, ref_cache):
    scene = _half_covered_scene()
    ref = study.area_coverage(scene, width_px=SIDE, height_px=SIDE, cache=ref_cache)
    assert ref.meta["deterministic"] is True and ref.meta["cached"] is False
    np.testing.assert_allclose(ref.rgb[:, :4], 0.8, atol=1e-6)
    np.testing.assert_allclose(ref.rgb[:, 4], 0.45, atol=1e-6)  # 8 of 16 sample columns covered
    np.testing.assert_allclose(ref.rgb[:, 5:], 0.1, atol=1e-6)
    again = study.area_coverage(scene, width_px=SIDE, height_px=SIDE, cache=ref_cache)
    assert again.meta["cached"] is True
    np.testing.assert_array_equal(again.rgb, ref.rgb)


def test_the_bands_make_the_same_image_as_one_render(mitsuba, ref_cache):
    scene = scanline.load_scene(scenes_folder() / "technique" / "slanted-edges.toml")
    grid = 16
    banded, meta = study.render_area_coverage(scene, technique="phong", width_px=24, height_px=20, grid=grid,
                                              band_pixels=24 * grid * grid * 3)  # fmt: skip
    assert meta["bands"] == 7  # 3 pixel rows a band, the last one 2
    whole, _ = study.render_area_coverage(scene, technique="phong", width_px=24, height_px=20, grid=grid)
    np.testing.assert_allclose(banded, whole, atol=1e-6)


def test_the_cache_key_names_the_grid(mitsuba):
    scene = _half_covered_scene()
    a = study.area_fields(scene, technique="phong", width_px=SIDE, height_px=SIDE, grid=16)
    b = study.area_fields(scene, technique="phong", width_px=SIDE, height_px=SIDE, grid=32)
    assert a["reference"] == "area-coverage" and a != b


# --- edge pixels and small objects ---------------------------------------------------------------


def test_an_edge_pixel_is_one_whose_samples_see_more_than_one_surface():
    k = 4
    fine = np.full((2 * k, 3 * k), -1, np.int32)
    fine[:k, :k] = 0  # pixel (0, 0): object 0 everywhere
    fine[:k, k : 2 * k] = 0
    fine[0, k] = 1  # pixel (1, 0): one sample of another object
    fine[k + 1, 2 * k + 2] = 0  # pixel (2, 1): one sample of object 0 on the background
    expected = np.array([[False, True, False], [False, False, True]])
    np.testing.assert_array_equal(study.edge_mask(fine, k), expected)


def test_small_objects_are_small_faces_over_the_background_alone():
    k = 4
    obj = np.full((2 * k, 4 * k), -1, np.int32)
    face = np.full_like(obj, -1)
    obj[1, 1], face[1, 1] = 0, 0  # face (0, 0): one sample in pixel (0, 0)
    obj[k + 1, 5], face[k + 1, 5] = 0, 1  # face (0, 1): one sample in pixel (1, 1) ...
    obj[k + 2, 6], face[k + 2, 6] = 0, 2  # ... which face (0, 2) shares: neither is alone
    obj[:, 2 * k :], face[:, 2 * k :] = 1, 0  # a large face: 8 pixels of area
    found = study.small_objects({"object": obj, "face": face}, k, small_area_px=2.0)
    assert [list(f) for f in found] == [[0]]
    background = np.array([0.1, 0.1, 0.1])
    rgb = np.broadcast_to(background, (2, 4, 3)).copy()
    assert study.vanished(rgb, background, found) == 1
    rgb[0, 0] = 0.2  # now it shows
    assert study.vanished(rgb, background, found) == 0


# --- claim 8 on synthetic studies ----------------------------------------------------------------


def _row(renderer, setting, ms, edge, vanished=0, **extra):
    return {"renderer": renderer, "setting": setting, "time_ms": ms, "psnr_db": edge + 8.0, "max_abs": 0.5,
            "edge_psnr_db": edge, "edge_max_abs": 0.5, "interior_psnr_db": 90.0, "vanished": vanished, **extra}  # fmt: skip


def _scene(times, edges, lost, *, small=50, spp64_lost=1):
    rows = [
        _row("scanline", study.setting_name(m, n), t, e, v, m=m, n=n, shading="default")
        for (m, n), t, e, v in zip(study.SQUARE, times, edges, lost, strict=True)
    ]
    rows.append(_row("mitsuba", "64 spp", 80.0, 30.0, spp64_lost, spp=64))
    return {"width": 128, "height": 128, "pixels": 128 * 128, "edge_pixels": 2000, "small_objects": small,
            "rows": rows, "unavailable": {}}  # fmt: skip


def _study(**scenes):
    return {"grid": 16, "technique": "phong", "settings": [], "edge_rule": "test", "scenes": scenes}


GOOD = {
    "technique/slanted-edges": _scene([1.0, 2.0, 3.0, 8.0], [12.0, 21.0, 30.0, 39.0], [0, 0, 0, 0], small=0),
    "technique/slivers": _scene([0.5, 1.0, 1.7, 4.4], [11.0, 16.0, 25.0, 34.0], [44, 20, 14, 1]),
}


def test_claim_8_is_confirmed_when_edges_smooth_small_objects_survive_and_cost_grows():
    text, verdict = study.settle(_study(**GOOD))
    assert verdict == "confirmed"
    assert "4x4 30.0 dB" in text and "8x8 loses 1" in text and "x8.00" in text


@pytest.mark.parametrize(
    ("scene", "what", "value"),
    [
        ("technique/slanted-edges", "edge", [12.0, 21.0, 20.0, 39.0]),  # 4x4 no smoother than 2x2
        ("technique/slanted-edges", "edge", [12.0, 14.0, 16.0, 39.0]),  # 4x4 less than 6 dB above 1x1
        ("technique/slivers", "lost", [44, 20, 20, 1]),  # 4x4 saves no more than 2x2
        ("technique/slivers", "lost", [44, 20, 14, 3]),  # 8x8 loses more than Mitsuba at 64 spp
        ("technique/slivers", "time", [0.5, 1.0, 1.02, 4.4]),  # 4x4 costs what 2x2 does
    ],
)
def test_claim_8_is_refuted_when_one_part_fails(scene, what, value):
    broken = copy.deepcopy(GOOD)
    rows = [r for r in broken[scene]["rows"] if r["renderer"] == "scanline"]
    key = {"edge": "edge_psnr_db", "lost": "vanished", "time": "time_ms"}[what]
    for r, v in zip(rows, value, strict=True):
        r[key] = v
    assert study.settle(_study(**broken))[1] == "refuted"


def test_claim_8_waits_for_antialiasing_and_for_its_scenes():
    assert study.settle({}) is None
    aliased = copy.deepcopy(GOOD)
    for s in aliased.values():
        s["rows"] = [r for r in s["rows"] if r["setting"] == "1x1"]
    assert study.settle(_study(**aliased)) is None  # no antialiased render: nothing to settle
    text, verdict = study.settle(_study(**{"technique/slanted-edges": GOOD["technique/slanted-edges"]}))
    assert verdict == "not yet testable" and "slivers" in text


def test_claim_8_is_read_from_the_evaluation():
    ev = Evaluation(rows=[], scenes={}, quick=True, antialias=_study(**GOOD))
    claim = next(c for c in settle_claims(ev) if c["id"] == 8)
    assert claim["verdict"] == "confirmed" and "slanted-edge chart" in claim["measured"]


def test_the_section_has_a_row_per_renderer_and_setting_and_the_plot(tmp_path):
    section = study.section(_study(**GOOD), images=tmp_path)
    table = section.blocks[1]
    assert len(table.rows) == sum(len(s["rows"]) for s in GOOD.values())
    assert (tmp_path / study.PLOT_NAME).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert study.section({}) is None


# --- the study, quick, with the real renderers ---------------------------------------------------


@pytest.fixture(scope="module")
def quick_study(mitsuba, tmp_path_factory):
    scenes = {sid: scanline.load_scene(scenes_folder() / f"{sid}.toml")
              for sid in ("technique/slanted-edges", "technique/slivers")}  # fmt: skip
    return study.antialias_study(scenes, quick=True, cache=tmp_path_factory.mktemp("aa-refs"))


def _pick(s, renderer, setting):
    return next(r for r in s["rows"] if r["renderer"] == renderer and r["setting"] == setting)


def test_one_sample_per_pixel_is_the_centred_reference(quick_study):
    for s in quick_study["scenes"].values():
        centred, ours = _pick(s, "mitsuba one centred ray", "1 ray"), _pick(s, "scanline", "1x1")
        assert abs(ours["edge_psnr_db"] - centred["edge_psnr_db"]) < 0.05
        assert ours["interior_psnr_db"] > 60.0  # flat, constant colour: only the edges differ


def test_every_larger_grid_is_closer_on_the_edges(quick_study):
    for sid, s in quick_study["scenes"].items():
        edge = [_pick(s, "scanline", study.setting_name(m, n))["edge_psnr_db"] for m, n in study.SQUARE]
        assert all(b > a + 3.0 for a, b in zip(edge, edge[1:], strict=False)), (sid, edge)
        between = _pick(s, "scanline", "4x2")["edge_psnr_db"]
        assert edge[1] < between < edge[2], (sid, between)


def test_subpixels_save_small_objects(quick_study):
    s = quick_study["scenes"]["technique/slivers"]
    assert s["small_objects"] >= 40
    lost = [_pick(s, "scanline", study.setting_name(m, n))["vanished"] for m, n in study.SQUARE]
    assert lost[0] > lost[2] > lost[3], lost
    assert study.settle(quick_study) is not None


def test_llvmpipe_refuses_more_samples_than_its_context_offers():
    from benchmarks.peers import PeerUnavailable, llvmpipe
    from tests.conftest import unavailable

    try:
        llvmpipe.use_threads(1)
        ctx = llvmpipe.create_context()
    except PeerUnavailable as error:
        unavailable(f"Mesa llvmpipe through EGL cannot run here: {error}. `make setup` installs it")
    offered = ctx.max_samples
    ctx.release()
    if offered >= max(study.MSAA):
        pytest.skip(f"this context offers {offered} samples: every MSAA setting of the study runs")
    with pytest.raises(PeerUnavailable, match=f"at most {offered} samples"):
        llvmpipe.LlvmpipeRenderer(_half_covered_scene(), msaa=max(study.MSAA), threads=1)


def test_the_command_line_refuses_a_missing_file_and_a_scene_outside_the_study(capsys, tmp_path):
    assert study.main([str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing.toml" in err
    assert study.main([str(scenes_folder() / "technique" / "concave-l.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "expected one of the study's scenes" in err and "technique/concave-l" in err


# --- the benchmark suite's own arithmetic --------------------------------------------------------


def test_the_bench_supersample_downsamples_m_columns_by_n_rows():
    from benchmarks.suites import box_downsample

    image = np.zeros((2 * 3, 4 * 5, 3), np.float32)  # n = 2 rows, m = 4 columns of a 5 x 3 image
    image[0, :4] = 1.0  # the top row of pixel (0, 0)'s 4 x 2 block: half its samples
    out = box_downsample(image, 4, 2)
    assert out.shape == (3, 5, 3)
    np.testing.assert_array_equal(out[0, 0], 0.5)
    assert np.count_nonzero(out) == 3  # that pixel's three channels, no other


def test_the_bench_targets_are_met_or_not_from_the_numbers():
    from benchmarks.suites import AA_COST_TARGET, antialias_targets

    case = {"ms": {"4x4 adaptive": 12.0}, "ratio_to_aliased": {"4x4 adaptive": 2.4}, "llvmpipe_msaa4_ms": 10.0}
    out = {
        "cases": {"400x400": case},
        "error_400": {"scanline 4x4": {"edge_psnr_db": 33.0}, "llvmpipe 4x MSAA": {"edge_psnr_db": 27.0}},
        "peak_rss_8x8_7680x4320_mib": 2100.0,
    }
    targets = antialias_targets(out)
    assert targets["4x4 adaptive / aliased, 400x400"]["met"] is (2.4 <= AA_COST_TARGET)
    assert targets["4x4 adaptive ms / llvmpipe 4x MSAA ms, 400x400"]["met"] is False
    assert targets["edge PSNR 4x4 adaptive - 4x MSAA (dB), 400x400"]["met"] is True
    assert targets["peak RSS MiB, 8x8 at 7680x4320"]["met"] is False


def test_the_cost_slope_is_0_for_free_subpixels_and_1_for_proportional_ones():
    assert study.cost_slope([2.0, 2.0, 2.0, 2.0]) == pytest.approx(0.0, abs=1e-12)
    assert study.cost_slope([float(m * n) for m, n in study.SQUARE]) == pytest.approx(1.0)


def test_claims_1_2_and_6_leave_antialiased_scenes_to_claim_8():
    """Their references have one ray per pixel; spheres-aa's 4x4 edges would be scored as errors."""
    from crosscheck import claims
    from crosscheck.evaluate import Row

    aa_scene = scanline.load_scene(scenes_folder() / "thesis" / "spheres-aa.toml")
    assert not claims._one_sample(aa_scene)
    assert claims._one_sample(scanline.load_scene(scenes_folder() / "thesis" / "spheres.toml"))
    sid = "thesis/spheres-aa"
    cube = "technique/cube-point"  # a planar one-sample scene: claim 1 then needs only a curved one
    rows = [Row(name, t, kind, 64, 64, 40.0, 0.99, 0.1, 0.4, 0.1, 1.0, 2.0, interior_psnr_db=45.0)
            for name in (sid, cube) for t in ("flat", "gouraud", "phong")
            for kind in ("same-mesh", "true-surface")]  # fmt: skip
    scenes = {sid: aa_scene, cube: scanline.load_scene(scenes_folder() / f"{cube}.toml")}
    ev = Evaluation(rows=rows, scenes=scenes, quick=True,
                    raytraced={sid: {"metrics": {"psnr_db": 48.0}, "mitsuba_ms": 3.0}},
                    timing={"speed": {sid: {"scanline_ms": 6.5, "mitsuba_ms": 11.0, "width": 64, "height": 64}}})  # fmt: skip
    verdicts = {c["id"]: c["verdict"] for c in settle_claims(ev)}
    assert verdicts[1] == verdicts[2] == verdicts[6] == "not yet testable"
