"""Scene files: the TOML schema, its validation, and the plain scene data the renderers read.

:func:`load_scene` validates a file against the schema and turns it into frozen dataclasses
of NumPy arrays (:class:`Scene`, :class:`Camera`, :class:`SceneObject`, :class:`Light`,
:class:`Material`) that both renderers (the scanline renderer and the Mitsuba converter)
read. ``docs/scene-format.md`` documents the format; ``docs/scene-schema.json`` is generated
from the schema (``python -m scanline.schema``).

Validation is strict and explains itself: every scalar goes through a checker (no silent
coercion: ``"512"`` is not a number, ``512.0`` is not an integer, ``true`` is not 1), every
alternative (a number *or* an RGB array, a name *or* a table) is a tagged union picked by the
shape of the input, and every mistake becomes one :class:`~scanline.errors.InputError` whose
key path points at the offending value, ``objects[2].material.kd[1]``. Size limits are
checked before anything is allocated.

The modules, by job:

=============  ==========================================================================
``model``      the plain dataclasses the pipeline stages import (NumPy only)
``limits``     the ``MAX_*`` limits and the names of the choices (``SHADING_TECHNIQUES``...)
``messages``   how values are shown in messages; the check error that knows its key
``fields``     the validated field types (``Real``, ``Int``, ``Vec``, ``Either``...)
``spec``       the pydantic models (``*Spec``), the schema itself
``errors``     pydantic's validation errors as one :class:`~scanline.errors.InputError`
``build``      ``load_scene``, ``parse_scene``, ``scene_from_spec``, ``scene_json_schema``
=============  ==========================================================================

Importing this package loads ``model`` and ``limits`` only; the names that need pydantic are
imported on first use, so a stage that imports ``Scene`` does not load the schema.
"""

from __future__ import annotations

import importlib

from .limits import (
    LIGHT_KINDS,
    MAX_ABS,
    MAX_CORNERS,
    MAX_FACES,
    MAX_LIGHTS,
    MAX_OBJECTS,
    MAX_PIXELS,
    MAX_PRIMITIVE_FACES,
    MAX_SCENE_BYTES,
    MAX_SIDE_PX,
    MAX_STRING,
    MAX_VERTICES,
    MIN_LENGTH,
    PRIMITIVE_KINDS,
    PROJECTIONS,
    SHADING_TECHNIQUES,
    SPECULAR_MODELS,
    check_image_size,
)
from .messages import KeyedError, show
from .model import NO_CUTOFF, Camera, Light, Material, Scene, SceneObject, rotation_deg, world_from_model

_LAZY_BY_MODULE = {  # the names that need pydantic, imported on first use
    ".build": ("load_scene", "parse_scene", "scene_from_spec", "scene_json_schema"),
    ".spec": (
        "AmbientSpec", "CameraSpec", "DirectionalSpec", "FlapsSpec", "LightSpec", "MaterialSpec",
        "ObjectSpec", "PointSpec", "RenderSpec", "SceneSpec", "SpotSpec",
    ),
    ".fields": (
        "Angle", "Coordinate", "Either", "Int", "NonNegative", "PathText", "Real", "Rgb", "Rotate",
        "Scale", "Text", "Transmittance", "Unit", "Vec", "Vec3",
    ),
    ".errors": ("input_error",),
}  # fmt: skip
_LAZY = {name: module for module, names in _LAZY_BY_MODULE.items() for name in names}

__all__ = [  # the eager names; the lazy ones follow
    "LIGHT_KINDS", "MAX_ABS", "MAX_CORNERS", "MAX_FACES", "MAX_LIGHTS", "MAX_OBJECTS", "MAX_PIXELS",
    "MAX_PRIMITIVE_FACES", "MAX_SCENE_BYTES", "MAX_SIDE_PX", "MAX_STRING", "MAX_VERTICES", "MIN_LENGTH",
    "PRIMITIVE_KINDS", "PROJECTIONS", "SHADING_TECHNIQUES", "SPECULAR_MODELS", "check_image_size",
    "KeyedError", "show",
    "NO_CUTOFF", "Camera", "Light", "Material", "Scene", "SceneObject", "rotation_deg", "world_from_model",
]  # fmt: skip
__all__ += list(_LAZY)


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name], __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
