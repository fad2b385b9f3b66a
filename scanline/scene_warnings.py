"""What is legal in a scene but probably not what its author meant: warnings as data.

:func:`scene_warnings` returns one line per problem; the commands print each once on
stderr as ``PROG: warning: LINE`` (:func:`scanline.commands.print_warnings`) and go on.
Python's :mod:`warnings` module is not used: a warning here is part of the result (a test
asserts the lines), not a filterable event.
"""

from __future__ import annotations

from .scene.model import Scene

__all__ = ["DIRECT_LIGHTS", "scene_warnings"]

DIRECT_LIGHTS = ("point", "directional", "spot")


def scene_warnings(scene: Scene) -> tuple[str, ...]:
    """One line per problem of ``scene``, in scene order; empty when there is none.

    - the loader's own lines first (``Scene.load_warnings``: a Mitsuba XML element that has no
      counterpart in the thesis model);
    - ``no direct light: only ambient light reaches the objects``: objects but no point,
      directional or spot light (the image holds ``ka * Ia`` at most: black without ambient).

    A new check adds one line here; the transparency warning that issue 16 item 3 asked for until
    transparency was built is not needed: ``kt`` is rendered (``RenderOptions.transparency``).
    """
    lines = list(scene.load_warnings)  # what the loader could not map (Mitsuba XML), in file order
    if scene.objects and not any(light.kind in DIRECT_LIGHTS for light in scene.lights):
        lines.append("no direct light: only ambient light reaches the objects")
    return tuple(lines)
