"""The ``exact-shadows`` reference (crosscheck/plugins.py, to_mitsuba.py): analytic scenes whose
shadowed values are known in closed form, and the rules of CONVENTIONS.md, Shadows.

The scenes look straight down on a floor (parallel camera, 1/16 world unit per pixel) with a
caster lifted above it and a directional light at 45 degrees, so that the caster and its shadow
lie side by side. On the floor (``ka = 0.1``, ``kd = 0.5``, ambient 0.2, light 1):

    lit       = ka Ia + kd cos 45  = 0.02 + 0.5 / sqrt(2)
    shadowed  = ka Ia + T kd cos 45

with ``T`` 0 under an opaque caster, ``kt^2`` under a closed transparent one (in and out) and
``kt`` under an open one (one surface; Kay-Greenberg's ``kt`` with ``|N . L| = cos 45``, not the
camera's ``|Nz| = 1``). Pixels within half a pixel of a shadow's outline are left out.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scanline.scene import parse_scene
from tests.scene_text import camera, light, scene_object

SIDE_PX = 64
VIEW = 4.0  # world units across the image
IA, KA, KD = 0.2, 0.1, 0.5
COS45 = 1.0 / math.sqrt(2.0)
LIT = KA * IA + KD * COS45
DOWN_45 = [1.0, -1.0, 0.0]  # the light travels to +x and down: a shadow lies 1 unit +x per unit of height

CAMERA = camera(
    eye=[0.0, 5.0, 0.0], look_at=[0.0, 0.0, 0.0], up=[0.0, 0.0, -1.0], projection="parallel",
    view_height=VIEW, width=SIDE_PX, height=SIDE_PX, background=[0.0, 0.0, 0.0],
)  # fmt: skip
FLOOR = scene_object(
    name="floor", primitive="plane", scale=[VIEW, 1.0, VIEW], type="open", shading="flat",
    material={"ka": KA, "kd": KD, "ks": 0.0, "n": 1.0},
)  # fmt: skip
LIGHTS = light("ambient", intensity=IA) + light("directional", direction=DOWN_45, intensity=1.0)


def _square(material: dict, **fields) -> str:
    """An open 0.8 x 0.8 square 1 unit above the floor at x = -1: its shadow spans |x|, |z| < 0.4."""
    return scene_object(
        name="caster", primitive="plane", scale=[0.8, 1.0, 0.8], translate=[-1.0, 1.0, 0.0], type="open",
        shading="flat", material=material, **fields,
    )  # fmt: skip


def _slab(material: dict) -> str:
    """A closed 0.8 x 0.2 x 0.8 box centred 1 unit above the floor at x = -1: its shadow spans
    x in (-0.5, 0.5) (the light enters its top or side and leaves its bottom or side), |z| < 0.4."""
    return scene_object(
        name="caster", primitive="cube", scale=[0.8, 0.2, 0.8], translate=[-1.0, 1.0, 0.0], shading="flat",
        material=material,
    )  # fmt: skip


def _floor_points():
    """World (x, z) of every pixel centre (the camera looks down -y, image right = +x, down = +z)."""
    centres = (np.arange(SIDE_PX) + 0.5) * VIEW / SIDE_PX - VIEW / 2
    z, x = np.meshgrid(centres, centres, indexing="ij")
    return x, z


def _render(text: str, reference: str = "exact-shadows", technique: str = "flat"):
    from crosscheck import references

    scene = parse_scene(text)
    return references.render_reference(
        scene, reference=reference, technique=technique, width_px=SIDE_PX, height_px=SIDE_PX, seed=0
    )[0]


def _regions(x_span: tuple[float, float], z_half: float, caster_x: tuple[float, float]):
    """(shadowed, lit floor) masks, each half a pixel clear of the outlines (and of the caster)."""
    x, z = _floor_points()
    margin = 0.5 * VIEW / SIDE_PX
    inside = (x > x_span[0] + margin) & (x < x_span[1] - margin) & (np.abs(z) < z_half - margin)
    outside = (x < x_span[0] - margin) | (x > x_span[1] + margin) | (np.abs(z) > z_half + margin)
    clear_of_caster = (x < caster_x[0] - margin) | (x > caster_x[1] + margin) | (np.abs(z) > z_half + margin)
    return inside, outside & clear_of_caster


OPAQUE = {"ka": 0.3, "kd": 0.3, "ks": 0.0, "n": 1.0}


def test_an_opaque_square_over_a_plane_casts_its_exact_shadow(mitsuba):
    rgb = _render(CAMERA + FLOOR + _square(OPAQUE) + LIGHTS)
    shadowed, lit = _regions((-0.4, 0.4), 0.4, (-1.4, -0.6))
    assert shadowed.sum() > 100 and lit.sum() > 1000
    np.testing.assert_allclose(rgb[shadowed], KA * IA, atol=2e-6)
    np.testing.assert_allclose(rgb[lit], LIT, atol=2e-6)
    # the caster itself is lit: the face a point lies on does not shadow it
    x, z = _floor_points()
    on_caster = (np.abs(x + 1.0) < 0.35) & (np.abs(z) < 0.35)
    np.testing.assert_allclose(rgb[on_caster], 0.3 * IA + 0.3 * COS45, atol=2e-6)


def test_without_shadow_rays_the_same_scene_is_lit_everywhere(mitsuba):
    rgb = _render(CAMERA + FLOOR + _square(OPAQUE) + LIGHTS, reference="same-mesh")
    shadowed, _ = _regions((-0.4, 0.4), 0.4, (-1.4, -0.6))
    np.testing.assert_allclose(rgb[shadowed], LIT, atol=2e-6)


@pytest.mark.parametrize("kt", [0.5, 0.8])
def test_a_closed_transparent_caster_filters_twice(mitsuba, kt):
    glass = {"ka": 0.05, "kd": 0.2, "ks": 0.0, "n": 1.0, "kt": kt}
    rgb = _render(CAMERA + FLOOR + _slab(glass) + LIGHTS)
    shadowed, lit = _regions((-0.5, 0.5), 0.4, (-1.4, -0.6))
    assert shadowed.sum() > 100
    np.testing.assert_allclose(rgb[shadowed], KA * IA + kt**2 * KD * COS45, atol=2e-6)
    np.testing.assert_allclose(rgb[lit], LIT, atol=2e-6)


def test_a_kay_greenberg_caster_takes_the_light_as_its_viewer(mitsuba):
    kt_min, kt_max, power = 0.1, 0.9, 2.0
    glass = {"ka": 0.05, "kd": 0.2, "ks": 0.0, "n": 1.0, "kt": kt_max, "transparency": "kay-greenberg",
             "kt_min": kt_min, "kt_power": power}  # fmt: skip
    rgb = _render(CAMERA + FLOOR + _square(glass) + LIGHTS)
    shadowed, _ = _regions((-0.4, 0.4), 0.4, (-1.4, -0.6))
    kt_light = (kt_max - kt_min) * (1.0 - (1.0 - COS45) ** power) + kt_min  # |N . L| = cos 45
    np.testing.assert_allclose(rgb[shadowed], KA * IA + kt_light * KD * COS45, atol=2e-6)
    assert abs(kt_light - kt_max) > 0.05  # the camera's |Nz| = 1 would give kt_max


def test_a_lone_convex_flat_object_does_not_shadow_itself(mitsuba):
    """Every face turned to the light sees it (nothing else is there); the others get no
    direct light anyway: exact-shadows equals same-mesh bit for bit."""
    text = (
        camera(eye=[1.5, 2.0, 4.0], look_at=[0.0, 0.0, 0.0], fov=40.0, width=48, height=40)
        + scene_object(primitive="cube", rotate={"y": 30.0, "x": 20.0}, shading="flat",
                       material={"kd": [0.7, 0.5, 0.3], "ks": 0.4, "n": 12})
        + light("ambient", intensity=0.1) + light("point", position=[2.0, 3.0, 2.0], intensity=4.0)
    )  # fmt: skip
    assert np.array_equal(_render(text), _render(text, reference="same-mesh"))


def test_casters_receivers_and_lights_can_be_left_out(mitsuba, monkeypatch):
    """``casts_shadows`` false: the caster is invisible to shadow rays; ``receives_shadows``
    false on the floor: never shadowed; a light's ``shadows`` false: never shadowed."""
    from crosscheck import to_mitsuba as tm

    text = CAMERA + FLOOR + _square(OPAQUE) + LIGHTS
    shadowed, _ = _regions((-0.4, 0.4), 0.4, (-1.4, -0.6))
    for name, rule in (
        ("casts_shadows", lambda obj: obj.name != "caster"),
        ("receives_shadows", lambda obj: obj.name != "floor"),
        ("light_shadowed", lambda light_: light_.kind != "directional"),
    ):
        with monkeypatch.context() as patch:
            patch.setattr(tm, name, rule)
            rgb = _render(text)
        np.testing.assert_allclose(rgb[shadowed], LIT, atol=2e-6, err_msg=name)


def test_the_reference_kind_is_keyed_apart(mitsuba):
    from crosscheck import references
    from crosscheck import to_mitsuba as tm

    scene = parse_scene(CAMERA + FLOOR + _square(OPAQUE) + LIGHTS)

    def fields(reference, technique="phong"):
        return references.reference_fields(scene, reference=reference, technique=technique, width_px=8,
                                           height_px=8, seed=0)  # fmt: skip

    assert fields("exact-shadows")["shadows"] is True and fields("same-mesh")["shadows"] is False
    assert references.key_of(fields("exact-shadows")) != references.key_of(fields("same-mesh"))
    # its normals are the technique's, as same-mesh's
    assert references.key_of(fields("exact-shadows", "flat")) != references.key_of(fields("exact-shadows"))
    assert "exact-shadows" in tm.REFERENCE_KINDS and "exact-shadows" in tm.REFERENCE_DESCRIPTIONS
    # a scene without [render] shadows keeps same-mesh in the evaluation
    assert tm.reference_kinds(scene) == ("same-mesh", "true-surface")


# --- the study's pieces (crosscheck/shadows.py) ----------------------------------------------------


def test_shadow_mask_marks_where_light_was_removed():
    from crosscheck import shadows

    without = np.full((2, 3, 3), 0.5)
    with_ = without.copy()
    with_[0, 0] = 0.1  # an opaque shadow
    with_[0, 1] = 0.5 * 0.97  # 3% removed: a faint partial shadow counts
    with_[0, 2] = 0.5 * 0.99  # 1% removed: lit (shading noise, a far dim light)
    with_[1, 0] = 0.6  # brighter: never shadowed
    mask = shadows.shadow_mask(with_, without)
    assert mask.tolist() == [[True, True, False], [False, False, False]]
    dark = np.zeros((1, 1, 3))
    assert not shadows.shadow_mask(dark, dark + 5e-4).any()  # below the floor: no state to speak of
    assert shadows.state_mismatch(mask, np.zeros_like(mask)) == pytest.approx(2 / 6)


def _study(per_face_missed=0.0, silhouette_missed=0.99, per_face_db=70.0, silhouette_db=22.0):
    from crosscheck import shadows

    row = {"renderer": "scanline", "technique": "volumes", "setting": "per-face", "time_ms": 5.0,
           "psnr_db": 50.0, "ssim": 0.999, "flip_ldr": 0.001, "max_abs": 0.01, "mismatch": 0.0003}  # fmt: skip
    maps = [dict(row, technique="map", setting=str(r), time_ms=3.0 + r / 512, psnr_db=30.0 + r / 256)
            for r in shadows.MAP_RESOLUTIONS]  # fmt: skip
    exact = dict(row, renderer="mitsuba", technique="exact", setting="1 spp", psnr_db=math.inf, mismatch=0.0)
    inner = {"pixels": 358, "shadowed": 309, "modes": {
        "per-face": {"psnr_db": per_face_db, "max_abs": 0.001, "missed": per_face_missed},
        "silhouette": {"psnr_db": silhouette_db, "max_abs": 0.19, "missed": silhouette_missed}}}  # fmt: skip
    scene = {"width": 128, "height": 96, "pixels": 128 * 96, "shadowed_fraction": 0.2, "reference_ms": 9.0,
             "rows": [row, *maps, exact], "unavailable": {}, "inner": inner}  # fmt: skip
    return {"technique": "phong", "map_resolutions": list(shadows.MAP_RESOLUTIONS), "mask_rule": shadows.MASK_RULE,
            "scenes": {shadows.CLAIM_SCENE: scene}}  # fmt: skip


def test_claim_9_verdict_follows_the_inner_objects_numbers():
    from crosscheck import shadows

    text, verdict = shadows.settle(_study())
    assert verdict == "confirmed" and "99% of the shadowed pixels shown lit" in text
    assert shadows.settle(_study(silhouette_missed=0.2))[1] == "refuted"  # the economy did not miss them
    assert shadows.settle(_study(per_face_missed=0.3))[1] == "refuted"  # the correct rule misses them too
    assert shadows.settle(_study(silhouette_db=69.0))[1] == "refuted"  # no worse where it matters
    assert shadows.settle({}) is None
    assert shadows.settle({"scenes": {"technique/other": {}}}) is None


def test_claim_9_is_settled_from_the_evaluation(mitsuba):
    from crosscheck.claims import CLAIMS
    from crosscheck.evaluate import Evaluation

    ev = Evaluation([], {}, True, shadows=_study())
    assert CLAIMS[9].verdict(ev, {})["verdict"] == "confirmed"
    assert CLAIMS[9].verdict(Evaluation([], {}, True), {})["verdict"] == "not yet testable"


def test_section_tabulates_every_row_and_draws_the_plot(tmp_path):
    from crosscheck import shadows, tables

    section = shadows.section(_study(), images=tmp_path)
    text = tables.section_markdown(section)
    assert text.count("| technique/shadow-inside-transparent |") == 2 + len(shadows.MAP_RESOLUTIONS) + 2
    assert "| silhouette | 358 | 309 |" in text and "missed" in text
    assert (tmp_path / shadows.PLOT_NAME).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert shadows.section({}) is None


# --- the scanline renderer against it ------------------------------------------------------------

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
_THRESHOLDS = __import__("tomllib").loads((ROOT / "tests/crosscheck/thresholds.toml").read_text())["threshold"]
SHADOW_ENTRIES = [e for e in _THRESHOLDS if e["reference"] == "exact-shadows" and e["technique"] == "phong"]


def test_every_scene_with_shadows_is_scored_against_exact_shadows():
    from crosscheck import evaluate
    from crosscheck import to_mitsuba as tm
    from scanline.scene import load_scene

    shadowed = {evaluate.scene_id(p) for p in evaluate.discover_scenes(ROOT / "scenes")
                if tm.scene_shadows(load_scene(p)) != "none"}  # fmt: skip
    assert shadowed and shadowed == {e["scene"] for e in SHADOW_ENTRIES}


@pytest.mark.parametrize(
    "entry", SHADOW_ENTRIES, ids=lambda e: e["scene"] + (f":{e['shadows']}" if "shadows" in e else "")
)
def test_thresholds_reject_a_render_without_shadows(mitsuba, ref_cache, entry):
    """The fault that matters here: the shadows dropped. The exact-shadows thresholds catch it
    (the scene's own technique's and the shadow maps')."""
    import scanline
    from crosscheck import evaluate
    from scanline.scene import load_scene

    scene = load_scene(ROOT / "scenes" / f"{entry['scene']}.toml")
    width, height = evaluate.image_size(scene, quick=True)
    frame = scanline.render(scene, scanline.RenderOptions(width_px=width, height_px=height, shading="phong",
                                                          shadows="none", aovs=("object",)))  # fmt: skip
    row = evaluate.compare_one(scene, scene_name=entry["scene"], technique="phong", reference="exact-shadows",
                               width=width, height=height, cache=ref_cache, frame=frame)  # fmt: skip
    assert row.psnr_db < entry["psnr_db_min"] or row.max_abs > entry["max_abs_max"], row.psnr_db


def test_the_study_confirms_claim_9_on_real_renders(mitsuba, ref_cache):
    from crosscheck import shadows
    from scanline.scene import load_scene

    scene = load_scene(ROOT / "scenes" / f"{shadows.CLAIM_SCENE}.toml")
    s = shadows.score_scene(scene, width=64, height=48, quick=True, cache=ref_cache)
    names = {(r["technique"], r["setting"]) for r in s["rows"]}
    assert {("volumes", "per-face"), ("volumes", "silhouette"), ("exact", "1 spp")} <= names
    assert len(names) + len(s["unavailable"]) == len(shadows.settings(scene)) + 1  # every map row or its reason
    volumes = next(r for r in s["rows"] if r["setting"] == "per-face")
    assert volumes["psnr_db"] > 40.0 and volumes["mismatch"] < 0.01
    text, verdict = shadows.settle({"scenes": {shadows.CLAIM_SCENE: s}})
    assert verdict == "confirmed", text
