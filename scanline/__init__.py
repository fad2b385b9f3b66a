"""Scanline-ProSIm: a clean-room scanline Z-buffer renderer after the 1992 thesis.

    >>> import scanline
    >>> frame = scanline.render(scanline.load_scene("scenes/thesis/spheres.toml"))
    >>> frame.rgb.shape
    (900, 900, 3)
"""

from .errors import InputError
from .scene import Scene, load_scene, parse_scene

__all__ = ["InputError", "Scene", "load_scene", "parse_scene"]

from .frame import Frame  # noqa: E402
from .image_io import read_image, write_image  # noqa: E402
from .render import RenderOptions, RenderPlan, render  # noqa: E402

__all__ += ["Frame", "RenderOptions", "RenderPlan", "read_image", "render", "write_image"]
