"""Scanline-ProSIm: a clean-room scanline Z-buffer renderer after the 1992 thesis.

    >>> import scanline
    >>> frame = scanline.render(scanline.load_scene("scenes/thesis/spheres.toml"))
    >>> frame.rgb.shape
    (900, 900, 3)

The names below are imported on first use, so that ``import scanline.cli`` (the command line)
starts without loading Numba and pydantic until a command needs them.
"""

from __future__ import annotations

import importlib
import os

# Idle OpenMP workers sleep instead of spinning: on a small machine a spinning worker takes
# the core the next serial stage (or another process) needs, and a worker parked by the OS
# made a 400 x 400 frame wait 8 ms for it. Set before Numba loads libgomp; a user's own
# setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

_EXPORTS = {
    "InputError": ".errors",
    "Scene": ".scene",
    "load_scene": ".scene",
    "parse_scene": ".scene",
    "Frame": ".frame",
    "read_image": ".image_io",
    "write_image": ".image_io",
    "RenderOptions": ".pipeline",
    "RenderPlan": ".pipeline",
    "render": ".pipeline",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'scanline' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
