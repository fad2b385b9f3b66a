"""The rendered frame: linear RGB and optional AOVs (plain data returned by ``render``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

AOV_NAMES = ("depth", "normal", "object", "face", "coverage")


@dataclass(frozen=True)
class Frame:
    """A rendered image.

    Attributes
    ----------
    rgb : (H, W, 3) float32
        Linear RGB.
    aovs : dict
        Only the AOVs asked for:
        ``"depth"`` (H, W) float32, camera-space distance along the view axis (0 on background);
        ``"normal"`` (H, W, 3) float32, unit shading normal in camera space (0 on background);
        ``"object"`` (H, W) int32, object index in scene order (-1 on background);
        ``"face"`` (H, W) int32, face index inside the object's mesh (-1 on background);
        ``"coverage"`` (H, W) int32, a diagnostic: how many polygon spans cover the pixel
        centre, at any depth (0 on background).
    plan : RenderPlan
        What ran and why.
    timings_ms : dict
        Wall time of every stage in milliseconds, and ``"total"``.
    buffers : dict or None
        The scan's own output arrays, for ``render(..., out=frame)`` to reuse.
    """

    rgb: np.ndarray
    aovs: dict = field(default_factory=dict)
    plan: object = None
    timings_ms: dict = field(default_factory=dict)
    buffers: dict | None = field(default=None, repr=False)

    @property
    def height_px(self) -> int:
        return self.rgb.shape[0]

    @property
    def width_px(self) -> int:
        return self.rgb.shape[1]
