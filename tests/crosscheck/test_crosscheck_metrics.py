"""Metrics: values pinned by hand computation, explicit data ranges and colour spaces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crosscheck import metrics
from scanline.image_io import srgb_to_linear


def _image(seed=0, shape=(24, 32, 3)):
    return np.random.default_rng(seed).uniform(0.0, 1.0, size=shape)


def test_psnr_matches_its_definition():
    ref = _image()
    test = np.clip(ref + np.random.default_rng(1).normal(0, 0.02, ref.shape), 0, 1)
    mse = np.mean((test - ref) ** 2)
    assert metrics.psnr(test, ref, data_range=1.0) == pytest.approx(10 * math.log10(1 / mse))
    # the data range is a required keyword, never guessed from the data
    with pytest.raises(TypeError):
        metrics.psnr(test, ref)  # type: ignore[call-arg]
    assert metrics.psnr(ref, ref, data_range=1.0) == math.inf


def test_ssim_is_one_for_identical_and_falls_with_noise():
    ref = _image(shape=(32, 32, 3))
    assert metrics.ssim(ref, ref, data_range=1.0) == pytest.approx(1.0)
    noisy = np.clip(ref + np.random.default_rng(2).normal(0, 0.1, ref.shape), 0, 1)
    assert metrics.ssim(noisy, ref, data_range=1.0) < 0.95


def test_flip_is_zero_for_identical_and_positive_for_different():
    ref = _image(shape=(32, 32, 3)).astype(np.float32)
    mean, error_map = metrics.flip(ref, ref, dynamic_range="LDR")
    assert mean == pytest.approx(0.0, abs=1e-7) and error_map.shape == (32, 32)
    mean, _ = metrics.flip(1.0 - ref, ref, dynamic_range="LDR")
    assert mean > 0.1


def test_compare_works_in_srgb_and_counts_pixels_over_one_step():
    """Linear inputs: max abs and the 1/255 count are on the sRGB-encoded values."""
    encoded = np.full((10, 10, 3), 0.5)
    shifted = encoded.copy()
    shifted[:5, :5] += 2.0 / 255.0  # a quarter of the pixels, two 8-bit steps off
    m = metrics.compare(srgb_to_linear(shifted), srgb_to_linear(encoded))
    assert m.max_abs == pytest.approx(2.0 / 255.0, rel=1e-6)
    assert m.frac_over_1_255 == pytest.approx(0.25)
    mse = 0.25 * (2.0 / 255.0) ** 2
    assert m.psnr_db == pytest.approx(10 * math.log10(1.0 / mse), rel=1e-6)


def test_compare_clips_hdr_values_for_ldr_metrics_but_not_for_linear_ones():
    ref = np.full((8, 8, 3), 2.0)
    test = np.full((8, 8, 3), 3.0)
    m = metrics.compare(test, ref)
    assert m.psnr_db == math.inf and m.max_abs == 0.0  # both clip to white on a display
    assert m.max_abs_linear == pytest.approx(1.0) and m.linear_data_range == pytest.approx(2.0)


def test_compare_rejects_mismatched_or_non_finite_images():
    with pytest.raises(ValueError, match="same size"):
        metrics.compare(np.zeros((4, 4, 3)), np.zeros((4, 5, 3)))
    bad = np.zeros((4, 4, 3))
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        metrics.compare(bad, np.zeros((4, 4, 3)))


def test_masked_psnr_and_erosion():
    ref = np.zeros((6, 6, 3))
    test = ref.copy()
    test[0, 0] = 1.0  # outside the mask
    mask = metrics.erode(np.ones((6, 6), bool), pixels=1)
    assert mask.sum() == 16 and not mask[0].any() and not mask[:, -1].any()
    assert metrics.masked_psnr(test, ref, mask) == (math.inf, 0.0)
    psnr, peak = metrics.masked_psnr(test, ref, np.ones((6, 6), bool))
    assert peak == pytest.approx(1.0)
    assert psnr == pytest.approx(10 * math.log10(36 * 3 / 3))  # one pixel of 36, all channels
    assert all(math.isnan(v) for v in metrics.masked_psnr(test, ref, np.zeros((6, 6), bool)))


def test_laplacian_error_sees_kinks_not_smooth_offsets():
    """A ramp with a slope break (a Gouraud-like kink) scores; a constant offset does not."""
    x = np.linspace(0.2, 0.8, 40)
    smooth = srgb_to_linear(np.repeat(np.repeat(x[None, :, None], 40, 0), 3, 2))
    kinked_x = np.where(x < 0.5, x, 0.5 + 2.0 * (x - 0.5))
    kinked = srgb_to_linear(np.repeat(np.repeat(np.clip(kinked_x, 0, 1)[None, :, None], 40, 0), 3, 2))
    offset = srgb_to_linear(np.repeat(np.repeat((x + 0.05)[None, :, None], 40, 0), 3, 2))
    mask = np.ones((40, 40), bool)
    assert metrics.laplacian_error(offset, smooth, mask) < 1e-9
    assert metrics.laplacian_error(kinked, smooth, mask) > 1e-4


def test_an_all_black_reference_is_scored_instead_of_aborting_the_process():
    # HDR-FLIP takes its exposures from the reference; the library aborts on a black one (a
    # scene without light), so this runs in a process of its own
    import subprocess
    import sys

    code = (
        "import numpy as np; from crosscheck import metrics\n"
        "black = np.zeros((16, 16, 3)); grey = np.full((16, 16, 3), 0.25)\n"
        "a = metrics.compare(grey, black).as_dict(); b = metrics.compare(black, black).as_dict()\n"
        "print(a['flip_hdr'] > 0, b['flip_hdr'] == 0, a['flip_ldr'] > 0)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["True", "True", "True"]
