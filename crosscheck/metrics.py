"""Image metrics of a test image against a reference, each in a stated colour space.

Inputs are always (H, W, 3) float arrays of **linear** RGB (what both renderers produce and what
OpenEXR holds); each function converts to the space its metric is defined on and says which:

- LDR metrics (``psnr_db``, ``ssim``, ``flip_ldr``, ``max_abs``, ``frac_over_1_255``) are computed
  on the sRGB-encoded image clipped to [0, 1] (what a display shows), with ``data_range = 1``.
- HDR metrics (``psnr_linear_db``, ``max_abs_linear``, ``flip_hdr``) on the linear values;
  ``data_range`` for the linear PSNR is the reference's maximum (stated in the result).

PSNR and SSIM come from scikit-image with an explicit ``data_range``; FLIP from NVIDIA's
``flip-evaluator`` (67 pixels per degree, its default).

References
----------
Wang, Z., Bovik, A. C., Sheikh, H. R., Simoncelli, E. P. (2004). Image quality assessment:
from error visibility to structural similarity. IEEE TIP 13(4).
Andersson, P., Nilsson, J., Akenine-Moller, T., Oskarsson, M., Astrom, K., Fairchild, M. D.
(2020). FLIP: A difference evaluator for alternating images. HPG.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from scanline.image_io import linear_to_srgb

ONE_LSB = 1.0 / 255.0


@dataclass(frozen=True)
class Metrics:
    """Scores of a test image against a reference (see the module docstring for spaces).

    ``psnr_db`` is ``inf`` for identical images.
    """

    psnr_db: float
    ssim: float
    flip_ldr: float
    max_abs: float
    frac_over_1_255: float
    psnr_linear_db: float
    max_abs_linear: float
    linear_data_range: float
    flip_hdr: float

    def as_dict(self) -> dict:
        return asdict(self)


def encode_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear RGB -> sRGB-encoded, clipped to [0, 1], float64 (the LDR metrics' space)."""
    return linear_to_srgb(np.asarray(linear, dtype=np.float64))


def _check(test: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    test = np.asarray(test, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    if test.shape != reference.shape or test.ndim != 3 or test.shape[2] != 3:
        raise ValueError(f"expected two (H, W, 3) images of the same size, got {test.shape} and {reference.shape}")
    if not (np.isfinite(test).all() and np.isfinite(reference).all()):
        raise ValueError("expected finite pixel values (found NaN or inf)")
    return test, reference


def psnr(test: np.ndarray, reference: np.ndarray, *, data_range: float) -> float:
    """PSNR in dB of two images already in the same space; ``inf`` when identical.

    Parameters
    ----------
    test, reference : (H, W, C) float
    data_range : float
        The span of the values (1 for sRGB-encoded [0, 1] data). Required, never guessed.
    """
    from skimage.metrics import peak_signal_noise_ratio

    if np.array_equal(test, reference):
        return math.inf
    return float(peak_signal_noise_ratio(reference, test, data_range=data_range))


def ssim(test: np.ndarray, reference: np.ndarray, *, data_range: float) -> float:
    """Mean SSIM (7 x 7 uniform window, colour channels separately) of two images in one space.

    Images smaller than 7 pixels on a side use the largest odd window that fits.
    """
    from skimage.metrics import structural_similarity

    side = min(test.shape[0], test.shape[1])
    window = min(7, side if side % 2 else side - 1)
    if window < 3:
        return 1.0 if np.array_equal(test, reference) else float("nan")
    return float(structural_similarity(reference, test, data_range=data_range, channel_axis=-1, win_size=window))


def flip(test: np.ndarray, reference: np.ndarray, *, dynamic_range: str) -> tuple[float, np.ndarray]:
    """Mean FLIP error and its (H, W) error map.

    Parameters
    ----------
    dynamic_range : {"LDR", "HDR"}
        ``"LDR"``: inputs sRGB-encoded in [0, 1]. ``"HDR"``: inputs linear, non-negative.
    """
    import flip_evaluator

    reference = np.ascontiguousarray(reference, dtype=np.float32)
    test = np.ascontiguousarray(test, dtype=np.float32)
    parameters = {}
    if dynamic_range == "HDR" and not np.any(reference > 0):
        # HDR-FLIP picks its exposures from the reference's luminance; an all-black reference
        # (a scene without light) has none, and the library aborts the process ("Start exposure
        # must be smaller than stop exposure"): take them from the test image, or, both black,
        # there is no error at all
        if not np.any(test > 0):
            return 0.0, np.zeros(reference.shape[:2])
        _, _, chosen = flip_evaluator.evaluate(test, reference, "HDR", applyMagma=False)
        parameters = {k: chosen[k] for k in ("startExposure", "stopExposure", "numExposures")}
    error_map, mean, _ = flip_evaluator.evaluate(
        reference, test, dynamic_range, inputsRGB=dynamic_range == "LDR", applyMagma=False, parameters=parameters
    )
    error_map = np.asarray(error_map, dtype=np.float64)
    if error_map.ndim == 3:
        error_map = error_map[..., 0]
    return float(mean), error_map


def compare(test_linear: np.ndarray, reference_linear: np.ndarray) -> Metrics:
    """All metrics of a test image against a reference, both (H, W, 3) linear RGB."""
    test, reference = _check(test_linear, reference_linear)
    test_srgb, reference_srgb = encode_srgb(test), encode_srgb(reference)
    diff_srgb = np.abs(test_srgb - reference_srgb)
    diff_linear = np.abs(test - reference)
    linear_range = float(max(reference.max(), 1e-12))
    flip_mean, _ = flip(test_srgb, reference_srgb, dynamic_range="LDR")
    flip_hdr_mean, _ = flip(np.maximum(test, 0.0), np.maximum(reference, 0.0), dynamic_range="HDR")
    return Metrics(
        psnr_db=psnr(test_srgb, reference_srgb, data_range=1.0),
        ssim=ssim(test_srgb, reference_srgb, data_range=1.0),
        flip_ldr=flip_mean,
        max_abs=float(diff_srgb.max()),
        frac_over_1_255=float(np.mean(diff_srgb.max(axis=-1) > ONE_LSB)),
        psnr_linear_db=psnr(test, reference, data_range=linear_range),
        max_abs_linear=float(diff_linear.max()),
        linear_data_range=linear_range,
        flip_hdr=flip_hdr_mean,
    )


def difference_map(test_linear: np.ndarray, reference_linear: np.ndarray) -> np.ndarray:
    """(H, W) per-pixel max over channels of ``|test - reference|``, sRGB-encoded space."""
    test, reference = _check(test_linear, reference_linear)
    return np.abs(encode_srgb(test) - encode_srgb(reference)).max(axis=-1)


def erode(mask: np.ndarray, *, pixels: int = 1) -> np.ndarray:
    """Binary erosion of an (H, W) mask by a (2 pixels + 1)-square (outside counts as False)."""
    out = np.asarray(mask, dtype=bool)
    for _ in range(pixels):
        padded = np.pad(out, 1, constant_values=False)
        h, w = out.shape
        out = np.ones_like(out)
        for dy in (0, 1, 2):
            for dx in (0, 1, 2):
                out &= padded[dy : dy + h, dx : dx + w]
    return out


def masked_psnr(test_linear: np.ndarray, reference_linear: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """LDR PSNR (dB, ``data_range = 1``) and max abs error over the pixels of an (H, W) mask.

    Both images are linear RGB; the scores are on the sRGB-encoded, clipped values. Returns
    ``(nan, nan)`` for an empty mask and ``(inf, 0)`` where the images agree exactly.
    """
    test, reference = _check(test_linear, reference_linear)
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return math.nan, math.nan
    diff = (encode_srgb(test) - encode_srgb(reference))[mask]
    mse = float(np.mean(diff**2))
    peak = float(np.abs(diff).max())
    return (math.inf if mse == 0.0 else 10.0 * math.log10(1.0 / mse)), peak


def laplacian_error(test_linear: np.ndarray, reference_linear: np.ndarray, mask: np.ndarray) -> float:
    """Mean ``|lap(test) - lap(reference)|`` of the sRGB-encoded luminance over a mask.

    ``lap`` is the 5-point discrete Laplacian (per pixel squared). It responds to kinks in
    the shading, the slope discontinuities across polygon edges that the eye exaggerates into
    Mach bands, and to missing or smeared highlights; smooth errors barely move it. Pixels
    within one pixel of the mask's edge are left out. ``nan`` for an empty mask.
    """
    test, reference = _check(test_linear, reference_linear)
    weights = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709 luminance of the encoded values

    def lap(img: np.ndarray) -> np.ndarray:
        y = encode_srgb(img) @ weights
        out = np.zeros_like(y)
        out[1:-1, 1:-1] = 4.0 * y[1:-1, 1:-1] - y[:-2, 1:-1] - y[2:, 1:-1] - y[1:-1, :-2] - y[1:-1, 2:]
        return out

    inner = erode(mask, pixels=1)
    if not inner.any():
        return math.nan
    return float(np.mean(np.abs(lap(test) - lap(reference))[inner]))
