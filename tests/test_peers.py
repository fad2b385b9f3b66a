"""The benchmark peers: the llvmpipe renderer implements our camera and illumination model.

Analytic scenes whose answer is known in closed form, as for the scanline renderer: what the
peer draws must be what CONVENTIONS.md says, or the timing comparison compares different
work. ``make setup`` installs what the llvmpipe and Mitsuba peers need (moderngl, Mesa's EGL,
Mitsuba's ``llvm_ad_rgb`` variant); where one is missing its tests skip with the reason, and
under ``CI=true`` they fail instead, so that CI never passes without them. pyrender is a
timing-only peer (``make bench`` installs it): its test skips without it, in CI too.

Tolerance model (max abs, linear RGB): llvmpipe computes in float32, ours in float64;
analytic values are checked to 1e-3 (the issue's bound), equalities between techniques to
1e-5; llvmpipe against the scanline renderer on triangle meshes to 1e-4 on all but 0.2% of
the pixels (samples within float32 of an edge or of a hard light boundary may flip).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from benchmarks.peers import PeerUnavailable, llvmpipe, mitsuba_peer, run_peer
from scanline.scene import parse_scene
from tests.conftest import unavailable
from tests.scene_text import camera, light, scene_object, table, write_scene


def _require_llvmpipe() -> None:
    """Make and drop one llvmpipe context, or give up (skip; under ``CI=true`` fail)."""
    try:
        llvmpipe.use_threads()
        ctx = llvmpipe.create_context()  # PeerUnavailable without moderngl too
    except PeerUnavailable as error:
        unavailable(f"Mesa llvmpipe through EGL cannot run here: {error}. `make setup` installs it")
    ctx.release()


@pytest.fixture(scope="module")
def gl_available():
    _require_llvmpipe()


def test_without_egl_ci_fails_instead_of_skipping(monkeypatch):
    def no_egl():
        raise PeerUnavailable("cannot create a headless EGL context (no libEGL here)")

    monkeypatch.setattr(llvmpipe, "create_context", no_egl)
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="cannot run here"):
        _require_llvmpipe()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="cannot run here"):
        _require_llvmpipe()


def _camera(*, projection: str = "perspective", width: int = 64, height: int = 48) -> str:
    """On the +z axis at distance 3 looking at the origin: fov 40 degrees or view height 2."""
    return camera(
        eye=[0.0, 0.0, 3.0], look_at=[0.0, 0.0, 0.0], projection=projection, fov=40.0, view_height=2.0,
        width=width, height=height,
    )  # fmt: skip


def _scene(body: str, *, camera: str | None = None):
    return parse_scene((camera or _camera()) + body)


def _render(scene, **options) -> np.ndarray:
    renderer = llvmpipe.LlvmpipeRenderer(scene, **options)
    try:
        return renderer.render()
    finally:
        renderer.release()


def _quad(*, divisions: int, shading: str) -> str:
    """A 2 x 2 quad through the origin facing +z (the plane primitive faces +y)."""
    return scene_object(
        primitive="plane", divisions=divisions, rotate=[90.0, 0.0, 0.0], scale=2.0, shading=shading,
        material={"ka": 0.0, "kd": 0.8, "ks": 0.0},
    )  # fmt: skip


# travels at 60 degrees to the quad's normal: L = (sin 60, 0, cos 60), N.L = cos 60
_SUN_60 = light(
    "directional", direction=[-math.sin(math.radians(60.0)), 0.0, -math.cos(math.radians(60.0))], intensity=1.5
)
# ambient light only: a surface reads its ka
_AMBIENT_1 = light("ambient", intensity=1.0)


def _plane(*, scale: float, translate: list[float], ka: float, kd: float) -> str:
    """The plane primitive turned to face +z, ``scale`` wide, moved by ``translate``."""
    return scene_object(
        primitive="plane", rotate=[90.0, 0.0, 0.0], scale=scale, translate=translate, material={"ka": ka, "kd": kd}
    )


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("interpolation", ["screen", "noperspective", "perspective"])
def test_lambertian_quad_at_60_degrees(gl_available, shading, interpolation):
    scene = _scene(_quad(divisions=1, shading=shading) + _SUN_60)
    rgb = _render(scene, interpolation=interpolation)
    # the quad spans +-1 at distance 3 with a 40-degree fov: well inside the central rows
    centre = rgb[14:34, 22:42]
    np.testing.assert_allclose(centre, 1.5 * 0.8 * math.cos(math.radians(60.0)), atol=1e-3)
    # outside it: the background
    assert np.all(rgb[:, :2] == 0.0) and np.all(rgb[:2, :] == 0.0)


@pytest.mark.parametrize("shading", ["flat", "phong"])
def test_point_light_linear_law_at_the_foot_point(gl_available, shading):
    # light on the quad's axis at d = 2 with att = 1/(k d), k = 0.5: I = Ip kd / (k d)
    scene = _scene(
        _quad(divisions=1, shading=shading)
        + light("point", position=[0.0, 0.0, 2.0], intensity=1.0, attenuation=[0.0, 0.5, 0.0]),
        camera=_camera(width=41, height=41),
    )
    rgb = _render(scene)
    foot = 0.8 / (0.5 * 2.0)
    # pixel (20, 20) has its centre on the view axis, which meets the quad at the foot point
    np.testing.assert_allclose(rgb[20, 20], foot, atol=1e-3)
    if shading == "flat":
        # one evaluation at the barycentre, which is the foot point: the whole quad reads it
        np.testing.assert_allclose(rgb[8:33, 8:33], foot, atol=1e-5)
    else:
        assert np.all(rgb[8, 8] < foot - 0.1)  # farther and slanted: darker


@pytest.mark.parametrize("projection", ["perspective", "parallel"])
def test_a_quad_in_the_top_left_quadrant_appears_top_left(gl_available, projection):
    scene = _scene(
        _plane(scale=0.4, translate=[-0.5, 0.5, 0.0], ka=1.0, kd=0.0) + _AMBIENT_1,
        camera=_camera(projection=projection),
    )
    rgb = _render(scene)
    covered = rgb[..., 0] > 0.5
    rows, cols = np.nonzero(covered)
    assert len(rows) > 20
    assert rows.max() < 24 and cols.max() < 32  # only in the top-left quadrant
    np.testing.assert_allclose(rgb[covered], 1.0, atol=1e-6)


def test_gouraud_equals_flat_on_a_planar_face_under_a_directional_light(gl_available):
    images = [_render(_scene(_quad(divisions=4, shading=shading) + _SUN_60)) for shading in ("flat", "gouraud")]
    assert np.count_nonzero(images[0][..., 0]) > 500
    np.testing.assert_allclose(images[1], images[0], atol=1e-5)


def test_back_faces_of_closed_objects_are_culled_open_ones_lit_from_behind(gl_available):
    # the quad faces away from the eye; lit from the eye's side
    def body(kind: str) -> str:
        return scene_object(
            primitive="plane", rotate=[-90.0, 0.0, 0.0], scale=2.0, type=kind, material={"ka": 0.0, "kd": 0.5}
        ) + light("directional", direction=[0.0, 0.0, -1.0], intensity=1.0)

    closed = _render(_scene(body("closed")))
    opened = _render(_scene(body("open")))
    assert np.all(closed == 0.0)
    np.testing.assert_allclose(opened[14:34, 22:42], 0.5, atol=1e-5)


def test_msaa_resolves_a_vertical_edge_to_partial_coverage(gl_available):
    # a white half-plane whose edge x = 0 runs through the centre column of pixels
    scene = _scene(
        _plane(scale=4.0, translate=[-2.0, 0.0, 0.0], ka=1.0, kd=0.0) + _AMBIENT_1,
        camera=_camera(projection="parallel", width=33, height=33),
    )
    single = _render(scene)
    multi = _render(scene, msaa=4)
    assert set(np.unique(single[16, :, 0])) <= {0.0, 1.0}
    # the centre column is cut in half: 4x MSAA's samples split 2 and 2
    np.testing.assert_allclose(multi[16, 16], 0.5, atol=1e-6)
    np.testing.assert_allclose(multi[16, :16], 1.0, atol=1e-6)
    np.testing.assert_allclose(multi[16, 17:], 0.0, atol=1e-6)


def test_the_renderer_reports_what_ran(gl_available):
    scene = _scene(_quad(divisions=1, shading="phong") + _SUN_60)
    renderer = llvmpipe.LlvmpipeRenderer(scene, 32, 16, msaa=4)
    try:
        info = renderer.info()
        assert "llvmpipe" in info["gl_renderer"]
        assert info["interpolation"] == "screen" and info["msaa"] == 4
        assert info["lp_num_threads"] >= 1
        assert set(info["setup"]) >= {"context_s", "compile_s", "upload_s", "first_frame_s"}
        times = renderer.time_frames(repeats=3, warmup=1)
        assert len(times.seconds) == 3 and times.median > 0.0
        assert renderer.render().shape == (16, 32, 3)
    finally:
        renderer.release()


@pytest.fixture(scope="module")
def mitsuba_available():
    try:
        mitsuba_peer.load_mitsuba()
    except (ImportError, PeerUnavailable) as error:
        unavailable(f"Mitsuba 3 (llvm_ad_rgb) cannot run here: {error}. `make setup` installs it")


def test_mitsuba_peer_renders_the_lambertian_quad_at_every_spp(mitsuba_available):
    scene = _scene(_quad(divisions=1, shading="phong") + _SUN_60)
    peer = mitsuba_peer.MitsubaPeer(scene, 32, 24)
    expected = 1.5 * 0.8 * math.cos(math.radians(60.0))
    for spp in (1, 4):
        rgb = peer.render(spp, seed=3)
        assert rgb.shape == (24, 32, 3) and rgb.dtype == np.float32
        np.testing.assert_allclose(rgb[8:16, 12:20], expected, atol=1e-3)
    times = peer.time_spp(4, repeats=2, warmup=0)
    assert len(times.seconds) == 2 and times.median > 0.0
    info = peer.info()
    assert info["variant"] == "llvm_ad_rgb" and set(info["first_render_s"]) == {"1", "4"}


@pytest.fixture(scope="module")
def pyrender_available():
    try:
        import pyrender  # noqa: F401  (installed by make setup: the test extra)
    except ImportError as error:
        unavailable(f"could not import 'pyrender': {error}")
    from benchmarks.peers import pyrender_peer

    try:
        pyrender_peer._pyrender().OffscreenRenderer(8, 8).delete()
    except Exception as error:  # PyOpenGL finds no EGL display here
        unavailable(f"pyrender cannot render headless here ({error})")


def test_pyrender_peer_draws_our_geometry_the_right_way_up(pyrender_available):
    from benchmarks.peers import pyrender_peer

    scene = _scene(_plane(scale=0.4, translate=[-0.5, 0.5, 0.0], ka=1.0, kd=1.0) + _AMBIENT_1)
    renderer = pyrender_peer.PyrenderRenderer(scene)
    try:
        rgb = renderer.render()
        assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8
        rows, cols = np.nonzero(rgb[..., 0] > 0)
        assert len(rows) > 20 and rows.max() < 24 and cols.max() < 32  # top-left quadrant
        assert renderer.time_frames(repeats=2, warmup=0).median > 0.0
    finally:
        renderer.release()


def test_run_peer_times_a_scene_in_its_own_process(gl_available, tmp_path):
    path = write_scene(tmp_path, _camera() + _quad(divisions=1, shading="gouraud") + _SUN_60, "quad.toml")
    image = tmp_path / "quad.npy"
    record = run_peer(
        "llvmpipe", str(path), "--width", "32", "--height", "24", "--repeats", "3",
        "--warmup", "1", "--image", str(image),
    )  # fmt: skip
    assert record["peer"] == "llvmpipe" and record["width"] == 32
    assert record["frame"]["repeats"] == 3 and record["frame"]["median_s"] > 0.0
    assert record["machine"]["cpu_count"] >= 1
    assert np.load(image).shape == (24, 32, 3)


def test_a_peer_table_cell_interleaves_rounds_and_reports_the_ratio_spread(gl_available, tmp_path):
    from benchmarks import suites

    scene = suites.scanline.load_scene(suites.TIMING_SPHERE)
    row = suites.peer_cell(suites.TIMING_SPHERE, scene, width=48, height=32, shading="phong", frames=2, rounds=3,
                           image=tmp_path / "cell.npy")  # fmt: skip
    assert row["rounds"] == 3 and row["faces"] == scene.face_count
    assert row["ratio_min"] <= row["ratio_scanline_over_llvmpipe"] <= row["ratio_max"]
    assert row["scanline_ms"] > 0 and row["llvmpipe_ms"] > 0 and row["psnr_db_vs_llvmpipe"] > 30
    assert {"total", "scan"} <= row["stages_ms"].keys()


def test_the_million_face_peer_scenes_have_the_faces_they_are_named_for(tmp_path):
    from benchmarks import suites

    counts = {p.stem: suites.scanline.load_scene(p).face_count for p in suites._million_face_scenes(tmp_path)}
    assert counts == {"sphere-998k-triangles": 500_000, "sphere-1m": 1_000_000, "terrain-1m": 1_000_000}


def _triangle_obj(path: Path, mesh) -> None:
    """Write a mesh as a Wavefront OBJ of triangles (fans of its faces)."""
    lines = [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in mesh.points]
    for face in mesh.faces():
        corners = [int(i) + 1 for i in face]
        for k in range(1, len(corners) - 1):
            lines.append(f"f {corners[0]} {corners[k]} {corners[k + 1]}")
    path.write_text("\n".join(lines) + "\n")


def _every_light(*, shading: str, specular: str) -> str:
    """A sphere over a floor (the OBJ files of the test) under one light of every kind."""
    return (
        table("[render]", specular=specular)
        + scene_object(
            mesh="sphere.obj", shading=shading, material={"ka": [0.2, 0.1, 0.1], "kd": [0.6, 0.4, 0.3], "ks": 0.5, "n": 20.0}
        )
        + scene_object(
            mesh="floor.obj", scale=[3.0, 1.0, 3.0], translate=[0.0, -0.5, 0.0], shading=shading, type="open",
            material={"ka": 0.1, "kd": 0.5, "ks": 0.2, "n": 5.0},
        )
        + light("ambient", intensity=0.2)
        + light("point", position=[1.5, 1.5, 1.0], intensity=0.8, attenuation=[0.5, 0.5, 0.1])
        + light("directional", direction=[0.3, -1.0, -0.4], intensity=[0.3, 0.3, 0.5])
        + light(
            "spot", position=[-1.0, 2.0, 1.0], direction=[0.4, -1.0, -0.4], intensity=1.2, exponent=4.0, cutoff=25.0,
            flaps={"x": [-0.8, 10.0]},
        )
    )  # fmt: skip


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("specular", ["blinn", "phong"])
@pytest.mark.parametrize("projection", ["perspective", "parallel"])
def test_llvmpipe_matches_the_scanline_renderer_on_triangles_under_every_light(
    gl_available, tmp_path, shading, specular, projection
):
    # On triangles both interpolate the same way (screen-space barycentric), so every
    # pixel agrees to float32 precision except samples within float32 of an edge or of a
    # hard light boundary (Warn cone, flaps): allowed on at most 0.2% of the pixels.
    import scanline
    from scanline import primitives

    _triangle_obj(tmp_path / "sphere.obj", primitives.sphere(24, 12))
    _triangle_obj(tmp_path / "floor.obj", primitives.plane(6))
    view = camera(
        eye=[0.6, 1.2, 3.0], look_at=[0.0, -0.1, 0.0], projection=projection, fov=40.0, view_height=2.4,
        width=96, height=80, background=[0.05, 0.05, 0.1],
    )  # fmt: skip
    path = write_scene(tmp_path, view + _every_light(shading=shading, specular=specular))
    scene = scanline.load_scene(path)
    ours = scanline.render(scene).rgb
    peer = _render(scene)
    error = np.abs(peer - ours).max(axis=-1)
    if np.mean(error > 1e-4) > 0.002 or np.median(error) >= 1e-6:
        # the evidence: both images and the difference, linear float32
        for name, image in (("scanline", ours), ("llvmpipe", peer), ("difference", error)):
            np.save(tmp_path / f"{name}.npy", image)
        pytest.fail(
            f"{np.mean(error > 1e-4):.2%} of pixels differ by more than 1e-4 (max "
            f"{error.max():.3g}, median {np.median(error):.3g}); images in {tmp_path}"
        )
