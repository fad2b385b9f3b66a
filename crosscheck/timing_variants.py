"""The variants of the thesis' timing table (section 5.4): the lights 1P, 1D and 1S, and transparency.

The thesis times one 760-face sphere at 400 x 400 under one point light (P), one directional
light (D) and one spot (S): Phong 19 s, 18 s and 20 s (``/work/shared/thesis/DIGEST.md``,
"Results reported"). It gives no parameters for the directional light or the spot, so they are
chosen here, once, for both the crosscheck report (claim 3) and
``benchmarks/thesis_timing.py``:

- the directional light travels along the line from the point light to the first object's
  centre, with the intensity the point light delivers there (``I * att(d)``), so the three
  images are lit alike and differ by the light's kind only;
- the spot sits where the point light is, aimed at the same centre, with both of the thesis'
  spot factors [4.3.3], the Phong falloff ``cos^c`` with :data:`SPOT_EXPONENT` = 4 and a Warn
  cone of :data:`SPOT_CUTOFF_DEG` = 35 degrees. The thesis notes the spot as the slowest light
  of its table, so the variant pays for both factors; the cone is wider than the sphere seen
  from the light (10.3 degrees on ``scenes/thesis/timing-sphere.toml``) and the falloff gentle
  (``cos^4`` >= 0.93 on the sphere), so the spot lights the whole visible sphere as the point
  light does and the timing measures the light's evaluation, not a smaller lit area. These
  are the values ``benchmarks/thesis_timing.py`` has published its measured table with; the
  report's former exponent 10 and 30-degree cone were a second, independent choice.

The table's transparency rows (flat 24 s, Gouraud 26 s, Phong 34 s against 14, 16 and 19 s
opaque: claim 4) time the same sphere made transparent; the thesis gives no coefficient, so
:func:`transparent_variant` takes linear ``kt`` = :data:`TIMING_KT` = 0.5 on every object.
Every covered pixel of the transparent sphere then holds two layers (its front and its back
face, which a transparent closed object does not cull) over the background.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from scanline.scene import Light, Scene

#: Phong spot exponent ``c`` of the 1S variant.
SPOT_EXPONENT = 4.0
#: Warn cone half-angle (degrees) of the 1S variant.
SPOT_CUTOFF_DEG = 35.0
#: Linear kt of the transparency rows' sphere (per channel).
TIMING_KT = 0.5
#: The table's light kinds, in its order (1P, 1D, 1S).
LIGHT_KINDS = ("point", "directional", "spot")


def light_variants(scene: Scene) -> dict[str, Scene]:
    """The scene with its one point light as a point, a directional light and a spot.

    Parameters
    ----------
    scene : Scene
        A scene with exactly one point light (other lights, such as the ambient one, stay).

    Returns
    -------
    dict of str to Scene
        ``{"point": scene, "directional": ..., "spot": ...}`` (see the module docstring);
        empty when the scene has no objects or not exactly one point light.
    """
    points = [light for light in scene.lights if light.kind == "point"]
    if len(points) != 1 or not scene.objects:
        return {}
    point = points[0]
    target = scene.objects[0].world_from_model[:3, 3]
    to_target = target - point.position
    distance = float(np.linalg.norm(to_target))
    axis = to_target / distance
    c0, c1, c2 = (float(c) for c in point.attenuation)
    sun = Light("directional", point.intensity / (c0 + c1 * distance + c2 * distance**2), direction=axis)
    spot = dataclasses.replace(point, kind="spot", direction=axis, exponent=SPOT_EXPONENT, cutoff_deg=SPOT_CUTOFF_DEG)
    return {
        kind: dataclasses.replace(scene, lights=tuple(light if x is point else x for x in scene.lights))
        for kind, light in zip(LIGHT_KINDS, (point, sun, spot), strict=True)
    }


def transparent_variant(scene: Scene, *, kt: float = TIMING_KT) -> Scene:
    """The scene with every object's material linearly transparent with ``kt`` (the thesis'
    transparency rows; the opaque scene is the other side of the ratio)."""
    objects = tuple(
        dataclasses.replace(o, material=dataclasses.replace(o.material, kt=np.full(3, float(kt)),
                                                            transparency="linear", kt_min=None, kt_max=None))
        for o in scene.objects
    )  # fmt: skip
    return dataclasses.replace(scene, objects=objects)
