"""The limits of a scene file and the names of its choices.

The limits are documented in ``docs/scene-format.md`` and checked before anything is
allocated; the names are the ones used everywhere (scene files, options, the Mitsuba
converter, the report, the benchmarks: STYLE.md, principle 4).
"""

from __future__ import annotations

from ..primitives import PRIMITIVES
from .messages import KeyedError

MAX_SIDE_PX = 16384  # largest image side accepted
MAX_PIXELS = 2**26  # largest image accepted (67 Mpx, e.g. 8192 x 8192)
MAX_FACES = 2**22  # faces in a whole scene, all objects together (4 194 304)
MAX_VERTICES = 2**22  # vertices in a whole scene
MAX_CORNERS = 2**24  # face corners (vertex references) in a whole scene
MAX_OBJECTS = 4096
MAX_LIGHTS = 256
MAX_PRIMITIVE_FACES = 2**22  # all primitives together (a 2048 x 2048 sphere; built vectorised)
MAX_SCENE_BYTES = 2**20  # 1 MiB: TOML is parsed in Python; big meshes belong in mesh files
MAX_ABS = 1e9  # every number in a scene file lies in [-MAX_ABS, MAX_ABS]
MIN_LENGTH = 1e-12  # shortest direction vector accepted (it gets normalised)
MAX_STRING = 4096

SHADING_TECHNIQUES = ("flat", "gouraud", "phong")
SPECULAR_MODELS = ("blinn", "phong")
# how attributes are interpolated inside a polygon: the thesis' screen-space spans, spans corrected
# for perspective, or mean value coordinates of the face's corners (Floater 2003)
INTERPOLATIONS = ("scanline", "perspective", "mean-value")
# antialiasing: m x n subpixels (each 1..MAX_AA_SIDE, m * n <= MAX_AA_SAMPLES: a pixel's samples fit
# the scan's per-pixel scratch); where an edge pixel's surfaces are shaded
MAX_AA_SIDE = 8
MAX_AA_SAMPLES = 64
AA_SHADINGS = ("centre", "centroid", "per-sample")
DEFAULT_AA_SHADING = "centroid"  # closer to the area-coverage reference at silhouettes (docs/scene-format.md)
# shadows: the technique, how a transparent caster's volumes are built, the shadow map's options
SHADOW_TECHNIQUES = ("none", "volumes", "map")
TRANSPARENT_CASTERS = ("per-face", "silhouette")  # every surface crossed filters; the thesis' economy
SHADOW_MAP_FILTERS = ("none", "pcf")
MIN_SHADOW_MAP_RESOLUTION = 16  # texels per side of one map face (the filter's border must fit)
MAX_SHADOW_MAP_RESOLUTION = 8192
MAX_PCF_TAPS = 15  # taps per side of the percentage-closer filter's grid
TRANSPARENCY_MODELS = ("linear", "kay-greenberg")  # a material's kt: constant, or by the normal's slant
PRIMITIVE_KINDS = tuple(PRIMITIVES)  # the registry's order: sphere, cylinder, cone, cube, plane
LIGHT_KINDS = ("ambient", "point", "directional", "spot")
PROJECTIONS = ("perspective", "parallel")


def check_image_size(width: int, height: int) -> None:
    """Raise ``ValueError`` unless ``width x height`` is within the documented limits.

    The camera's validator calls it; it needs no pydantic, so a command line can check
    ``--width``/``--height`` the same way before anything is allocated.
    """
    for name, side in (("width", width), ("height", height)):
        if not 1 <= side <= MAX_SIDE_PX:
            raise KeyedError((name,), f"expected an integer in [1, {MAX_SIDE_PX}], got {side}")
    if width * height > MAX_PIXELS:
        raise KeyedError(
            ("width",),
            f"expected width * height at most {MAX_PIXELS} pixels, got {width} * {height}",
        )
