"""Report sections from measurements on disk (crosscheck/measured.py)."""

from __future__ import annotations

import json

from crosscheck.measured import benchmarks_markdown, claim_7, load_measured, stability_markdown


def _drift_row(height, band_mode, f32_x, f32_depth):
    return {
        "height": height, "width": 16, "shading": "phong", "band_mode": band_mode, "band_height": 64,
        "kernel_depth_rel": 6e-8, "kernel_colour_rel": None, "kernel_normal_abs": 3e-8,
        "kernel_coverage_mismatch": 0, "f64_x_px": 1e-12, "f32_x_px": f32_x, "f32_depth_rel": f32_depth,
    }  # fmt: skip


def _write(tmp_path, stability):
    folder = tmp_path / "benchmarks" / "results"
    folder.mkdir(parents=True)
    (folder / "stability.json").write_text(json.dumps(stability))
    return load_measured(tmp_path)


def test_missing_results_name_the_command(tmp_path):
    measured = load_measured(tmp_path)
    assert claim_7(measured) is None
    assert "make stress" in stability_markdown(measured)
    assert "make bench" in benchmarks_markdown(measured)


def test_claim_7_confirmed_when_unbanded_float32_misses_the_targets(tmp_path):
    stability = {
        "created": "now", "targets": {"x_px": 1e-3, "relative": 1e-5},
        "drift": [_drift_row(16384, "one-band", 5e-3, 3e-4), _drift_row(16384, "bands64", 2e-5, 2e-6)],
        "degenerate": [], "crashes": 0,
    }  # fmt: skip
    claim = claim_7(_write(tmp_path, stability))
    assert claim["verdict"] == "confirmed" and "0.005 px" in claim["measured"]


def test_claim_7_refuted_when_even_unbanded_float32_stays_within(tmp_path):
    stability = {
        "created": "now", "targets": {"x_px": 1e-3, "relative": 1e-5},
        "drift": [_drift_row(64, "one-band", 1e-5, 1e-6), _drift_row(64, "bands64", 1e-5, 1e-6)],
        "degenerate": [], "crashes": 0,
    }  # fmt: skip
    assert claim_7(_write(tmp_path, stability))["verdict"] == "refuted"
