"""Determinism (issue 5, part 5): what renders bit-identically, and what may not.

- Across runs and across thread counts **at a given band height**: bit-identical, by design.
  Bands are independent (each re-seeds its edges exactly, none reads another's result), every
  band is computed by the same arithmetic whichever worker takes it, and the depth test's tie
  rule (equal depth: lower face index) does not depend on the order spans are visited.
- Across **band heights**: the band height decides where edges are re-seeded, so the float64
  edge values differ by ulps from one band height to another. The float32 outputs absorb that
  on ordinary scenes (asserted below on the thesis scenes: bit-identical at bands of 1, 7, 64
  and the full height), and coplanar faces tie (``scan.DEPTH_TIE``) instead of z-fighting, but
  a decision that hangs on one ulp can still move: a pixel centre lying *exactly* on a sloped
  edge is inside or outside depending on how the edge's x was rounded there (asserted below
  on an edge of slope 1/3 through pixel centres).
- With the **default** band height, which ``render.make_plan`` derives from the image height
  alone (``ceil(H / 16)``, between 4 and 64), the thread count never changes a pixel
  (asserted below on the exact-edge scene).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import scanline
from tests.conftest import assert_finite
from tests.scene_text import scene_text
from tests.stress.degenerate import AOVS, BY_NAME

ROOT = Path(__file__).resolve().parents[2]
FULL = os.environ.get("STRESS_FULL") == "1"
SCENES = [
    "thesis/spheres.toml", "thesis/cylinder-spots.toml", "technique/open-plane-warn.toml",
    # the layers kernel: per-band layer pools, composited lists
    "thesis/transparency.toml", "technique/nested-shells.toml", "technique/quad-stack-32.toml",
]  # fmt: skip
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
@pytest.mark.parametrize("aa", [(2, 2), (3, 2)], ids=["aa2x2", "aa3x2"])
def test_antialiased_renders_bit_identical_across_runs_threads_and_bands(path, aa):
    """The antialiasing pass's per-band scratch and finer edge table re-seeded at band starts:
    the thread count and the band height change no bit either."""
    reference = _render(path, threads=2, band_height=16, antialias=aa)
    assert _identical(reference, _render(path, threads=1, band_height=16, antialias=aa))
    for band in (1, 7):
        assert _identical(reference, _render(path, threads=2, band_height=band, antialias=aa)), band


@pytest.mark.parametrize("path", SCENES)
def test_band_height_changes_no_output_bit_on_ordinary_scenes(path):
    reference = _render(path, threads=2, band_height=64)
    for band in (1, 7, SIZE[1]):
        assert _identical(reference, _render(path, threads=2, band_height=band)), band


# an edge of slope 1/3 from the pixel centre (3.5, 0.5): exactly through a pixel centre on
# every third scanline, where its rounded x decides the fill rule
EDGE_CAMERA = """eye = [0.0, 0.0, 10.0]
look_at = [0.0, 0.0, 0.0]
projection = "parallel"
view_height = 32.0"""
EDGE_BODY = """[[objects]]
points = [[-12.5, 15.5, 0.0], [-2.166666666666668, -15.5, 0.0], [-16.0, -15.9, 0.0]]
faces = [[0, 1, 2]]
type = "open"
shading = "flat"
"""


def _edge_frame(**options):
    scene = scanline.parse_scene(scene_text(EDGE_BODY, width=32, height=32, camera=EDGE_CAMERA))
    frame = scanline.render(scene, scanline.RenderOptions(aovs=AOVS, **options))
    assert_finite(frame)
    return frame


def test_coplanar_faces_tie_at_every_band_height():
    case = BY_NAME["coplanar overlapping faces"]
    frames = [case.render(shading="flat", band_height=band) for band in (3, 4, 7, 40)]
    assert all(_identical(frames[0], other) for other in frames[1:])


def test_band_height_can_move_a_pixel_centre_exactly_on_an_edge():
    """Documented, not a bug: the fill rule on an exact hit is decided by rounding."""
    four, eight = _edge_frame(threads=1, band_height=4), _edge_frame(threads=1, band_height=8)
    differ = np.argwhere(four.aovs["coverage"] != eight.aovs["coverage"])
    assert len(differ) > 0
    for row, col in differ:  # only centres exactly on the edge x = 3.5 + (row + 0.5 - 0.5) / 3
        assert row % 3 == 0 and col == 3 + row // 3


def test_default_options_bit_identical_across_thread_counts():
    assert _identical(_edge_frame(threads=1), _edge_frame(threads=2))


SHADOW_SCENES = ["technique/shadow-overlap.toml", "technique/shadow-inside-transparent.toml"]


@pytest.mark.parametrize("path", SHADOW_SCENES)
@pytest.mark.parametrize("shadows", ["volumes", "map"])
@pytest.mark.parametrize("aa", [None, (2, 2)], ids=["aliased", "aa2x2"])
def test_shadowed_renders_bit_identical_across_runs_and_threads(path, shadows, aa):
    """Shadows (issue 9): the shadow polygons' edge table is re-seeded at band starts like the
    surfaces', and the maps are rendered with the same kernel: no thread count changes a bit."""
    reference = _render(path, threads=2, band_height=16, shadows=shadows, antialias=aa)
    assert _identical(reference, _render(path, threads=2, band_height=16, shadows=shadows, antialias=aa))
    assert _identical(reference, _render(path, threads=1, band_height=16, shadows=shadows, antialias=aa))
