"""crosscheck/interpolation.py: claim 10's study (interpolation inside concave faces)."""

from __future__ import annotations

import numpy as np
import pytest

import scanline
from crosscheck import interpolation as study
from crosscheck.claims import settle_claims
from crosscheck.evaluate import Evaluation
from crosscheck.locations import scenes_folder
from scanline.pipeline import RenderOptions, render


def _scene(name: str):
    return scanline.load_scene(scenes_folder() / "technique" / f"{name}.toml")


def test_the_dome_centre_is_where_the_corner_normals_meet():
    centre = np.array([0.2, -0.1, -1.5])
    points = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, -0.5, 0.0], [0.3, -1.0, 0.0]])
    found, residual = study.dome_centre(points, (points - centre) * [[1.0], [2.0], [0.5], [3.0]])
    np.testing.assert_allclose(found, centre, atol=1e-12)
    assert residual < 1e-12


def test_the_truth_covers_exactly_the_pixels_of_the_face():
    scene = _scene("concave-star")
    truth = study.truth_scene(scene)
    assert truth.objects[0].mesh.face_count == 8 * 4**study.TRUTH_LEVELS  # 10 corners: 8 triangles
    options = RenderOptions(width_px=120, height_px=120, aovs=("object",))
    face = render(scene, options).aovs["object"] >= 0
    fine = render(truth, options).aovs["object"] >= 0
    assert np.count_nonzero(face != fine) <= 2  # top-left ties along the outline at most


def test_a_scene_without_a_stated_truth_is_not_scored():
    sphere = scanline.load_scene(scenes_folder() / "thesis" / "spheres.toml")
    assert study.truth_scene(sphere) is None


@pytest.fixture(scope="module")
def quick_study():
    scenes = {sid: _scene(sid.split("/")[1]) for sid in study.SCENES}
    return study.interpolation_study(scenes, quick=True)


def test_mean_value_is_roll_invariant_and_the_thesis_spans_are_not(quick_study):
    for sid, s in quick_study["scenes"].items():
        for technique, modes in s["techniques"].items():
            assert modes["mean-value"]["roll_excess_db"] <= study.ROLL_TIE_DB, (sid, technique)
            assert modes["scanline"]["roll_excess_db"] > study.ROLL_TIE_DB, (sid, technique)


def test_claim_10_is_settled_from_the_study(quick_study):
    ev = Evaluation(rows=[], scenes={}, quick=True, interpolation=quick_study)
    claim = next(c for c in settle_claims(ev) if c["id"] == 10)
    assert claim["verdict"] == "confirmed"
    assert "technique/concave-star phong" in claim["measured"]
    section = study.section(quick_study)
    assert len(section.blocks[1].rows) == 3 * 2 * 3  # scenes x techniques x modes


def _modes(scan_excess, scan_truth, mean_truth):
    base = {"roll_excess_db": 0.0, "truth_psnr_db": mean_truth, "normal_error_deg": 0.1}
    return {
        "scanline": {**base, "roll_excess_db": scan_excess, "truth_psnr_db": scan_truth},
        "perspective": dict(base),
        "mean-value": dict(base),
    }


@pytest.mark.parametrize(
    "phong, verdict",
    [
        (_modes(20.0, 40.0, 40.0), "confirmed"),
        (_modes(0.0, 40.0, 40.0), "refuted"),
        (_modes(0.0, 30.0, 40.0), "confirmed"),
    ],
)
def test_claim_10_needs_phong_to_misbehave_too(phong, verdict):
    gouraud = _modes(20.0, 20.0, 25.0)
    found = study.settle(
        {"scenes": {"technique/concave-l": {"concave": True, "techniques": {"gouraud": gouraud, "phong": phong}}}}
    )
    assert found[1] == verdict


def test_claim_10_without_concave_scenes_is_not_yet_testable():
    assert study.settle({}) is None
    ev = Evaluation(rows=[], scenes={}, quick=True)
    claim = next(c for c in settle_claims(ev) if c["id"] == 10)
    assert claim["verdict"] == "not yet testable"
