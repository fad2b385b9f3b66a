"""Incremental drift (issue 5, part 1): the scan's stepped x, depth, colour and normal stay exact.

Thesis section 3.12 warns that incremental (coherence-based) evaluation accumulates error. The
scan steps edges in float64 and re-seeds them exactly at every band start (at most
``MAX_BAND_HEIGHT`` = 64 scanlines apart). These tests render a folded quad whose edges run
the whole height of images up to 16384 scanlines tall (and the whole width of one 16384
pixels wide), with the default band cap and with a single band covering the image, and
compare the real kernel's output with exact evaluations (see ``drift.py``).

Targets (issue 5): under 1e-3 pixel for x, under 1e-5 relative for depth and colour, at every
height. A float32 replica of the stepping shows why the bands matter: with one band it misses
the targets at 16384 lines, with bands of 64 it meets them.
"""

from __future__ import annotations

import os

import pytest

from tests.conftest import assert_finite
from tests.stress.drift import kernel_errors, replica_errors

FULL = os.environ.get("STRESS_FULL") == "1"
HEIGHTS = (64, 256, 1024, 4096, 16384) if FULL else (1024, 16384)
WIDTH = 16  # narrow: the edges are long, the image cheap
X_PX, RELATIVE = 1e-3, 1e-5  # the targets

CASES = [
    pytest.param(
        height, band, shading, id=f"h{height}-{'bands64' if band == 64 else 'one-band'}-{shading}"
    )
    for height in HEIGHTS
    for band in sorted({64, height})
    for shading in ("gouraud", "phong")
]


@pytest.mark.parametrize(("height", "band", "shading"), CASES)
def test_kernel_output_is_exact_at_every_height(height, band, shading):
    measured = kernel_errors(WIDTH, height, shading, band)
    frame = measured.pop("_frame")
    assert_finite(frame)
    assert frame.plan.band_height == band
    assert measured["pixels"] > 0.5 * WIDTH * height
    # every pixel centre is covered as the exact edges say (the nearest centre is this far
    # from an edge, so a mismatch would mean an x error at least that large)
    assert measured["coverage_mismatch"] == 0, measured
    assert measured["depth_rel"] < RELATIVE, measured
    if shading == "gouraud":
        assert measured["colour_rel"] < RELATIVE, measured
    else:
        assert measured["normal_abs"] < RELATIVE, measured
    # the float64 replica is the kernel's arithmetic: it predicts the coverage exactly
    replica = replica_errors(WIDTH, height, shading, band, kernel_coverage=frame.aovs["coverage"])
    assert replica["coverage_matches_kernel"]
    assert replica["float64"]["x_px"] < X_PX
    assert replica["float64"]["depth_rel"] < RELATIVE
    assert replica["float64"]["attr_rel"] < RELATIVE


@pytest.mark.parametrize("shading", ["gouraud", "phong"])
def test_long_spans_are_exact(shading):
    """One 16384-pixel-wide image: depth and attributes along a span are evaluated per pixel."""
    measured = kernel_errors(16384, 8, shading, 64)
    assert_finite(measured.pop("_frame"))
    assert measured["coverage_mismatch"] == 0, measured
    assert measured["depth_rel"] < RELATIVE, measured
    key = "colour_rel" if shading == "gouraud" else "normal_abs"
    assert measured[key] < RELATIVE, measured


def test_float32_stepping_needs_the_bands():
    """What float32 stepping would cost: bands of 64 keep it in target, one band does not."""
    banded = replica_errors(WIDTH, 16384, "gouraud", 64)["float32"]
    single = replica_errors(WIDTH, 16384, "gouraud", 16384)["float32"]
    assert (
        banded["x_px"] < X_PX and banded["depth_rel"] < RELATIVE and banded["attr_rel"] < RELATIVE
    ), banded
    # without re-seeding, float32 error grows with the number of steps past the targets
    assert single["x_px"] > X_PX and single["depth_rel"] > RELATIVE, single
