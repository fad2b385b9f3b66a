"""The report's pictures: triptychs (scanline | Mitsuba | difference heat map) and PNG bytes."""

from __future__ import annotations

import io

import numpy as np

from . import metrics


def to_png(rgb_linear: np.ndarray) -> bytes:
    """PNG bytes of a linear image, sRGB-encoded."""
    return _png(metrics.encode_srgb(rgb_linear))


def triptych(test_linear: np.ndarray, reference_linear: np.ndarray, *, title: str = "") -> bytes:
    """PNG bytes: scanline | Mitsuba | difference heat map | colour bar, side by side.

    The heat map is the per-pixel max over channels of the sRGB-encoded ``|difference|``,
    through matplotlib's ``magma`` from 0 (black) to the bar's top, which is
    :func:`heat_scale` (the largest difference, at least 1/255); ``title`` is unused in the
    image (the HTML captions it).
    """
    from matplotlib import colormaps

    diff = metrics.difference_map(test_linear, reference_linear)
    vmax = heat_scale(diff)
    h, w = diff.shape
    gap = np.ones((h, max(2, w // 40), 3))
    heat = colormaps["magma"](np.clip(diff / vmax, 0.0, 1.0))[..., :3]
    bar = colormaps["magma"](np.linspace(1.0, 0.0, h))[:, None, :3].repeat(max(4, w // 16), 1)
    strip = np.concatenate(
        [metrics.encode_srgb(test_linear), gap, metrics.encode_srgb(reference_linear), gap,
         heat, gap, bar],
        axis=1,
    )  # fmt: skip
    return _png(strip)


def heat_scale(diff: np.ndarray) -> float:
    """Top of a heat map's colour bar: the largest difference, at least 1/255."""
    return max(float(diff.max()), metrics.ONE_LSB)


def _png(rgb01: np.ndarray) -> bytes:
    import matplotlib.image

    buf = io.BytesIO()
    matplotlib.image.imsave(buf, (np.clip(rgb01, 0, 1) * 255.0 + 0.5).astype(np.uint8), format="png")
    return buf.getvalue()
