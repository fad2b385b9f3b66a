"""Determinism (issue 5, part 5): what renders bit-identically, and what may not.

- Across runs and across thread counts **at a given band height**: bit-identical, by design.
  Bands are independent (each re-seeds its edges exactly, none reads another's result), every
  band is computed by the same arithmetic whichever worker takes it, and the depth test's tie
  rule (equal depth: lower face index) does not depend on the order spans are visited.
- Across **band heights**: the band height decides where edges are re-seeded, so the float64
  edge values differ by ulps from one band height to another. The float32 outputs absorb that
  on ordinary scenes (asserted below on the thesis scenes: bit-identical at bands of 1, 7, 64
  and the full height), but not where a decision hangs on an ulp: coplanar faces with
  different corners (z-fighting) and pixel centres exactly on an edge. There the band height
  can change the result.
- With the **default** band height, which ``render.make_plan`` derives from the thread count
  (``ceil(H / (4 * threads))``, capped at 64), thread counts change the band height for images
  under 512 lines, and so the result of the cases above: a strict xfail below.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import scanline
from tests.conftest import assert_finite
from tests.stress.degenerate import AOVS, BY_NAME

ROOT = Path(__file__).resolve().parents[2]
FULL = os.environ.get("STRESS_FULL") == "1"
SCENES = ["thesis/spheres.toml", "thesis/cylinder-spots.toml", "technique/open-plane-warn.toml"]
SIZE = (360, 300) if FULL else (160, 120)


def _render(path, **options):
    scene = scanline.load_scene(ROOT / "scenes" / path)
    width, height = SIZE
    frame = scanline.render(
        scene, scanline.RenderOptions(width_px=width, height_px=height, aovs=AOVS, **options)
    )
    assert_finite(frame)
    return frame


def _identical(a, b) -> bool:
    return a.rgb.tobytes() == b.rgb.tobytes() and all(
        a.aovs[k].tobytes() == b.aovs[k].tobytes() for k in AOVS
    )


@pytest.mark.parametrize("path", SCENES)
def test_bit_identical_across_runs_and_threads(path):
    reference = _render(path, threads=2, band_height=16)
    assert _identical(reference, _render(path, threads=2, band_height=16))
    assert _identical(reference, _render(path, threads=1, band_height=16))


@pytest.mark.parametrize("path", SCENES)
def test_band_height_changes_no_output_bit_on_ordinary_scenes(path):
    reference = _render(path, threads=2, band_height=64)
    for band in (1, 7, SIZE[1]):
        assert _identical(reference, _render(path, threads=2, band_height=band)), band


def test_band_height_can_change_a_z_fight():
    """Where the result hangs on an ulp, the band height shows: documented, not a bug."""
    case = BY_NAME["coplanar overlapping faces"]
    objects = {
        band: case.render(shading="flat", band_height=band).aovs["object"].tobytes()
        for band in (4, 7, 40)
    }
    assert len(set(objects.values())) > 1


@pytest.mark.xfail(
    strict=True,
    reason="render.make_plan derives the default band height from the thread count "
    "(ceil(H / (4 * threads)), cap 64), so below 512 lines threads=1 and threads=2 scan with "
    "different bands and an ulp-level decision (here a z-fight) can differ. Needs a default "
    "band height that depends on the image only (render.py, lead's file).",
)
def test_default_options_bit_identical_across_thread_counts():
    case = BY_NAME["coplanar overlapping faces"]
    one = case.render(shading="flat", threads=1, band_height=None)
    two = case.render(shading="flat", threads=2, band_height=None)
    assert _identical(one, two)
