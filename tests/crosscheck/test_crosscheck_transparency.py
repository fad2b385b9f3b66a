"""Transparency in the Mitsuba references: closed-form oracles (issue 11).

``thesis_direct`` walks the layers with the BSDF's deterministic null transmission and blends
them as CONVENTIONS.md says (``I_n = (1 - kt_n) R_n + kt_n I_(n-1)``; Kay-Greenberg against the
camera's view axis); ``thesis_physical`` attenuates by Beer-Lambert along the path through a
closed shell. The scenes are lit by ambient light only, under a parallel camera, so every
layer's colour (``Ia * ka``) and every path length is known exactly. Also: claims 4 and 5
follow their criteria on synthetic measurements.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scanline.scene import parse_scene
from tests.scene_text import camera, light, polygon_object, scene_object

SIZE = 16
AMBIENT = np.array([0.8, 0.6, 0.4])
BACKGROUND = np.array([0.1, 0.2, 0.3])
PARALLEL = camera(
    eye=[0.0, 0.0, 4.0], look_at=[0.0, 0.0, 0.0], projection="parallel", view_height=3.0, width=SIZE,
    height=SIZE, background=BACKGROUND.tolist(),
)  # fmt: skip


def quad(z: float, half: float = 1.0, **material) -> str:
    corners = [[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]]
    return polygon_object(corners, [[0, 1, 2, 3]], type="open", shading="flat", material={"kd": 0.0, **material})


def scene_of(body: str):
    # the directional light reflects nothing (kd = ks = 0 unless a test says otherwise); Mitsuba
    # needs one light that it can sample
    lights = light("ambient", intensity=AMBIENT.tolist()) + light("directional", direction=[0.0, 0.0, -1.0])
    return parse_scene(PARALLEL + body + lights)


def same_mesh(scene, technique="flat") -> np.ndarray:
    from crosscheck import to_mitsuba as tm

    return tm.render(tm.mitsuba_scene(scene, reference="same-mesh", shading=technique))


def centre(rgb) -> np.ndarray:
    return rgb[SIZE // 2, SIZE // 2].astype(np.float64)


# --- thesis_direct: the layer walk ------------------------------------------------------------------


def test_one_transparent_quad_over_an_opaque_one_is_the_blend_formula(mitsuba):
    kt = np.array([0.25, 0.5, 0.75])
    ka_front, ka_back = np.array([0.5, 0.2, 0.1]), np.array([1.0, 0.9, 0.3])
    scene = scene_of(quad(-1.0, 1.4, ka=ka_back.tolist()) + quad(0.5, ka=ka_front.tolist(), kt=kt.tolist()))
    expected = (1 - kt) * AMBIENT * ka_front + kt * AMBIENT * ka_back
    np.testing.assert_allclose(centre(same_mesh(scene)), expected, atol=2e-6)  # float32


def test_three_layers_over_the_background_composite_in_depth_order(mitsuba):
    layers = [(0.5, [0.0, 0.0, 1.0], 0.7), (-0.5, [1.0, 0.0, 0.0], 0.3), (0.0, [0.0, 1.0, 0.0], 0.5)]
    scene = scene_of("".join(quad(z, ka=ka, kt=kt) for z, ka, kt in layers))
    expected = BACKGROUND
    for _, ka, kt in sorted(layers):  # back (z = -0.5) to front
        expected = (1 - kt) * AMBIENT * np.array(ka) + kt * expected
    np.testing.assert_allclose(centre(same_mesh(scene)), expected, atol=2e-6)


def test_the_walk_stops_at_the_nearest_opaque_layer(mitsuba):
    body = quad(-0.8, ka=[0.0, 1.0, 0.0], kt=0.5) + quad(-0.2, 1.2, ka=0.6) + quad(0.4, ka=[1.0, 0.0, 0.0], kt=0.5)
    expected = 0.5 * AMBIENT * np.array([1.0, 0.0, 0.0]) + 0.5 * AMBIENT * 0.6
    np.testing.assert_allclose(centre(same_mesh(scene_of(body))), expected, atol=2e-6)


def test_kay_greenberg_facing_the_view_axis_is_kt_max(mitsuba):
    material = {"ka": 0.5, "transparency": "kay-greenberg", "kt_min": 0.1, "kt_max": [0.9, 0.6, 0.3], "kt_power": 3.0}
    rgb = same_mesh(scene_of(quad(0.0, **material)))
    kt = np.array([0.9, 0.6, 0.3])  # Nz = 1: 1 - (1 - 1)^p = 1
    np.testing.assert_allclose(centre(rgb), (1 - kt) * AMBIENT * 0.5 + kt * BACKGROUND, atol=2e-6)


@pytest.mark.parametrize("tilt_deg", [30.0, 60.0, 80.0])
def test_kay_greenberg_on_a_tilted_quad_follows_the_formula(mitsuba, tilt_deg):
    """The slant is against the camera's view axis: |Nz| = cos(tilt) for a quad tilted about x."""
    kt_min, kt_max, p = 0.1, 0.9, 2.0
    t = math.radians(tilt_deg)
    corners = [[-1.0, -math.cos(t), math.sin(t)], [1.0, -math.cos(t), math.sin(t)],
               [1.0, math.cos(t), -math.sin(t)], [-1.0, math.cos(t), -math.sin(t)]]  # fmt: skip
    material = {"kd": 0.0, "ka": 0.5, "transparency": "kay-greenberg", "kt_min": kt_min, "kt_max": kt_max,
                "kt_power": p}  # fmt: skip
    scene = scene_of(polygon_object(corners, [[0, 1, 2, 3]], type="open", shading="flat", material=material))
    kt = (kt_max - kt_min) * (1 - (1 - math.cos(t)) ** p) + kt_min
    np.testing.assert_allclose(centre(same_mesh(scene)), (1 - kt) * AMBIENT * 0.5 + kt * BACKGROUND, atol=3e-6)


def test_a_transparent_closed_object_shows_its_back_face_and_an_opaque_one_culls_it(mitsuba):
    """A transparent cube is two layers (front and back faces) over the background; opaque, one."""
    cube = {"primitive": "cube", "scale": 1.0, "shading": "flat"}
    glass = scene_of(scene_object(**cube, material={"kd": 0.0, "ka": 0.5, "kt": 0.4}))
    kt = 0.4
    one_layer = (1 - kt) * AMBIENT * 0.5
    expected = one_layer + kt * (one_layer + kt * BACKGROUND)
    np.testing.assert_allclose(centre(same_mesh(glass)), expected, atol=2e-6)
    opaque = scene_of(scene_object(**cube, material={"kd": 0.0, "ka": 0.5}))
    np.testing.assert_allclose(centre(same_mesh(opaque)), AMBIENT * 0.5, atol=2e-6)


def test_the_walk_matches_the_scanline_renderer_on_a_lit_sphere(mitsuba):
    """Phong on a lit Kay-Greenberg sphere, parallel view: the two interpolations coincide."""
    import scanline

    body = scene_object(
        primitive="sphere", slices=24, stacks=12, scale=2.0, shading="phong",
        material={"ka": 0.2, "kd": [0.6, 0.4, 0.2], "ks": 0.5, "n": 20.0, "transparency": "kay-greenberg",
                  "kt_min": 0.1, "kt_max": 0.8, "kt_power": 2.0},
    ) + light("point", position=[2.0, 2.0, 4.0], intensity=3.0, attenuation=[0.0, 1.0, 0.0])  # fmt: skip
    scene = scene_of(body)
    ours = scanline.render(scene, scanline.RenderOptions(shading="phong")).rgb
    np.testing.assert_allclose(same_mesh(scene, "phong"), ours, atol=2e-4)


# --- thesis_physical: Beer-Lambert ------------------------------------------------------------------


@pytest.mark.parametrize("wall", ["solid", "hollow"])
def test_the_physical_reference_is_beer_lambert_through_a_slab(mitsuba, wall):
    """A box ``d`` deep seen head on: the path through it is ``d`` (solid) or its two walls,
    ``d * WALL`` (hollow: the inner box is the outer scaled by ``1 - WALL``)."""
    from crosscheck import physical

    depth, ka = 0.8, np.array([0.5, 0.4, 0.2])
    body = scene_object(primitive="cube", scale=[2.0, 2.0, depth], shading="flat",
                        material={"kd": 0.3, "ka": ka.tolist(), "kt": 0.5})  # fmt: skip
    scene = scene_of(body)
    rgb = physical.physical_reference(scene, width=SIZE, height=SIZE, wall=wall)
    path = depth if wall == "solid" else depth * physical.WALL
    tau = np.exp(-np.array(physical.GLASS_SIGMA) * path)
    glow = AMBIENT * ka  # the medium's own radiance: the ambient colour (kd is dropped: index matched)
    # float32: sigma read back as -log(exp(-sigma)), each crossing's ray offset; the hollow box's
    # 0.08 path through four surfaces comes out 2.5e-4 short (0.3%), measured
    atol = 5e-5 if wall == "solid" else 2e-4
    np.testing.assert_allclose(centre(rgb), (1 - tau) * glow + tau * BACKGROUND, rtol=0, atol=atol)


def test_the_physical_reference_of_a_solid_sphere_follows_the_chord(mitsuba):
    """A finely tessellated solid ball: at distance ``r`` from the centre of the disk the path
    is the chord ``2 sqrt(R^2 - r^2)`` (to the tessellation's error)."""
    from crosscheck import physical

    radius = 1.2
    body = scene_object(primitive="sphere", slices=256, stacks=128, scale=2 * radius, shading="phong",
                        material={"kd": 0.0, "ka": 0.0, "kt": 0.5})  # fmt: skip
    scene = scene_of(body)
    rgb = physical.physical_reference(scene, width=SIZE, height=SIZE, wall="solid").astype(np.float64)
    pixel = 3.0 / SIZE
    for col in (8, 10, 12):
        r = abs((col + 0.5) * pixel - 1.5)
        chord = 2 * math.sqrt(radius**2 - r**2 - (0.5 * pixel) ** 2)  # the row's centre is half a pixel off
        expected = np.exp(-np.array(physical.GLASS_SIGMA) * chord) * BACKGROUND
        np.testing.assert_allclose(rgb[SIZE // 2, col], expected, rtol=2e-3)


# --- claims 4 and 5 on synthetic measurements ---------------------------------------------------


def _verdict(ev, claim: int) -> dict:
    from crosscheck.claims import settle_claims

    return next(c for c in settle_claims(ev) if c["id"] == claim)


def _evaluation(**fields):
    from crosscheck.evaluate import Evaluation

    return Evaluation([], {}, False, **fields)


@pytest.mark.parametrize(
    ("ratios", "verdict"),
    [((1.7, 1.6, 1.8), "confirmed"), ((2.1, 2.2, 2.05), "refuted"), ((1.1, 1.2, 1.7), "refuted")],
)
def test_claim_4_bounds_the_transparency_overhead(ratios, verdict):
    study = {"scene": "thesis/timing-sphere"}
    for t, r in zip(("flat", "gouraud", "phong"), ratios, strict=True):
        study[t] = {"opaque_ms": 2.0, "transparent_ms": 2.0 * r, "ratio": r}
    found = _verdict(_evaluation(timing={"transparency": study}), 4)
    assert found["verdict"] == verdict
    assert f"x{ratios[0]:.2f}" in found["measured"]
    assert _verdict(_evaluation(), 4)["verdict"] == "not yet testable"


def _claim_5_study(hollow_kg_db: dict, *, curved=True) -> dict:
    fitted = {"linear_kt": [0.7] * 3, "kt_min": [0.5] * 3, "kt_max": [0.9] * 3, "kt_power": 1.0}

    def scenes(kg):
        return {
            sid: {"role": "fit" if sid == "fit" else "test", "curved": curved, "width": 8, "height": 8,
                  "linear_psnr_db": 40.0, "kay_greenberg_psnr_db": db, "linear_max_abs": 0.1,
                  "kay_greenberg_max_abs": 0.1, "closer": "kay-greenberg" if db > 40 else "linear"}
            for sid, db in kg.items()
        }  # fmt: skip

    return {
        "fit_scene": "fit", "sigma": [1.0, 1.0, 1.0], "wall_fraction": 0.1,
        "walls": {"hollow": {"fitted": fitted, "scenes": scenes(hollow_kg_db)},
                  "solid": {"fitted": fitted, "scenes": scenes({k: 30.0 for k in hollow_kg_db})}},
    }  # fmt: skip


@pytest.mark.parametrize(
    ("kg_db", "verdict"),
    [({"fit": 45.0, "a": 43.0, "b": 41.0}, "confirmed"), ({"fit": 45.0, "a": 43.0, "b": 39.0}, "refuted")],
)
def test_claim_5_needs_kay_greenberg_closer_on_every_curved_test_scene(kg_db, verdict):
    found = _verdict(_evaluation(transparency=_claim_5_study(kg_db)), 5)
    assert found["verdict"] == verdict
    assert "hollow glass" in found["measured"] and "solid glass" in found["measured"]


def test_claim_5_is_not_testable_without_curved_test_scenes():
    study = _claim_5_study({"fit": 45.0, "a": 43.0}, curved=False)
    assert _verdict(_evaluation(transparency=study), 5)["verdict"] == "not yet testable"
    assert _verdict(_evaluation(), 5)["verdict"] == "not yet testable"


def test_the_report_has_a_transparency_section_with_the_comparison():
    from crosscheck import report, tables

    timing = {"scene": "thesis/timing-sphere", "flat": {"opaque_ms": 2.0, "transparent_ms": 4.0, "ratio": 2.0}}
    ev = _evaluation(transparency=_claim_5_study({"fit": 45.0, "a": 43.0}), timing={"transparency": timing})
    text = tables.section_markdown(report.transparency_section(ev))
    assert text.startswith("## Transparency")
    assert "### Hollow glass" in text and "### Solid glass" in text
    assert "| a | test | yes | 8x8 | 40.00 | 43.00 | 3.00 | kay-greenberg |" in text
    assert "| flat | 2.00 | 4.00 | x2.00 |" in text
    assert report.transparency_section(_evaluation()) is None
