"""The scene schema: pydantic models (``*Spec``), one per table of a scene file.

``docs/scene-schema.json`` is generated from these models (``python -m scanline.schema``):
their docstrings and field descriptions are the schema's descriptions. The checks that need
several values at once (the camera's view direction, one source of geometry per object, the
scene's budget of faces, vertices and corners) are model validators; each raises a
:class:`~.messages.KeyedError` naming its key.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, model_validator

from ..mesh_io import MeshBudget
from ..primitives import PRIMITIVES
from .fields import (
    Coordinate,
    Either,
    Int,
    NonNegative,
    PathText,
    Real,
    Rgb,
    Rotate,
    Scale,
    Text,
    Transmittance,
    Vec,
    Vec3,
)
from .limits import (
    AA_SHADINGS,
    DEFAULT_AA_SHADING,
    INTERPOLATIONS,
    MAX_AA_SAMPLES,
    MAX_AA_SIDE,
    MAX_ABS,
    MAX_CORNERS,
    MAX_FACES,
    MAX_LIGHTS,
    MAX_OBJECTS,
    MAX_PCF_TAPS,
    MAX_PRIMITIVE_FACES,
    MAX_SHADOW_MAP_RESOLUTION,
    MAX_SIDE_PX,
    MAX_VERTICES,
    MIN_LENGTH,
    MIN_SHADOW_MAP_RESOLUTION,
    PRIMITIVE_KINDS,
    PROJECTIONS,
    SHADING_TECHNIQUES,
    SHADOW_MAP_FILTERS,
    SHADOW_TECHNIQUES,
    SPECULAR_MODELS,
    TRANSPARENCY_MODELS,
    TRANSPARENT_CASTERS,
    check_image_size,
)
from .messages import KeyedError, show, show_number
from .model import ShadowMap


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
    projection: Literal[PROJECTIONS] = "perspective"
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
            raise KeyedError(("look_at",), "expected look_at away from eye (the view direction)")
        if _length(self.up) < MIN_LENGTH:
            raise KeyedError(("up",), f"expected a direction of length at least {MIN_LENGTH:g}")
        f = forward / np.linalg.norm(forward)
        u = np.asarray(self.up) / _length(self.up)
        if np.linalg.norm(np.cross(f, u)) < 1e-9:
            raise KeyedError(("up",), "expected up not parallel to the view direction")
        check_image_size(self.width, self.height)
        return self


class MaterialSpec(_Strict):
    """A surface: the thesis' ``ka``, ``kd``, ``ks``, ``n`` and ``kt`` (RGB or one grey value)."""

    ka: Rgb = Field(0.1, description="Ambient reflectance, linear RGB.")
    kd: Rgb = Field(0.7, description="Diffuse reflectance, linear RGB.")
    ks: Rgb = Field(0.0, description="Specular reflectance, linear RGB.")
    n: Real(0.0, 1e6) = Field(10.0, description="Highlight exponent.")
    kt: Transmittance = Field(0.0, description="Transmittance: the fraction passed from behind.")
    transparency: Literal[TRANSPARENCY_MODELS] = Field(
        "linear",
        description='"linear": kt is constant; "kay-greenberg": kt = (kt_max - kt_min) * (1 - (1 - |Nz|)^kt_power)'
        " + kt_min, Nz the camera-space z of the unit shading normal (Kay and Greenberg 1979).",
    )
    kt_min: Transmittance | None = Field(None, description="Kay-Greenberg: kt at the rim (default 0).")
    kt_max: Transmittance | None = Field(None, description="Kay-Greenberg: kt facing the eye (default kt).")
    kt_power: Real(0.0, 1e6, lo_open=True) | None = Field(None, description="Kay-Greenberg: exponent p (default 2).")

    @model_validator(mode="after")
    def _check(self) -> MaterialSpec:
        if self.transparency != "kay-greenberg":
            for key in ("kt_min", "kt_max", "kt_power"):
                if getattr(self, key) is not None:
                    raise KeyedError((key,), 'only read with transparency = "kay-greenberg"')
            return self
        lo = np.broadcast_to(np.asarray(self.kt_min if self.kt_min is not None else 0.0, float), 3)
        hi = np.broadcast_to(np.asarray(self.kt_max if self.kt_max is not None else self.kt, float), 3)
        if np.any(lo > hi):
            key = "kt_min" if self.kt_min is not None else "kt_max"
            got = f"kt_min {show(lo.tolist())} and kt_max {show(hi.tolist())}"
            raise KeyedError((key,), f"expected kt_min <= kt_max, got {got}")
        return self


MaterialRef = Either(
    Text, "string", MaterialSpec, "table",
    "expected the name of a material in [materials] or a table of ka, kd, ks, n, kt",
)  # fmt: skip


# the keys a primitive's parameters take in [[objects]], in the registry's order
_PARAMETER_KEYS = tuple(dict.fromkeys(key for p in PRIMITIVES.values() for key in p.parameters))


def _parameter_default(key: str) -> int:
    """The registry's default for a primitive parameter key (every primitive taking it agrees)."""
    (default,) = {p.parameters[key] for p in PRIMITIVES.values() if key in p.parameters}
    return default


class ObjectSpec(_Strict):
    """``[[objects]]``: one of a primitive, a mesh file or an inline mesh, placed and shaded."""

    name: Text | None = None
    primitive: Literal[PRIMITIVE_KINDS] | None = None
    # one field per key of _PARAMETER_KEYS (tests/test_primitives.py checks they agree)
    slices: Int(3, 4096) = Field(_parameter_default("slices"), description="Sphere: divisions around the y axis.")
    stacks: Int(2, 4096) = Field(_parameter_default("stacks"), description="Sphere: divisions from pole to pole.")
    sides: Int(3, 65536) = Field(_parameter_default("sides"), description="Cylinder and cone: sides around the y axis.")
    divisions: Int(1, 2048) = Field(_parameter_default("divisions"), description="Plane: quads along each side.")
    mesh: PathText | None = Field(None, description="An OBJ or PLY file, relative to the scene file's folder.")
    points: list[Vec3] | None = Field(None, description="Inline mesh: vertex positions.")
    faces: list[list[Int(0, MAX_CORNERS, "a point index (an integer from 0)")]] | None = Field(
        None, description="Inline mesh: faces as lists of point indices (from 0), 3 or more."
    )
    normals: list[Vec3] | None = Field(
        None,
        description="Inline mesh: a shading normal per point (model space, any length but zero), "
        "used at every corner instead of the crease-averaged face normals.",
    )
    scale: Scale = Field(1.0, description="Scale factor, or one per axis.")
    rotate: Rotate = Field(
        (0.0, 0.0, 0.0),
        description="Degrees about x, y, z: an array (x, then y, then z) or a table (in order).",
    )
    translate: Vec3 = Field((0.0, 0.0, 0.0), description="Translation, world units.")
    shading: Literal[SHADING_TECHNIQUES] = "phong"
    interpolation: Literal[INTERPOLATIONS] | None = Field(
        None,
        description='How Gouraud colours and Phong normals are interpolated inside a face: "scanline" '
        '(along edges and spans in screen space, the thesis), "perspective" (the same, corrected for '
        'perspective), "mean-value" (mean value coordinates of the corners, in the face\'s plane). '
        "Default: [render] interpolation.",
    )
    crease_angle: Real(0.0, 180.0) = Field(
        60.0, description="Faces meeting below this angle (degrees) share vertex normals."
    )
    type: Literal["closed", "open"] = Field("closed", description="Back faces are dropped on closed objects.")
    casts_shadows: bool = Field(True, description="Its faces block (or filter) the lights that cast shadows.")
    receives_shadows: bool = Field(True, description="Shadows fall on it (false: every light reaches it unblocked).")
    material: MaterialRef = Field(default_factory=MaterialSpec, description="A material name or an inline material.")

    @model_validator(mode="after")
    def _one_source(self) -> ObjectSpec:
        given = [k for k in ("primitive", "mesh", "points") if getattr(self, k) is not None]
        if self.faces is not None and self.points is None:
            raise KeyedError(("points",), "required key is missing (faces need points)")
        if len(given) != 1:
            raise KeyedError(
                (),
                "expected exactly one of primitive, mesh or points (with faces), got "
                + (" and ".join(given) or "none"),
            )
        if self.points is not None and self.faces is None:
            raise KeyedError(("faces",), "required key is missing (points need faces)")
        if self.normals is not None:
            if self.points is None:
                raise KeyedError(("normals",), "only read with an inline mesh (points and faces)")
            if len(self.normals) != len(self.points):
                raise KeyedError(
                    ("normals",), f"expected one normal per point ({len(self.points)}), got {len(self.normals)}"
                )
            for k, normal in enumerate(self.normals):
                if _length(normal) < MIN_LENGTH:
                    raise KeyedError(("normals", k), f"expected a direction of length at least {MIN_LENGTH:g}")
        allowed = PRIMITIVES[self.primitive].parameters if self.primitive else {}
        for key in _PARAMETER_KEYS:
            if key in self.model_fields_set and key not in allowed:
                owners = [name for name, p in PRIMITIVES.items() if key in p.parameters]
                what = f'primitive "{self.primitive}"' if self.primitive else "a non-primitive"
                raise KeyedError((key,), f"unknown key for {what} ({key} belongs to {' and '.join(owners)})")
        if self.points is not None:
            if not self.faces:  # an empty inline mesh renders nothing: a mistake, not a scene
                raise KeyedError(("faces",), "expected at least one face")
            for f, face in enumerate(self.faces):
                if len(face) < 3:
                    raise KeyedError(
                        ("faces", f),
                        f"expected a face of at least 3 point indices, got {len(face)}",
                    )
                for c, index in enumerate(face):
                    if index >= len(self.points):
                        raise KeyedError(
                            ("faces", f, c),
                            f"expected a point index in 0..{len(self.points) - 1}, got {index}",
                        )
        return self

    def primitive_parameters(self) -> dict:
        """The primitive's parameters as this object sets them (defaults filled in)."""
        return {key: getattr(self, key) for key in PRIMITIVES[self.primitive].parameters}


class AmbientSpec(_Strict):
    """``type = "ambient"``: ``Ia``, lights every surface by ``Ia * ka``."""

    type: Literal["ambient"]
    intensity: Rgb = Field(1.0, description="Ia, linear RGB.")


def _check_attenuation(value: tuple[float, float, float]) -> None:
    if max(value) < 1e-9:
        raise KeyedError(("attenuation",), "expected at least one of c0, c1, c2 to be 1e-09 or more")


def _check_direction(value: tuple[float, float, float]) -> None:
    if _length(value) < MIN_LENGTH:
        raise KeyedError(("direction",), f"expected a non-zero direction (length at least {MIN_LENGTH:g})")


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
    shadows: bool = Field(True, description="Casts shadows when [render] shadows is on.")

    @model_validator(mode="after")
    def _check(self) -> PointSpec:
        _check_attenuation(self.attenuation)
        return self


class DirectionalSpec(_Strict):
    """``type = "directional"``: a sun; ``direction`` is where its light travels."""

    type: Literal["directional"]
    direction: Vec3 = Field(description="Where the light travels, world space.")
    intensity: Rgb = Field(1.0, description="Ii, linear RGB.")
    shadows: bool = Field(True, description="Casts shadows when [render] shadows is on.")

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
                raise KeyedError(
                    (axis,),
                    f"expected [min, max] with min <= max, got [{show_number(pair[0])}, {show_number(pair[1])}]",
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
    shadows: bool = Field(True, description="Casts shadows when [render] shadows is on.")

    @model_validator(mode="after")
    def _check(self) -> SpotSpec:
        _check_direction(self.direction)
        _check_attenuation(self.attenuation)
        return self


LightSpec = Annotated[AmbientSpec | PointSpec | DirectionalSpec | SpotSpec, Field(discriminator="type")]


class ShadowMapSpec(_Strict):
    """``[render] shadow_map``: the options of ``shadows = "map"`` (Williams shadow maps)."""

    resolution: Int(MIN_SHADOW_MAP_RESOLUTION, MAX_SHADOW_MAP_RESOLUTION) = Field(
        ShadowMap.resolution, description="Texels per side of each map face (a point light has six faces)."
    )
    bias: Real(0.0, 1e6) = Field(ShadowMap.bias, description="Depth bias, in texels of the map.")
    filter: Literal[SHADOW_MAP_FILTERS] = Field(
        ShadowMap.filter, description='"pcf": percentage-closer filtering; "none": one comparison per lookup.'
    )
    pcf_taps: Int(1, MAX_PCF_TAPS) = Field(
        ShadowMap.pcf_taps, description="Percentage-closer filter: taps per side of its square grid."
    )


class RenderSpec(_Strict):
    """``[render]``: options of the illumination model that hold for the whole scene."""

    specular: Literal[SPECULAR_MODELS] = Field(
        "blinn", description='"blinn": half-way vector (the thesis\' code); "phong": mirror.'
    )
    interpolation: Literal[INTERPOLATIONS] = Field(
        "scanline",
        description="Every object's interpolation inside its faces, unless the object sets its own "
        '("scanline", "perspective" or "mean-value").',
    )
    antialias: tuple[Int(1, MAX_AA_SIDE), Int(1, MAX_AA_SIDE)] = Field(
        (1, 1),
        description="Subpixels [m, n]: m columns by n rows per pixel on edge pixels (box filter); [1, 1] is off.",
    )
    antialias_shading: Literal[AA_SHADINGS] = Field(
        DEFAULT_AA_SHADING,
        description='Where an edge pixel\'s surfaces are shaded: "centre", "centroid" (of the samples each covers) '
        'or "per-sample".',
    )
    shadows: Literal[SHADOW_TECHNIQUES] = Field(
        "none",
        description='"volumes": Crow shadow volumes scan-converted with the surfaces (exact); "map": Williams '
        'shadow maps (see shadow_map); "none": no shadows.',
    )
    transparent_casters: Literal[TRANSPARENT_CASTERS] = Field(
        "per-face",
        description='Shadow volumes of transparent casters: "per-face", every surface crossed filters the light by '
        "its kt (correct); \"silhouette\", the thesis' economy: one volume from the caster's silhouette, starting "
        "at its far side (objects inside a transparent caster are missed: claim 9).",
    )
    shadow_map: ShadowMapSpec = Field(default_factory=ShadowMapSpec)

    @model_validator(mode="after")
    def _check(self) -> RenderSpec:
        m, n = self.antialias
        if m * n > MAX_AA_SAMPLES:
            raise KeyedError(("antialias",), f"expected at most {MAX_AA_SAMPLES} subpixels (m x n), got {m} x {n}")
        return self


class SceneSpec(_Strict):
    """A whole scene file."""

    camera: CameraSpec
    materials: dict[str, MaterialSpec] = Field(default_factory=dict)
    objects: list[ObjectSpec] = Field(default_factory=list)
    lights: list[LightSpec] = Field(default_factory=list)
    render: RenderSpec = Field(default_factory=RenderSpec)
    _mesh_files_budget: tuple[int, int, int] = PrivateAttr()  # (faces, vertices, corners)

    @model_validator(mode="after")
    def _check(self) -> SceneSpec:
        if len(self.objects) > MAX_OBJECTS:
            raise KeyedError(("objects",), f"expected at most {MAX_OBJECTS} objects")
        if len(self.lights) > MAX_LIGHTS:
            raise KeyedError(("lights",), f"expected at most {MAX_LIGHTS} lights")
        for i, obj in enumerate(self.objects):
            if isinstance(obj.material, str) and obj.material not in self.materials:
                known = ", ".join(sorted(self.materials)) or "none defined"
                raise KeyedError(
                    ("objects", i, "material"),
                    f"expected the name of a material in [materials] ({known}), got {show(obj.material)}",
                )
        # the budget of what can be counted before building anything; mesh files get the rest
        budget = MeshBudget(faces=MAX_FACES, vertices=MAX_VERTICES, corners=MAX_CORNERS)
        primitive_faces = 0
        for i, obj in enumerate(self.objects):
            if obj.primitive is not None:
                counts = PRIMITIVES[obj.primitive].counts(obj.primitive_parameters())
                primitive_faces += counts[1]
                if primitive_faces > MAX_PRIMITIVE_FACES:
                    raise KeyedError(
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
                raise KeyedError(("objects", i), problem)
        self._mesh_files_budget = (budget.faces, budget.vertices, budget.corners)
        return self

    def mesh_files_budget(self) -> MeshBudget:
        """What the mesh files may use: the scene limits less the primitives and inline meshes.

        Counted once, by the validator; each call returns a fresh budget, since reading the
        files takes from it.
        """
        faces, vertices, corners = self._mesh_files_budget
        return MeshBudget(faces=faces, vertices=vertices, corners=corners)
