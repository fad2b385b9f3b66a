"""Degenerate geometry (issue 5, part 3): no crash, no NaN or infinity, the documented result.

The cases and their documented results live in ``degenerate.py`` (and in the table of
``docs/robustness.md``); each is rendered with every shading technique and every AOV, and its
check asserts what the table says. ``Case.render`` asserts finiteness on every render.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.stress.degenerate import AOVS, BY_NAME, CASES, render_all


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_degenerate_case_renders_its_documented_result(case):
    frames = render_all(case)
    summary = case.check(frames, case)
    assert summary["max_rgb"] < np.inf


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_degenerate_case_is_identical_across_runs_and_threads(case):
    """Same band height: bit-identical across runs and across 1 and 2 threads."""
    for shading in ("flat", "phong"):
        one = case.render(shading=shading, threads=1)
        two = case.render(shading=shading, threads=2)
        again = case.render(shading=shading, threads=2)
        for other in (two, again):
            assert one.rgb.tobytes() == other.rgb.tobytes()
            for name in AOVS:
                assert one.aovs[name].tobytes() == other.aovs[name].tobytes(), name


def test_coplanar_overlap_goes_to_the_lower_face_index():
    case = BY_NAME["coplanar overlapping faces"]
    for band in (4, 8, 64):
        frame = case.render(shading="flat", band_height=band)
        both = frame.aovs["coverage"] == 2
        assert (frame.aovs["object"][both] == 0).all()
