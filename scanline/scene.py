"""Scene files: the TOML schema, its validation, and the plain scene data the renderer reads.

The schema is written with pydantic models (``*Spec``); :func:`load_scene` validates a file
against them and turns it into frozen dataclasses of NumPy arrays (:class:`Scene`,
:class:`Camera`, :class:`SceneObject`, :class:`Light`, :class:`Material`) that both renderers
(the scanline renderer and the Mitsuba converter) read. ``docs/scene-format.md`` documents
the format; ``docs/scene-schema.json`` is generated from these models
(``python -m scanline.schema``).

Validation is strict and explains itself: every scalar goes through a checker of this module
(no silent coercion: ``"512"`` is not a number, ``512.0`` is not an integer, ``true`` is not 1),
every alternative (a number *or* an RGB array, a name *or* a table) is a tagged union picked by
the shape of the input, and every mistake becomes one :class:`~scanline.errors.InputError`
whose key path points at the offending value, ``objects[2].material.kd[1]``. Size limits are
checked before anything is allocated.
"""

from __future__ import annotations

import datetime
import math
import tomllib
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    model_validator,
)
from pydantic.fields import FieldInfo

from . import mesh as primitives
from .errors import InputError, key_path
from .mesh import Mesh, mesh_from_faces
from .mesh_io import MAX_MESH_BYTES, MeshBudget, read_bounded, read_mesh

# --- limits (documented in docs/scene-format.md, checked before allocating) ----------------------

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

SHADING_TECHNIQUES = ("flat", "gouraud", "phong")  # the names used everywhere (STYLE.md)
SPECULAR_MODELS = ("blinn", "phong")
PRIMITIVE_KINDS = ("sphere", "cylinder", "cone", "cube", "plane")
LIGHT_KINDS = ("ambient", "point", "directional", "spot")


class _KeyedError(ValueError):
    """A check that knows the key it is about, relative to the value being validated."""

    def __init__(self, location: tuple, message: str) -> None:
        super().__init__(message)
        self.location = tuple(location)


# --- how values are shown in messages ----------------------------------------------------------


def show(value: Any) -> str:
    """A short, TOML-flavoured rendering of a value for an error message."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value) if abs(value) < 10**30 else f"an integer of {len(str(abs(value)))} digits"
    if isinstance(value, float):
        if value != value:
            return "nan"
        return {math.inf: "inf", -math.inf: "-inf"}.get(value, repr(value))
    if isinstance(value, str):
        text = value if len(value) <= 40 else value[:37] + "..."
        return '"' + text.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return f"an array of {len(value)}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, datetime.date | datetime.time):
        return f"a date/time ({value.isoformat()})"
    return type(value).__name__


def _g(x: float) -> str:
    return f"{x:g}"


# --- scalar checkers: each one returns the clean value or raises one clear message --------------


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _real_checker(lo: float, hi: float, *, lo_open: bool, hi_open: bool) -> Callable:
    left, right = "(" if lo_open else "[", ")" if hi_open else "]"
    wanted = f"a number in {left}{_g(lo)}, {_g(hi)}{right}"

    def check(value: Any) -> float:
        if not _is_number(value):
            raise _KeyedError((), f"expected {wanted}, got {show(value)}")
        try:
            x = float(value)
        except OverflowError:
            raise _KeyedError((), f"expected {wanted}, got {show(value)}") from None
        if not math.isfinite(x):
            raise _KeyedError((), f"expected a finite number ({wanted}), got {show(x)}")
        if x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
            raise _KeyedError((), f"expected {wanted}, got {show(value)}")
        return x

    return check


def Real(lo: float = -MAX_ABS, hi: float = MAX_ABS, *, lo_open: bool = False, hi_open: bool = False) -> Any:
    """A finite float in a range; ints are accepted, bools and strings are not."""
    bounds = {("gt" if lo_open else "ge"): lo, ("lt" if hi_open else "le"): hi}
    check = _real_checker(lo, hi, lo_open=lo_open, hi_open=hi_open)
    return Annotated[float, Field(allow_inf_nan=False, **bounds), BeforeValidator(check)]


def Int(lo: int, hi: int, what: str = "") -> Any:
    """An integer in ``[lo, hi]``; floats (even ``3.0``) and bools are not integers."""
    wanted = what or f"an integer in [{lo}, {hi}]"

    def check(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise _KeyedError((), f"expected {wanted}, got {show(value)}")
        return value

    return Annotated[int, Field(ge=lo, le=hi), BeforeValidator(check)]


def _string(value: Any) -> str:
    if not isinstance(value, str):
        raise _KeyedError((), f"expected a string, got {show(value)}")
    if len(value) > MAX_STRING:
        raise _KeyedError((), f"expected a string of at most {MAX_STRING} characters")
    return value


Text = Annotated[str, Field(max_length=MAX_STRING), BeforeValidator(_string)]


def _path_string(value: Any) -> str:
    value = _string(value)
    if not value or "\0" in value:
        raise _KeyedError((), f"expected a file path, got {show(value)}")
    return value


PathText = Annotated[str, Field(min_length=1, max_length=MAX_STRING), BeforeValidator(_path_string)]


def _array_of(count: int, what: str) -> Callable:
    def check(value: Any) -> Any:
        if not isinstance(value, list | tuple):
            raise _KeyedError((), f"expected an array of {count} {what}, got {show(value)}")
        if len(value) != count:
            raise _KeyedError((), f"expected an array of {count} {what}, got an array of {len(value)}")
        return value

    return check


def Vec(item: Any, count: int = 3, what: str = "numbers") -> Any:
    """A fixed-length array; its items are checked one by one (errors name ``key[i]``)."""
    return Annotated[tuple[(item,) * count], BeforeValidator(_array_of(count, what))]


def _shape_of(value: Any) -> str | None:
    if _is_number(value):
        return "number"
    if isinstance(value, list | tuple):
        return "array"
    if isinstance(value, dict):
        return "table"
    if isinstance(value, str):
        return "string"
    return None


def Either(first: Any, first_tag: str, second: Any, second_tag: str, expected: str) -> Any:
    """A union chosen by the shape of the input (number, array, table or string).

    Only the chosen member is validated, so its errors keep their exact key paths; an input
    of neither shape gets ``expected``.
    """

    def pick(value: Any) -> str | None:
        shape = _shape_of(value)
        return shape if shape in (first_tag, second_tag) else None

    return Annotated[
        Annotated[first, Tag(first_tag)] | Annotated[second, Tag(second_tag)],
        Discriminator(pick, custom_error_type="shape", custom_error_message=expected),
    ]


Coordinate = Real()
Vec3 = Vec(Coordinate)
NonNegative = Real(0.0, MAX_ABS)
Unit = Real(0.0, 1.0)
Rgb = Either(
    NonNegative, "number", Vec(NonNegative, 3, "numbers [r, g, b]"), "array",
    "expected a number or an array [r, g, b] of 3 numbers",
)  # fmt: skip
Transmittance = Either(
    Unit, "number", Vec(Unit, 3, "numbers [r, g, b]"), "array",
    "expected a number in [0, 1] or an array [r, g, b] of 3 such numbers",
)  # fmt: skip
Angle = Real(-1e6, 1e6)


def _nonzero_scale(value: Any) -> Any:
    if _is_number(value) and not isinstance(value, bool) and value == 0:
        raise _KeyedError((), "expected a non-zero scale factor, got 0")
    return value


ScaleFactor = Annotated[Real(), BeforeValidator(_nonzero_scale)]
Scale = Either(
    ScaleFactor, "number", Vec(ScaleFactor, 3, "numbers [sx, sy, sz]"), "array",
    "expected a number or an array [sx, sy, sz] of 3 numbers",
)  # fmt: skip
Rotate = Either(
    Vec(Angle, 3, "angles [x, y, z] in degrees"), "array",
    dict[Literal["x", "y", "z"], Angle], "table",
    "expected an array [x, y, z] of angles in degrees or a table such as {y = 30, x = 10}",
)  # fmt: skip


def _length(v: tuple[float, float, float]) -> float:
    return float(np.linalg.norm(np.asarray(v, dtype=np.float64)))


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --- the schema -------------------------------------------------------------------------------


class CameraSpec(_Strict):
    """``[camera]``: where the eye is and what the image is."""

    eye: Vec3 = Field(description="Eye position, world space.")
    look_at: Vec3 = Field(description="Centre of interest, world space.")
    up: Vec3 = Field((0.0, 1.0, 0.0), description="Up direction, world space; not along the view.")
    projection: Literal["perspective", "parallel"] = "perspective"
    fov: Real(0.0, 180.0, lo_open=True, hi_open=True) = Field(
        40.0, description="Vertical field of view in degrees (perspective)."
    )
    view_height: Real(1e-9, MAX_ABS) = Field(2.0, description="Height of the view in world units (parallel).")
    width: Int(1, MAX_SIDE_PX) = Field(512, description="Image width in pixels.")
    height: Int(1, MAX_SIDE_PX) = Field(512, description="Image height in pixels.")
    near: Real(1e-9, MAX_ABS) = Field(1e-3, description="Near clipping distance along the view axis, world units.")
    background: Rgb = Field(0.0, description="Background colour, linear RGB.")

    @model_validator(mode="after")
    def _check(self) -> CameraSpec:
        forward = np.subtract(self.look_at, self.eye)
        if np.linalg.norm(forward) < MIN_LENGTH:
            raise _KeyedError(("look_at",), "expected look_at away from eye (the view direction)")
        if _length(self.up) < MIN_LENGTH:
            raise _KeyedError(("up",), f"expected a direction of length at least {MIN_LENGTH:g}")
        f = forward / np.linalg.norm(forward)
        u = np.asarray(self.up) / _length(self.up)
        if np.linalg.norm(np.cross(f, u)) < 1e-9:
            raise _KeyedError(("up",), "expected up not parallel to the view direction")
        check_image_size(self.width, self.height)
        return self


def check_image_size(width: int, height: int) -> None:
    """Raise ``ValueError`` unless ``width x height`` is within the documented limits.

    The command line calls it for ``--width``/``--height`` before anything is allocated.
    """
    for name, side in (("width", width), ("height", height)):
        if not 1 <= side <= MAX_SIDE_PX:
            raise _KeyedError((name,), f"expected an integer in [1, {MAX_SIDE_PX}], got {side}")
    if width * height > MAX_PIXELS:
        raise _KeyedError(
            ("width",),
            f"expected width * height at most {MAX_PIXELS} pixels, got {width} * {height}",
        )


class MaterialSpec(_Strict):
    """A surface: the thesis' ``ka``, ``kd``, ``ks``, ``n`` and ``kt`` (RGB or one grey value)."""

    ka: Rgb = Field(0.1, description="Ambient reflectance, linear RGB.")
    kd: Rgb = Field(0.7, description="Diffuse reflectance, linear RGB.")
    ks: Rgb = Field(0.0, description="Specular reflectance, linear RGB.")
    n: Real(0.0, 1e6) = Field(10.0, description="Highlight exponent.")
    kt: Transmittance = Field(0.0, description="Transmittance: the fraction passed from behind.")


MaterialRef = Either(
    Text, "string", MaterialSpec, "table",
    "expected the name of a material in [materials] or a table of ka, kd, ks, n, kt",
)  # fmt: skip

# which object keys belong to which source of geometry
_PRIMITIVE_PARAMETERS = {
    "sphere": ("slices", "stacks"),
    "cylinder": ("sides",),
    "cone": ("sides",),
    "cube": (),
    "plane": ("divisions",),
}


def primitive_counts(kind: str, params: dict) -> tuple[int, int, int]:
    """``(vertices, faces, corners)`` that a primitive will have, computed without building it."""
    if kind == "sphere":
        s, t = params["slices"], params["stacks"]
        return s * (t - 1) + 2, s * t, 6 * s + 4 * s * (t - 2)
    if kind == "cylinder":
        n = params["sides"]
        return 2 * n, n + 2, 6 * n
    if kind == "cone":
        n = params["sides"]
        return n + 1, n + 1, 4 * n
    if kind == "cube":
        return 8, 6, 24
    d = params["divisions"]
    return (d + 1) ** 2, d * d, 4 * d * d


class ObjectSpec(_Strict):
    """``[[objects]]``: one of a primitive, a mesh file or an inline mesh, placed and shaded."""

    name: Text | None = None
    primitive: Literal[PRIMITIVE_KINDS] | None = None
    slices: Int(3, 4096) = Field(38, description="Sphere: divisions around the y axis.")
    stacks: Int(2, 4096) = Field(20, description="Sphere: divisions from pole to pole.")
    sides: Int(3, 65536) = Field(20, description="Cylinder and cone: sides around the y axis.")
    divisions: Int(1, 2048) = Field(1, description="Plane: quads along each side.")
    mesh: PathText | None = Field(None, description="An OBJ or PLY file, relative to the scene file's folder.")
    points: list[Vec3] | None = Field(None, description="Inline mesh: vertex positions.")
    faces: list[list[Int(0, MAX_CORNERS, "a point index (an integer from 0)")]] | None = Field(
        None, description="Inline mesh: faces as lists of point indices (from 0), 3 or more."
    )
    scale: Scale = Field(1.0, description="Scale factor, or one per axis.")
    rotate: Rotate = Field(
        (0.0, 0.0, 0.0),
        description="Degrees about x, y, z: an array (x, then y, then z) or a table (in order).",
    )
    translate: Vec3 = Field((0.0, 0.0, 0.0), description="Translation, world units.")
    shading: Literal[SHADING_TECHNIQUES] = "phong"
    crease_angle: Real(0.0, 180.0) = Field(
        60.0, description="Faces meeting below this angle (degrees) share vertex normals."
    )
    type: Literal["closed", "open"] = Field("closed", description="Back faces are dropped on closed objects.")
    material: MaterialRef = Field(default_factory=MaterialSpec, description="A material name or an inline material.")

    @model_validator(mode="after")
    def _one_source(self) -> ObjectSpec:
        given = [k for k in ("primitive", "mesh", "points") if getattr(self, k) is not None]
        if self.faces is not None and self.points is None:
            raise _KeyedError(("points",), "required key is missing (faces need points)")
        if len(given) != 1:
            raise _KeyedError(
                (),
                "expected exactly one of primitive, mesh or points (with faces), got "
                + (" and ".join(given) or "none"),
            )
        if self.points is not None and self.faces is None:
            raise _KeyedError(("faces",), "required key is missing (points need faces)")
        allowed = _PRIMITIVE_PARAMETERS.get(self.primitive, ())
        for key in ("slices", "stacks", "sides", "divisions"):
            if key in self.model_fields_set and key not in allowed:
                owners = [k for k, v in _PRIMITIVE_PARAMETERS.items() if key in v]
                what = f'primitive "{self.primitive}"' if self.primitive else "a non-primitive"
                raise _KeyedError((key,), f"unknown key for {what} ({key} belongs to {' and '.join(owners)})")
        if self.points is not None:
            for f, face in enumerate(self.faces):
                if len(face) < 3:
                    raise _KeyedError(
                        ("faces", f),
                        f"expected a face of at least 3 point indices, got {len(face)}",
                    )
                for c, index in enumerate(face):
                    if index >= len(self.points):
                        raise _KeyedError(
                            ("faces", f, c),
                            f"expected a point index in 0..{len(self.points) - 1}, got {index}",
                        )
        return self

    def primitive_parameters(self) -> dict:
        return {key: getattr(self, key) for key in _PRIMITIVE_PARAMETERS[self.primitive]}


class AmbientSpec(_Strict):
    """``type = "ambient"``: ``Ia``, lights every surface by ``Ia * ka``."""

    type: Literal["ambient"]
    intensity: Rgb = Field(1.0, description="Ia, linear RGB.")


def _check_attenuation(value: tuple[float, float, float]) -> None:
    if max(value) < 1e-9:
        raise _KeyedError(("attenuation",), "expected at least one of c0, c1, c2 to be 1e-09 or more")


def _check_direction(value: tuple[float, float, float]) -> None:
    if _length(value) < MIN_LENGTH:
        raise _KeyedError(("direction",), f"expected a non-zero direction (length at least {MIN_LENGTH:g})")


Attenuation = Annotated[
    Vec(NonNegative, 3, "numbers [c0, c1, c2]"),
    Field(description="att = 1 / (c0 + c1 d + c2 d^2); the default is the thesis' 1/d."),
]


class PointSpec(_Strict):
    """``type = "point"``: a lamp at ``position``; ``attenuation = [c0, c1, c2]``."""

    type: Literal["point"]
    position: Vec3
    intensity: Rgb = Field(1.0, description="Ii, linear RGB.")
    attenuation: Attenuation = (0.0, 1.0, 0.0)

    @model_validator(mode="after")
    def _check(self) -> PointSpec:
        _check_attenuation(self.attenuation)
        return self


class DirectionalSpec(_Strict):
    """``type = "directional"``: a sun; ``direction`` is where its light travels."""

    type: Literal["directional"]
    direction: Vec3 = Field(description="Where the light travels, world space.")
    intensity: Rgb = Field(1.0, description="Ii, linear RGB.")

    @model_validator(mode="after")
    def _check(self) -> DirectionalSpec:
        _check_direction(self.direction)
        return self


Range = Vec(Coordinate, 2, "numbers [min, max]")


class FlapsSpec(_Strict):
    """Warn's flaps: world-space ranges ``[min, max]`` outside which the spot does nothing."""

    x: Range | None = None
    y: Range | None = None
    z: Range | None = None

    @model_validator(mode="after")
    def _ordered(self) -> FlapsSpec:
        for axis in "xyz":
            pair = getattr(self, axis)
            if pair is not None and pair[0] > pair[1]:
                raise _KeyedError(
                    (axis,),
                    f"expected [min, max] with min <= max, got [{_g(pair[0])}, {_g(pair[1])}]",
                )
        return self


class SpotSpec(_Strict):
    """``type = "spot"``: a point light along ``direction`` with Phong and/or Warn falloff."""

    type: Literal["spot"]
    position: Vec3
    direction: Vec3 = Field(description="The spot axis: where the light travels, world space.")
    intensity: Rgb = Field(1.0, description="Ii, linear RGB.")
    attenuation: Attenuation = (0.0, 1.0, 0.0)
    exponent: Real(0.0, 1e6) = Field(0.0, description="Phong spot exponent c of cos(gamma)^c.")
    cutoff: Real(0.0, 180.0) | None = Field(None, description="Warn cone half-angle in degrees; no cone when absent.")
    flaps: FlapsSpec | None = None

    @model_validator(mode="after")
    def _check(self) -> SpotSpec:
        _check_direction(self.direction)
        _check_attenuation(self.attenuation)
        return self


LightSpec = Annotated[AmbientSpec | PointSpec | DirectionalSpec | SpotSpec, Field(discriminator="type")]


class RenderSpec(_Strict):
    """``[render]``: options of the illumination model that hold for the whole scene."""

    specular: Literal[SPECULAR_MODELS] = Field(
        "blinn", description='"blinn": half-way vector (the thesis\' code); "phong": mirror.'
    )


class SceneSpec(_Strict):
    """A whole scene file."""

    camera: CameraSpec
    materials: dict[str, MaterialSpec] = Field(default_factory=dict)
    objects: list[ObjectSpec] = Field(default_factory=list)
    lights: list[LightSpec] = Field(default_factory=list)
    render: RenderSpec = Field(default_factory=RenderSpec)

    @model_validator(mode="after")
    def _check(self) -> SceneSpec:
        if len(self.objects) > MAX_OBJECTS:
            raise _KeyedError(("objects",), f"expected at most {MAX_OBJECTS} objects")
        if len(self.lights) > MAX_LIGHTS:
            raise _KeyedError(("lights",), f"expected at most {MAX_LIGHTS} lights")
        for i, obj in enumerate(self.objects):
            if isinstance(obj.material, str) and obj.material not in self.materials:
                known = ", ".join(sorted(self.materials)) or "none defined"
                raise _KeyedError(
                    ("objects", i, "material"),
                    f"expected the name of a material in [materials] ({known}), got {show(obj.material)}",
                )
        # the budget of what can be counted before building anything
        budget = MeshBudget(faces=MAX_FACES, vertices=MAX_VERTICES, corners=MAX_CORNERS)
        primitive_faces = 0
        for i, obj in enumerate(self.objects):
            if obj.primitive is not None:
                counts = primitive_counts(obj.primitive, obj.primitive_parameters())
                primitive_faces += counts[1]
                if primitive_faces > MAX_PRIMITIVE_FACES:
                    raise _KeyedError(
                        ("objects", i),
                        f"expected primitives of at most {MAX_PRIMITIVE_FACES} faces in all, got "
                        f"{primitive_faces} with this one (use a mesh file for more)",
                    )
            elif obj.points is not None:
                counts = (len(obj.points), len(obj.faces), sum(len(f) for f in obj.faces))
            else:
                continue
            problem = budget.take(*counts)
            if problem:
                raise _KeyedError(("objects", i), problem)
        return self


# --- the plain data the renderers read ---------------------------------------------------------


def _rgb(value) -> np.ndarray:
    out = np.empty(3, dtype=np.float64)
    out[:] = value
    return out


@dataclass(frozen=True)
class Camera:
    """A pinhole (perspective) or orthographic (parallel) camera.

    Attributes
    ----------
    eye, look_at, up : (3,) float64, world space
    projection : {"perspective", "parallel"}
    fov_deg : float
        Vertical field of view in degrees (perspective).
    view_height : float
        Height of the view in world units (parallel).
    width_px, height_px : int
        Image size in pixels.
    near : float
        Near clipping distance along the view axis, world units.
    background_linear : (3,) float64, linear RGB
    """

    eye: np.ndarray
    look_at: np.ndarray
    up: np.ndarray
    projection: str
    fov_deg: float
    view_height: float
    width_px: int
    height_px: int
    near: float
    background_linear: np.ndarray


@dataclass(frozen=True)
class Material:
    """Surface coefficients, each (3,) float64 linear RGB, and the highlight exponent ``n``."""

    ka: np.ndarray
    kd: np.ndarray
    ks: np.ndarray
    n: float
    kt: np.ndarray
    name: str = ""


@dataclass(frozen=True)
class SceneObject:
    """One object: its mesh in model space, its placement, its surface and how it is shaded.

    Attributes
    ----------
    world_from_model : (4, 4) float64
        Scale, then the rotations in the order written, then the translation.
    primitive : dict or None
        ``{"kind": "sphere", "slices": 38, "stacks": 20}`` when the mesh is a tessellated
        primitive (the crosscheck harness renders the analytic shape from it), else None.
    """

    name: str
    mesh: Mesh
    world_from_model: np.ndarray
    material: Material
    shading: str
    crease_angle_deg: float
    closed: bool
    primitive: dict | None = None


@dataclass(frozen=True)
class Light:
    """A light source of the thesis' model (see CONVENTIONS.md).

    Attributes
    ----------
    kind : {"ambient", "point", "directional", "spot"}
    intensity : (3,) float64, linear RGB
    position : (3,) float64, world space (point, spot), else zeros
    direction : (3,) float64 unit, world space: where the light travels (directional) or the
        spot axis (spot), else zeros
    attenuation : (3,) float64 ``c0, c1, c2`` of ``1 / (c0 + c1 d + c2 d^2)``
    exponent : float
        Phong spot exponent ``c`` (0: no Phong falloff).
    cutoff_deg : float or None
        Warn cone half-angle in degrees (None: no cone).
    flaps : (3, 2) float64
        World-space ``[min, max]`` per axis; ``-inf, inf`` where unbounded.
    """

    kind: str
    intensity: np.ndarray
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    direction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    attenuation: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    exponent: float = 0.0
    cutoff_deg: float | None = None
    flaps: np.ndarray = field(default_factory=lambda: np.array([[-np.inf, np.inf]] * 3, dtype=np.float64))

    @property
    def has_flaps(self) -> bool:
        return bool(np.isfinite(self.flaps).any())


@dataclass(frozen=True)
class Scene:
    """A validated scene, ready to render."""

    camera: Camera
    objects: tuple[SceneObject, ...]
    lights: tuple[Light, ...]
    specular: str = "blinn"
    path: Path | None = None

    @property
    def face_count(self) -> int:
        return sum(o.mesh.face_count for o in self.objects)


# --- building the plain data -------------------------------------------------------------------


def rotation_deg(axis: str, angle_deg: float) -> np.ndarray:
    """4 x 4 right-handed rotation about a world axis, in degrees."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m = np.eye(4)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def world_from_model(scale, rotate, translate) -> np.ndarray:
    """Scale, then rotate (in the order given), then translate; as one 4 x 4 matrix.

    ``rotate`` is ``[x, y, z]`` degrees (applied x, then y, then z) or a mapping such as
    ``{"y": 30, "x": 10}`` (applied in its order: y, then x).
    """
    m = np.diag([*np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,)), 1.0])
    steps = rotate.items() if isinstance(rotate, dict) else zip("xyz", rotate, strict=True)
    for axis, angle in steps:
        if angle:
            m = rotation_deg(axis, angle) @ m  # each rotation applies after the previous ones
    t = np.eye(4)
    t[:3, 3] = translate
    return t @ m


def _camera(spec: CameraSpec) -> Camera:
    return Camera(
        eye=np.array(spec.eye, dtype=np.float64),
        look_at=np.array(spec.look_at, dtype=np.float64),
        up=np.array(spec.up, dtype=np.float64),
        projection=spec.projection,
        fov_deg=float(spec.fov),
        view_height=float(spec.view_height),
        width_px=int(spec.width),
        height_px=int(spec.height),
        near=float(spec.near),
        background_linear=_rgb(spec.background),
    )


def _material(spec: MaterialSpec, name: str = "") -> Material:
    return Material(
        ka=_rgb(spec.ka), kd=_rgb(spec.kd), ks=_rgb(spec.ks), n=float(spec.n), kt=_rgb(spec.kt),
        name=name,
    )  # fmt: skip


def _mesh_file(spec: ObjectSpec, base: Path, source: Path, key: str, budget: MeshBudget) -> Mesh:
    path = base / spec.mesh
    try:
        found = path.is_file()
        folder = not found and path.is_dir()
    except (OSError, ValueError):  # a name too long for the file system
        found = folder = False
    if not found:
        what = "not a folder" if folder else f"{path} not found"
        raise InputError(source, f"{key}.mesh", f"expected an existing mesh file, {what}")
    if path.suffix.lower() not in (".obj", ".ply"):
        raise InputError(
            source,
            f"{key}.mesh",
            f"expected a mesh file ending in .obj or .ply, got {show(spec.mesh)}",
        )
    return read_mesh(path, budget=budget)


def _object_mesh(spec: ObjectSpec, base: Path, source: Path, key: str, budget: MeshBudget) -> tuple[Mesh, dict | None]:
    if spec.primitive is not None:
        params = spec.primitive_parameters()
        mesh = primitives.PRIMITIVES[spec.primitive](**params)
        return mesh, {"kind": spec.primitive, **params}
    if spec.mesh is not None:
        return _mesh_file(spec, base, source, key, budget), None
    points = np.array(spec.points, dtype=np.float64).reshape(-1, 3)
    return mesh_from_faces(points, spec.faces), None


def _unit(v) -> np.ndarray:
    d = np.array(v, dtype=np.float64)
    return d / np.linalg.norm(d)


def _light(spec) -> Light:
    intensity = _rgb(spec.intensity)
    if isinstance(spec, AmbientSpec):
        return Light("ambient", intensity)
    if isinstance(spec, DirectionalSpec):
        return Light("directional", intensity, direction=_unit(spec.direction))
    position = np.array(spec.position, dtype=np.float64)
    attenuation = np.array(spec.attenuation, dtype=np.float64)
    if isinstance(spec, PointSpec):
        return Light("point", intensity, position=position, attenuation=attenuation)
    flaps = np.array([[-np.inf, np.inf]] * 3, dtype=np.float64)
    if spec.flaps is not None:
        for a, axis in enumerate("xyz"):
            if getattr(spec.flaps, axis) is not None:
                flaps[a] = getattr(spec.flaps, axis)
    return Light(
        "spot", intensity, position=position, direction=_unit(spec.direction),
        attenuation=attenuation, exponent=float(spec.exponent), cutoff_deg=spec.cutoff, flaps=flaps,
    )  # fmt: skip


def scene_from_spec(spec: SceneSpec, *, base: Path, source: Path | str) -> Scene:
    """Turn a validated :class:`SceneSpec` into the plain :class:`Scene` the renderers read.

    Mesh files are read here, relative to ``base``, within what is left of the scene's budget
    of faces, vertices and corners once the primitives and inline meshes are counted.
    """
    source = Path(source)
    budget = MeshBudget(faces=MAX_FACES, vertices=MAX_VERTICES, corners=MAX_CORNERS)
    for o in spec.objects:
        if o.primitive is not None:
            budget.take(*primitive_counts(o.primitive, o.primitive_parameters()))
        elif o.points is not None:
            budget.take(len(o.points), len(o.faces), sum(len(f) for f in o.faces))
    materials = {name: _material(m, name) for name, m in spec.materials.items()}
    objects = []
    for i, o in enumerate(spec.objects):
        mesh, primitive = _object_mesh(o, base, source, f"objects[{i}]", budget)
        material = materials[o.material] if isinstance(o.material, str) else _material(o.material)
        objects.append(
            SceneObject(
                name=o.name or f"object {i}",
                mesh=mesh,
                world_from_model=world_from_model(o.scale, o.rotate, o.translate),
                material=material,
                shading=o.shading,
                crease_angle_deg=float(o.crease_angle),
                closed=o.type == "closed",
                primitive=primitive,
            )
        )
    return Scene(
        camera=_camera(spec.camera),
        objects=tuple(objects),
        lights=tuple(_light(light) for light in spec.lights),
        specular=spec.render.specular,
        path=source,
    )


# --- turning pydantic's errors into one clean line ---------------------------------------------


_UNIONS = (Union, types.UnionType)


def _unwrap(annotation: Any) -> tuple[Any, list]:
    """Strip ``Annotated`` and ``Optional``; return the bare type and the metadata met."""
    metadata: list = []
    while True:
        origin = typing.get_origin(annotation)
        if origin is Annotated:
            annotation, *more = typing.get_args(annotation)
            metadata += more
        elif origin in _UNIONS and type(None) in typing.get_args(annotation):
            rest = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(rest) != 1:
                return annotation, metadata
            annotation = rest[0]
        else:
            return annotation, metadata


def _is_tagged(metadata: list) -> bool:
    return any(isinstance(m, Discriminator) or (isinstance(m, FieldInfo) and m.discriminator) for m in metadata)


def _member_tag(member: Any) -> str | None:
    bare, metadata = _unwrap(member)
    for m in metadata:
        if isinstance(m, Tag):
            return m.tag
    if isinstance(bare, type) and issubclass(bare, BaseModel) and "type" in bare.model_fields:
        return typing.get_args(bare.model_fields["type"].annotation)[0]
    return None


def _field_annotation(model: type[BaseModel], name: str) -> Any:
    info = model.model_fields[name]
    return Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation


def _walk(location: tuple) -> tuple[tuple, Any]:
    """Follow a pydantic error location through the schema.

    Returns the location as the user wrote it (union members' tags dropped) and the type
    found at its end.
    """
    current: Any = SceneSpec
    out: list = []
    parts = list(location)
    while parts:
        bare, metadata = _unwrap(current)
        if typing.get_origin(bare) in _UNIONS and _is_tagged(metadata):
            tag = parts.pop(0)  # pydantic names the chosen member by its tag
            members = {_member_tag(m): m for m in typing.get_args(bare)}
            current = members.get(tag)
            continue
        part = parts.pop(0)
        out.append(part)
        origin = typing.get_origin(bare)
        if isinstance(bare, type) and issubclass(bare, BaseModel):
            current = _field_annotation(bare, part) if part in bare.model_fields else None
        elif origin in (list, tuple):
            args = typing.get_args(bare)
            current = (
                args[0] if origin is list else (args[part] if isinstance(part, int) and part < len(args) else None)
            )
        elif origin is dict:
            current = typing.get_args(bare)[1]
        else:
            current = None
        if current is None:
            out += parts  # off the schema: keep the rest as it is
            return tuple(out), None
    return tuple(out), current


def _quoted_choices(text: str) -> str:
    return text.replace("'", '"')


def _model_keys(annotation: Any) -> str:
    bare, _ = _unwrap(annotation)
    if isinstance(bare, type) and issubclass(bare, BaseModel):
        return ", ".join(bare.model_fields)
    return ""


def _describe(error: dict, location: tuple) -> tuple[tuple, str]:
    """The key path and the 'expected ...' text for one pydantic error."""
    kind = error["type"]
    got = error.get("input")
    ctx = error.get("ctx") or {}
    if isinstance(ctx.get("error"), _KeyedError):
        return location + ctx["error"].location, str(ctx["error"])
    if location and location[-1] == "[key]":  # a table key that is not allowed
        return location[:-1], f"unknown key (expected one of {_quoted_choices(ctx.get('expected', ''))})"
    if kind == "extra_forbidden":
        _, parent = _walk(error["loc"][:-1])
        keys = _model_keys(parent)
        return location, "unknown key" + (f" (expected one of: {keys})" if keys else "")
    if kind == "missing":
        return location, "required key is missing"
    if kind == "union_tag_not_found":
        return location + ("type",), (
            "required key is missing (expected one of " + _quoted_choices(_light_tags()) + ")"
        )
    if kind == "union_tag_invalid":
        actual = got.get("type") if isinstance(got, dict) else got
        return location + ("type",), (
            f"expected one of {_quoted_choices(ctx.get('expected_tags', ''))}, got {show(actual)}"
        )
    if kind == "shape":
        return location, f"{error['msg']}, got {show(got)}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return location, f"expected a table, got {show(got)}"
    if kind in ("list_type", "tuple_type"):
        return location, f"expected an array, got {show(got)}"
    if kind == "literal_error":
        return (
            location,
            f"expected one of {_quoted_choices(ctx.get('expected', ''))}, got {show(got)}",
        )
    if kind == "value_error":
        return location, str(ctx.get("error", error["msg"]))
    message = error["msg"].replace("Input should be", "expected").replace("Value error, ", "")
    return location, f"{message}, got {show(got)}"


def _light_tags() -> str:
    return ", ".join(f"'{t}'" for t in LIGHT_KINDS)


def _input_error(exc: ValidationError, source: Path | str) -> InputError:
    error = exc.errors(include_url=False)[0]  # the first, in the order of the schema's fields
    location, _ = _walk(tuple(error["loc"]))
    location, expected = _describe(error, location)
    return InputError(source, key_path(location), expected)


# --- entry points ------------------------------------------------------------------------------


def parse_scene(text: str, *, source: Path | str = "<string>", base: Path | None = None) -> Scene:
    """Validate TOML text as a scene; raise :class:`InputError` on the first mistake.

    Parameters
    ----------
    text : str
        The TOML text.
    source : str or Path
        The name used in error messages (the file's path).
    base : Path, optional
        The folder mesh paths are relative to; the folder of ``source`` by default.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(source, "", f"expected valid TOML ({error})") from None
    except RecursionError:
        raise InputError(source, "", "expected valid TOML (arrays or tables nested too deeply)") from None
    try:
        spec = SceneSpec.model_validate(data)
    except ValidationError as error:
        raise _input_error(error, source) from None
    except RecursionError:
        raise InputError(source, "", "expected a scene (values nested too deeply)") from None
    base = Path(base) if base is not None else Path(str(source)).parent
    return scene_from_spec(spec, base=base, source=source)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file.

    Parameters
    ----------
    path : str or Path
        A TOML scene file (see ``docs/scene-format.md``). Mesh paths inside it are resolved
        relative to the file's folder.

    Raises
    ------
    InputError
        On any mistake, naming the file, the key path and what was expected.
    """
    path = Path(path)
    try:
        if not path.is_file():
            raise InputError(path, "", "scene file not found")
        raw = read_bounded(path, MAX_SCENE_BYTES)
    except OSError as error:
        raise InputError(path, "", f"cannot read scene file ({error.strerror or error})") from None
    except ValueError:  # an embedded NUL in the name
        raise InputError(path, "", "scene file not found") from None
    if raw is None:
        raise InputError(path, "", f"expected a scene file of at most {MAX_SCENE_BYTES} bytes")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise InputError(path, "", f"expected a UTF-8 TOML file (invalid byte at offset {error.start})") from None
    return parse_scene(text, source=path, base=path.parent)


def scene_json_schema() -> dict:
    """The JSON Schema of the scene format (published as ``docs/scene-schema.json``)."""
    schema = SceneSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "Scanline-ProSIm scene file (TOML)"
    limits = {
        "max_side_px": MAX_SIDE_PX, "max_pixels": MAX_PIXELS, "max_faces": MAX_FACES,
        "max_vertices": MAX_VERTICES, "max_corners": MAX_CORNERS, "max_objects": MAX_OBJECTS,
        "max_lights": MAX_LIGHTS, "max_primitive_faces": MAX_PRIMITIVE_FACES,
        "max_scene_bytes": MAX_SCENE_BYTES,
        "max_mesh_bytes": MAX_MESH_BYTES, "max_abs": MAX_ABS,
    }  # fmt: skip
    schema["description"] = (
        "Generated from scanline.scene by `python -m scanline.schema`; see docs/scene-format.md. "
        "Limits checked beyond this schema: "
        + ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in limits.items())
    )
    return schema
