"""The plain scene data the renderers read: frozen dataclasses of NumPy arrays.

Every stage of the pipeline, and the Mitsuba converter, imports these and nothing of the
schema: this module needs NumPy only (no pydantic). :func:`scanline.scene.load_scene` makes
them from a validated scene file; tests build them by hand.

The facts about lights that more than one renderer packs (the cosine of the Warn cone, the
ambient sum) are written here once, as properties.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..mesh import Mesh, freeze

NO_CUTOFF = -2.0
"""The cosine of a spot's Warn cone when it has none: below every ``cos(gamma)``, so nothing is cut."""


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
    """Surface coefficients, each (3,) float64 linear RGB, and the highlight exponent ``n``.

    ``kt`` is the transmittance (the fraction of what lies behind that passes). With
    ``transparency = "kay-greenberg"`` it varies with the slant of the shading normal, from
    ``kt_min`` at the silhouette to ``kt_max`` facing the camera, with exponent ``kt_power``;
    with ``"linear"`` it is ``kt`` everywhere (``kt_min = kt_max = kt``).
    """

    ka: np.ndarray
    kd: np.ndarray
    ks: np.ndarray
    n: float
    kt: np.ndarray
    name: str = ""
    transparency: str = "linear"
    kt_min: np.ndarray | None = None
    kt_max: np.ndarray | None = None
    kt_power: float = 2.0

    @property
    def transparent(self) -> bool:
        """Whether any light passes through anywhere on the surface."""
        if self.transparency == "kay-greenberg":
            return bool(np.any(self.kt_range[1] > 0.0))
        return bool(np.any(self.kt > 0.0))

    @property
    def kt_range(self) -> tuple[np.ndarray, np.ndarray]:
        """``(kt_min, kt_max)``, each (3,) float64: the extremes of kt on the surface."""
        if self.transparency != "kay-greenberg":
            return self.kt, self.kt
        lo = self.kt_min if self.kt_min is not None else np.zeros(3)
        hi = self.kt_max if self.kt_max is not None else self.kt
        return lo, hi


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
    interpolation : {"scanline", "perspective", "mean-value"}
        How attributes are interpolated inside its faces (the object's key, else the scene's
        ``[render] interpolation``).
    """

    name: str
    mesh: Mesh
    world_from_model: np.ndarray
    material: Material
    shading: str
    crease_angle_deg: float
    closed: bool
    primitive: dict | None = None
    interpolation: str = "scanline"
    casts_shadows: bool = True
    receives_shadows: bool = True

    def __post_init__(self) -> None:
        freeze(self.world_from_model)  # read-only, as the mesh's arrays (scanline.mesh.Mesh)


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
    shadows: bool = True  # casts shadows when the scene's [render] shadows is on (never an ambient light)

    @property
    def has_flaps(self) -> bool:
        return bool(np.isfinite(self.flaps).any())

    @property
    def cos_cutoff(self) -> float:
        """Cosine of the Warn cone's half-angle; :data:`NO_CUTOFF` when there is no cone.

        A point is inside the cone when ``cos(gamma) >= cos_cutoff``, ``gamma`` the angle
        between the spot axis and the direction from the light to the point.
        """
        return math.cos(math.radians(self.cutoff_deg)) if self.cutoff_deg is not None else NO_CUTOFF


@dataclass(frozen=True)
class ShadowMap:
    """``[render] shadow_map``: the shadow-map technique's options (:mod:`scanline.shadow_map`).

    Attributes
    ----------
    resolution : int
        Texels per side of each map face (a point light has six faces).
    bias : float
        Depth bias, in texels of the map (scale-free: see :mod:`scanline.shadow_map`).
    filter : {"none", "pcf"}
        Percentage-closer filtering, or one comparison per lookup.
    pcf_taps : int
        Taps per side of the filter's square grid (1: the 2 x 2 bilinear comparison).

    The defaults were chosen from measurements against ray-cast visibility
    (``python tests/test_shadow_map.py --measure``, the table in :mod:`scanline.shadow_map`).
    """

    resolution: int = 1024
    bias: float = 1.0
    filter: str = "pcf"
    pcf_taps: int = 1


@dataclass(frozen=True)
class Scene:
    """A validated scene, ready to render.

    ``load_warnings`` holds what the loader could read but not map (a Mitsuba XML scene's
    plugins outside the thesis model, :mod:`scanline.mitsuba_xml`), one line each;
    :func:`scanline.scene_warnings.scene_warnings` reports them first.
    """

    camera: Camera
    objects: tuple[SceneObject, ...]
    lights: tuple[Light, ...]
    specular: str = "blinn"
    path: Path | None = None
    load_warnings: tuple[str, ...] = ()
    antialias: tuple[int, int] = (1, 1)  # [render] antialias: m x n subpixels (1, 1: off)
    antialias_shading: str = "centroid"  # [render] antialias_shading
    shadows: str = "none"  # [render] shadows: "none", "volumes" or "map"
    transparent_casters: str = "per-face"  # [render] transparent_casters
    shadow_map: ShadowMap = field(default_factory=ShadowMap)  # [render] shadow_map

    @property
    def face_count(self) -> int:
        return sum(o.mesh.face_count for o in self.objects)

    @property
    def ambient(self) -> np.ndarray:
        """``Ia``: (3,) float64 linear RGB, the ambient lights' intensities summed in scene order."""
        ambient = np.zeros(3)
        for light in self.lights:
            if light.kind == "ambient":
                ambient += light.intensity
        return ambient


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
