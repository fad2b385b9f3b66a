"""The claim verdicts follow their stated criteria (synthetic measurements, no rendering)."""

from __future__ import annotations

import pytest
from crosscheck_testing import ROOT

from crosscheck.claims import settle_claims
from crosscheck.evaluate import Evaluation, Row
from scanline.scene import load_scene

SPHERES = "thesis/spheres"
CUBE = "technique/cube-point"


LAPLACIAN = {"flat": 9e-3, "gouraud": 5e-3, "phong": 1e-3}


def _row(scene, technique, reference, psnr, interior, max_abs=0.1, ms=10.0):
    return Row(
        scene=scene, technique=technique, reference=reference, width=64, height=64,
        psnr_db=psnr, ssim=0.99, flip_ldr=0.01, max_abs=max_abs, frac_over_1_255=0.1,
        scanline_ms=ms, mitsuba_ms=20.0, interior_psnr_db=interior,
        laplacian_error=LAPLACIAN[technique],
    )  # fmt: skip


def _evaluation(sphere_interior, cube_flat, *, timing=None, raytraced=None, quick=False):
    """Spheres (curved, specular) and a cube (planar) with the given interior PSNRs."""
    f, g, p = sphere_interior
    rows = [
        _row(SPHERES, "flat", "true-surface", 30, f),
        _row(SPHERES, "gouraud", "true-surface", 31, g),
        _row(SPHERES, "phong", "true-surface", 32, p),
        _row(SPHERES, "gouraud", "same-mesh", 45, 40, max_abs=0.09),
        _row(SPHERES, "phong", "same-mesh", 80, 75, max_abs=0.001),
        _row(CUBE, "flat", "true-surface", 36, cube_flat),
        _row(CUBE, "gouraud", "true-surface", 57, 53),
        _row(CUBE, "phong", "true-surface", 150, 150),
    ]
    scenes = {
        SPHERES: load_scene(ROOT / "scenes/thesis/spheres.toml"),
        CUBE: load_scene(ROOT / "scenes/technique/cube-point.toml"),
    }
    return Evaluation(rows, scenes, quick, raytraced=raytraced or {}, timing=timing or {})


def _verdict(ev, claim):
    return next(c for c in settle_claims(ev) if c["id"] == claim)["verdict"]


def test_claim_1_needs_flat_worse_on_curved_and_fine_on_planar():
    assert _verdict(_evaluation((31, 41, 53), 32.5), 1) == "confirmed"
    assert _verdict(_evaluation((40, 41, 53), 32.5), 1) == "refuted"  # flat nearly as good
    assert _verdict(_evaluation((31, 41, 53), 25.0), 1) == "refuted"  # flat poor on planar


def test_claim_2_needs_smooth_better_than_flat_and_phong_better_than_gouraud():
    assert _verdict(_evaluation((31, 41, 53), 32.5), 2) == "confirmed"
    assert _verdict(_evaluation((31, 33, 53), 32.5), 2) == "refuted"  # Gouraud no better
    assert _verdict(_evaluation((31, 45, 42), 32.5), 2) == "refuted"  # Phong worse than Gouraud


def test_claim_2_needs_phong_with_fewer_shading_kinks(monkeypatch):
    monkeypatch.setitem(LAPLACIAN, "phong", 6e-3)  # more Mach-band energy than Gouraud
    assert _verdict(_evaluation((31, 41, 53), 32.5), 2) == "refuted"


@pytest.mark.parametrize(
    ("shading", "lights", "verdict"),
    [
        ({"flat": 10, "gouraud": 11, "phong": 13}, {"point": 13, "directional": 12, "spot": 14},
         "confirmed"),
        ({"flat": 2, "gouraud": 2, "phong": 14}, {"point": 14, "directional": 14, "spot": 15},
         "refuted"),
        ({"flat": 10, "gouraud": 11, "phong": 13}, {"point": 10, "directional": 10, "spot": 30},
         "refuted"),
    ],
)  # fmt: skip
def test_claim_3_bounds_the_spread_of_times(shading, lights, verdict):
    timing = {
        "shading": {"scene": "thesis/timing-sphere", "ms": shading},
        "lights": {k: {"scene": "x", "ms": v} for k, v in lights.items()},
    }
    assert _verdict(_evaluation((31, 41, 53), 32.5, timing=timing), 3) == verdict
    assert _verdict(_evaluation((31, 41, 53), 32.5), 3) == "not yet testable"


@pytest.mark.parametrize(("scanline_ms", "verdict"), [(10.0, "confirmed"), (30.0, "refuted")])
def test_claim_6_compares_times_at_equal_error(scanline_ms, verdict):
    raytraced = {SPHERES: {"metrics": {"psnr_db": 32.0}, "mitsuba_ms": 0.0}}
    speed = {SPHERES: {"width": 64, "height": 64, "scanline_ms": scanline_ms,
                       "mitsuba_ms": 40.0}}  # fmt: skip
    ev = _evaluation((31, 41, 53), 32.5, timing={"speed": speed}, raytraced=raytraced)
    assert _verdict(ev, 6) == verdict


def test_untested_claims_name_what_will_make_them_testable():
    claims = settle_claims(_evaluation((31, 41, 53), 32.5))
    assert [c["id"] for c in claims] == list(range(1, 11))
    for c in claims:
        if c["id"] in (4, 5, 7, 8, 9, 10):  # (no study ran in this evaluation)
            assert c["verdict"] == "not yet testable"
            assert "issue" in c["measured"]
