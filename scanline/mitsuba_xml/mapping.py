"""From Mitsuba 3 plugins to the thesis model: the parsed XML tree as a :class:`~scanline.scene.Scene`.

Each plugin kind has one function here (:func:`camera`, :func:`material`, :func:`shape_objects`,
:func:`emitter_lights`); ``docs/mitsuba-xml.md`` gives the same mapping as a table with every
approximation and its size. The conventions are those of :mod:`crosscheck.to_mitsuba`, read
backwards: a camera's ``eye``/``look_at``/``up`` are the sensor's ``to_world`` origin, ``+z``
and ``+y`` axes; a 1/d^2 light is attenuation ``[0, 0, 1]``.

Units. Mitsuba's diffuse BRDF is ``rho / pi``; the thesis model's diffuse term is ``kd`` with
no ``pi``. The mapping keeps ``kd = rho`` (so materials read as their reflectance) and divides
the intensity of every direct light (point, spot, directional, area samples) by ``pi``: a
Lambertian surface then reads ``rho * I cos(theta) / (pi d^2)``, Mitsuba's value exactly. An
ambient light from a ``constant`` emitter of radiance ``L`` is ``Ia = L`` with ``ka`` the
material's albedo (a diffuse surface under an unoccluded uniform sky reflects ``rho * L``).

Properties the mapping does not read are never dropped silently: every property and nested
object of a mapped plugin is either read, listed as having no effect on this renderer
(:data:`NO_EFFECT`), or named in one warning line for its element.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..mesh import Mesh, mesh_from_faces
from ..mesh_io import MeshBudget, read_mesh
from ..primitives import PRIMITIVES
from ..scene.limits import MAX_CORNERS, MAX_FACES, MAX_LIGHTS, MAX_OBJECTS, MAX_SIDE_PX, MAX_VERTICES, check_image_size
from ..scene.messages import KeyedError
from ..scene.model import Camera, Light, Material, Scene, SceneObject
from .microfacet import rough_internal_reflectance, rough_transmittance
from .parse import Node, Value, resolve_path
from .serialized import read_serialized

# --- the registry of Mitsuba's plugins -----------------------------------------------------------

#: Every Mitsuba 3 plugin by element, as Mitsuba 3.9 ships them (``phong`` is Mitsuba 0.6's,
#: read from old scenes). A ``type`` outside these is a mistake (an error); one inside them
#: that the mapping cannot render is one warning line.
PLUGINS = {
    "shape": ("obj", "ply", "serialized", "sphere", "cube", "rectangle", "disk", "cylinder", "shapegroup",
              "instance", "bsplinecurve", "linearcurve", "sdfgrid", "ellipsoids", "ellipsoidsmesh"),
    "bsdf": ("diffuse", "plastic", "roughplastic", "conductor", "roughconductor", "twosided", "dielectric",
             "thindielectric", "roughdielectric", "mask", "null", "principled", "principledthin", "blendbsdf",
             "bumpmap", "normalmap", "measured", "pplastic", "hair", "polarizer", "retarder", "circular",
             "measured_polarized", "phong"),
    "emitter": ("point", "spot", "directional", "constant", "area", "envmap", "projector", "sunsky",
                "directionalarea"),
    "sensor": ("perspective", "thinlens", "orthographic", "radiancemeter", "irradiancemeter", "distant",
               "batch", "fluencemeter"),
    "film": ("hdrfilm", "specfilm"),
    "rfilter": ("box", "tent", "gaussian", "mitchell", "catmullrom", "lanczos"),
    "sampler": ("independent", "stratified", "multijitter", "orthogonal", "ldsampler"),
    "integrator": ("direct", "path", "aov", "volpath", "volpathmis", "prb", "prb_basic", "direct_projective",
                   "prb_projective", "moment", "stokes", "ptracer", "depth", "prbvolpath"),
    "texture": ("bitmap", "checkerboard", "mesh_attribute", "volume", "d65", "regular", "irregular",
                "blackbody", "uniform", "srgb"),
    "medium": ("homogeneous", "heterogeneous"),
    "phase": ("isotropic", "hg", "rayleigh", "tabphase", "blendphase", "sggx"),
    "volume": ("constvolume", "gridvolume"),
}  # fmt: skip

#: Properties that change nothing in a scanline render (sampling, storage, clipping far away).
NO_EFFECT = {
    "sensor": ("far_clip", "sample_count", "shutter_open", "shutter_close", "srf", "focus_distance"),
    "film": ("pixel_format", "component_format", "file_format", "compensate", "sample_border", "banner"),
    "shape": ("id",),
    "integrator": ("max_depth", "rr_depth", "emitter_samples", "bsdf_samples", "shading_samples"),
    "rfilter": ("radius", "stddev", "B", "C", "lobes"),
}

AREA_SAMPLES = 16
"""Point lights that stand for one ``area`` emitter (see :func:`area_lights`)."""
SPHERE_TESSELLATION = {"slices": 64, "stacks": 32}
"""Tessellation of Mitsuba's analytic ``sphere`` (2048 faces; silhouette within 0.12 % of the radius)."""
ROUND_SIDES = 64
"""Sides of the polygons that stand for Mitsuba's ``disk`` and ``cylinder``."""
SMOOTH_EXPONENT = 1000.0
"""Highlight exponent ``n`` of smooth (mirror-like) plastic, conductor and dielectric coats."""
DEFAULT_ALPHA = 0.1  # Mitsuba's roughplastic, roughconductor, roughdielectric default roughness

#: Named indices of refraction (Mitsuba's table, ``src/core/...ior.h``), the ones scenes use.
IOR = {
    "vacuum": 1.0, "helium": 1.00004, "hydrogen": 1.00013, "air": 1.000277, "carbon dioxide": 1.00045,
    "water": 1.3330, "acetone": 1.36, "ethanol": 1.361, "carbon tetrachloride": 1.461, "glycerol": 1.4729,
    "benzene": 1.501, "silicone oil": 1.52045, "bromine": 1.661, "water ice": 1.31, "fused quartz": 1.458,
    "pyrex": 1.470, "acrylic glass": 1.49, "polypropylene": 1.49, "bk7": 1.5046, "sodium chloride": 1.544,
    "amber": 1.55, "pet": 1.5750, "diamond": 2.419,
}  # fmt: skip

#: Reflectance at normal incidence (linear RGB) of Mitsuba's named conductors that scenes use
#: most (from their measured eta and k at about 630, 532 and 465 nm); ``none`` is Mitsuba's
#: perfect mirror.
CONDUCTOR_F0 = {
    "none": (1.0, 1.0, 1.0), "Au": (0.96, 0.70, 0.33), "Ag": (0.96, 0.94, 0.91), "Al": (0.91, 0.92, 0.92),
    "Cu": (0.94, 0.63, 0.53), "Cr": (0.55, 0.56, 0.55), "Fe": (0.56, 0.57, 0.58), "Ni_palik": (0.66, 0.61, 0.53),
    "W": (0.50, 0.49, 0.47), "Hg": (0.78, 0.78, 0.78), "Rh": (0.78, 0.75, 0.72), "Ir": (0.69, 0.66, 0.62),
}  # fmt: skip


@dataclass
class Context:
    """What the mapping carries from element to element: warnings, the mesh budget, folders."""

    search: list[Path]
    warnings: list[str] = field(default_factory=list)
    budget: MeshBudget = field(
        default_factory=lambda: MeshBudget(faces=MAX_FACES, vertices=MAX_VERTICES, corners=MAX_CORNERS)
    )
    read: dict[int, set[str]] = field(default_factory=dict)
    glow: dict[int, np.ndarray] = field(default_factory=dict)  # id(SceneObject) -> its area emitter's radiance
    surfaces: dict[int, Surface] = field(default_factory=dict)  # id(bsdf.values) -> its mapping, done once
    objects_made: int = 0
    background: np.ndarray = field(default_factory=lambda: np.zeros(3))  # the environment seen directly
    hide_emitters: bool = False  # the integrator's hide_emitters: no glow, no background

    def warn(self, node: Node, text: str) -> None:
        self.warnings.append(f"{node.file.name}: {node.where}: {text}")

    def mark(self, node: Node, *names: str) -> None:
        self.read.setdefault(id(node), set()).update(names)

    def leftovers(self, node: Node) -> None:
        """One warning naming the properties and nested objects of ``node`` that nothing read."""
        done = self.read.get(id(node), set()) | set(NO_EFFECT.get(node.tag, ()))
        left = [k for k in node.values if k not in done]
        left += [
            f'<{c.tag} type="{c.type}">'
            for c in node.children
            if id(c) not in self.read and (c.name or c.tag) not in done
        ]
        if left:
            self.warn(node, "not mapped, ignored: " + ", ".join(left))


# --- reading properties ---------------------------------------------------------------------------


def _value(ctx: Context, node: Node, name: str, tags: tuple[str, ...]) -> Value | None:
    v = node.values.get(name)
    if v is None:
        return None
    ctx.mark(node, name)
    if v.tag not in tags:
        raise InputError(
            v.file,
            f'line {v.line} <{v.tag} name="{name}">',
            f"expected <{'> or <'.join(tags)}> for {name} of {node.type}",
        )
    return v


def get_float(
    ctx: Context, node: Node, name: str, default: float, *, lo: float = -math.inf, hi: float = math.inf, lo_open=False
) -> float:
    v = _value(ctx, node, name, ("float", "integer"))
    if v is None:
        return default
    x = float(v.value)
    if x < lo or x > hi or (lo_open and x == lo):
        bound = f"({lo:g}" if lo_open else f"[{lo:g}"
        raise InputError(
            v.file, f'line {v.line} <{v.tag} name="{name}">', f"expected {name} in {bound}, {hi:g}], got {x:g}"
        )
    return x


def get_int(ctx: Context, node: Node, name: str, default: int, *, lo: int, hi: int) -> int:
    v = _value(ctx, node, name, ("integer",))
    if v is None:
        return default
    if not lo <= v.value <= hi:
        raise InputError(
            v.file, f'line {v.line} <integer name="{name}">', f"expected {name} in [{lo}, {hi}], got {v.value}"
        )
    return int(v.value)


def get_bool(ctx: Context, node: Node, name: str, default: bool) -> bool:
    v = _value(ctx, node, name, ("boolean",))
    return default if v is None else bool(v.value)


def get_string(ctx: Context, node: Node, name: str, default: str | None) -> str | None:
    v = _value(ctx, node, name, ("string",))
    return default if v is None else str(v.value)


def get_point(ctx: Context, node: Node, name: str, default) -> np.ndarray:
    v = _value(ctx, node, name, ("point", "vector"))
    return np.array(default, dtype=np.float64) if v is None else np.asarray(v.value, dtype=np.float64)


def get_transform(ctx: Context, node: Node, name: str = "to_world") -> np.ndarray:
    v = _value(ctx, node, name, ("transform",))
    if v is None:
        return np.eye(4)
    m = np.asarray(v.value, dtype=np.float64)
    if abs(np.linalg.det(m[:3, :3])) < 1e-300:
        raise InputError(
            v.file, f'line {v.line} <transform name="{name}">', "expected an invertible transform (it flattens space)"
        )
    return m


def _child(ctx: Context, node: Node, name: str) -> Node | None:
    for c in node.children:
        if c.name == name:
            ctx.mark(node, name)
            return c
    return None


def get_color(ctx: Context, node: Node, name: str, default) -> np.ndarray:
    """An RGB parameter: ``rgb``, ``spectrum`` or ``float``; a texture gives its mean, with a warning."""
    v = node.values.get(name)
    if v is not None:
        v = _value(ctx, node, name, ("rgb", "spectrum", "float", "integer"))
        return np.broadcast_to(np.asarray(v.value, dtype=np.float64), (3,)).copy()
    texture = _child(ctx, node, name)
    if texture is None:
        return np.broadcast_to(np.asarray(default, dtype=np.float64), (3,)).copy()
    return texture_mean(ctx, texture, name)


def texture_mean(ctx: Context, texture: Node, name: str) -> np.ndarray:
    """A texture's mean colour: exact for ``checkerboard``, ``srgb``/``uniform``; others 0.5 grey."""
    ctx.mark(texture, *texture.values)
    ctx.read[id(texture)] = set(texture.values)
    if texture.type == "checkerboard":
        c0 = get_color(ctx, texture, "color0", 0.4)
        c1 = get_color(ctx, texture, "color1", 0.2)
        mean = 0.5 * (c0 + c1)
        ctx.warn(texture, f"{name}: checkerboard texture drawn as its mean {_show(mean)}")
        return mean
    if texture.type == "uniform":
        return get_color(ctx, texture, "value", 1.0)
    if texture.type == "srgb":  # its colour as rgb, or as a vector (the XML export writes one)
        ctx.mark(texture, "unbounded")  # no effect: the thesis model's coefficients are unbounded
        v = texture.values.get("color")
        if v is not None and v.tag in ("vector", "point"):
            ctx.mark(texture, "color")
            return np.asarray(v.value, dtype=np.float64).copy()
        return get_color(ctx, texture, "color", 1.0)
    if texture.type == "bitmap":
        path = get_string(ctx, texture, "filename", "")
        ctx.warn(texture, f"{name}: bitmap texture {path!r} not read, drawn as 0.5 grey")
    else:
        ctx.warn(texture, f"{name}: texture {texture.type!r} not evaluated, drawn as 0.5 grey")
    return np.full(3, 0.5)


def _show(v) -> str:
    v = np.asarray(v, dtype=np.float64)
    return f"{v[0]:.4g}" if np.all(v == v[0]) else "[" + ", ".join(f"{x:.4g}" for x in v) + "]"


def check_type(node: Node) -> None:
    """An error unless ``node.type`` is one of Mitsuba's plugins for its element."""
    known = PLUGINS.get(node.tag)
    if known is not None and node.type not in known:
        raise node.error(f"expected a Mitsuba {node.tag} plugin ({', '.join(known)}), got {node.type!r}")


# --- the camera -----------------------------------------------------------------------------------


def vertical_fov_deg(fov_deg: float, fov_axis: str, width: int, height: int) -> float:
    """Mitsuba's field of view along ``fov_axis`` as the vertical one (Mitsuba's ``parse_fov``)."""
    aspect = width / height
    if fov_axis == "smaller":
        fov_axis = "y" if aspect > 1 else "x"
    elif fov_axis == "larger":
        fov_axis = "x" if aspect > 1 else "y"
    t = math.tan(math.radians(0.5 * fov_deg))
    if fov_axis == "y":
        return fov_deg
    if fov_axis == "x":
        return math.degrees(2.0 * math.atan(t / aspect))
    # diagonal
    return math.degrees(2.0 * math.atan(t * height / math.hypot(width, height)))


def camera(ctx: Context, sensor: Node) -> Camera:
    """A ``perspective`` / ``thinlens`` / ``orthographic`` sensor and its film as our camera.

    ``to_world`` gives the eye (its origin), the view direction (its ``+z``) and up (its
    ``+y``); Mitsuba's image ``x`` runs along ``-x``, so a ``to_world`` whose axes are
    left-handed (a mirrored image) cannot be drawn by our camera and is refused.
    """
    check_type(sensor)
    if sensor.type not in ("perspective", "thinlens", "orthographic"):
        raise sensor.error("expected a perspective, thinlens or orthographic sensor (the others make no image)")
    film = next((c for c in sensor.children if c.tag == "film"), None)
    width, height = 768, 576  # Mitsuba's hdrfilm default
    if film is not None:
        ctx.read.setdefault(id(sensor), set()).add(film.name or "film")
        ctx.read.setdefault(id(film), set())
        check_type(film)
        width = get_int(ctx, film, "width", width, lo=1, hi=MAX_SIDE_PX)
        height = get_int(ctx, film, "height", height, lo=1, hi=MAX_SIDE_PX)
        try:
            check_image_size(width, height)
        except KeyedError as error:
            raise film.error(str(error)) from None
        crop = [k for k in ("crop_offset_x", "crop_offset_y", "crop_width", "crop_height") if k in film.values]
        if crop:
            ctx.mark(film, *crop)
            ctx.warn(film, f"{', '.join(crop)} ignored: the whole film is rendered")
        rfilter = next((c for c in film.children if c.tag == "rfilter"), None)
        filter_type = "gaussian"  # Mitsuba's default
        if rfilter is not None:
            check_type(rfilter)
            ctx.mark(film, rfilter.name or "rfilter")
            ctx.read.setdefault(id(rfilter), set())
            filter_type = rfilter.type
            ctx.leftovers(rfilter)
        if filter_type != "box":
            ctx.warn(
                film,
                f"reconstruction filter {filter_type!r}{' (Mitsuba default)' if rfilter is None else ''} not applied: "
                "each pixel is the sample at its centre (a box filter)",
            )
        ctx.leftovers(film)
    else:  # Mitsuba's default film: 768 x 576 with a gaussian filter
        ctx.warn(sensor, "reconstruction filter 'gaussian' (Mitsuba default) not applied: "
                 "each pixel is the sample at its centre (a box filter)")  # fmt: skip
    sampler = next((c for c in sensor.children if c.tag == "sampler"), None)
    if sampler is not None:
        check_type(sampler)
        ctx.mark(sensor, sampler.name or "sampler")
        ctx.read[id(sampler)] = set(sampler.values)  # sampling has no meaning for a scanline render
    to_world = get_transform(ctx, sensor)
    eye = to_world[:3, 3].copy()
    forward = to_world[:3, 2]
    up = to_world[:3, 1]
    left = to_world[:3, 0]
    if np.linalg.norm(forward) < 1e-12 or np.linalg.norm(up) < 1e-12:
        raise sensor.error("expected a to_world with a view direction (+z) and up (+y)")
    if np.dot(np.cross(forward, up), -left) <= 0.0:
        raise sensor.error("expected a to_world that does not mirror the image (its axes are left-handed)")
    near = get_float(ctx, sensor, "near_clip", 1e-2, lo=0.0, lo_open=True)
    if sensor.type == "thinlens":
        ctx.mark(sensor, "aperture_radius", "focus_distance")
        ctx.warn(sensor, "thinlens: depth of field not rendered (a pinhole camera)")
    if sensor.type == "orthographic":
        # Mitsuba's orthographic view spans [-1, 1] along x (the film's width), scaled by to_world
        half_width = float(np.linalg.norm(left))
        half_height = float(np.linalg.norm(up))
        if abs(half_width - half_height) > 1e-6 * max(half_width, half_height):
            ctx.warn(
                sensor,
                f"to_world scales x and y unequally ({half_width:.4g}, {half_height:.4g}): "
                "the view keeps the film's aspect with the y scale",
            )
        view_height = 2.0 * half_height * height / width
        projection, fov = "parallel", 40.0
    else:
        scale = np.linalg.norm(to_world[:3, :3], axis=0)
        if np.any(np.abs(scale - 1.0) > 1e-4):
            raise sensor.error("expected a to_world without scale for a perspective sensor (Mitsuba refuses one)")
        if "fov" in sensor.values and "focal_length" in sensor.values:
            raise sensor.error("expected either fov or focal_length, not both")
        if "fov" in sensor.values:
            fov_x = get_float(ctx, sensor, "fov", 0.0, lo=0.0, hi=180.0, lo_open=True)
            axis = (get_string(ctx, sensor, "fov_axis", "x") or "x").lower()
            if axis not in ("x", "y", "diagonal", "smaller", "larger"):
                v = sensor.values["fov_axis"]
                raise InputError(
                    v.file,
                    f'line {v.line} <string name="fov_axis">',
                    f"expected x, y, diagonal, smaller or larger, got {axis!r}",
                )
            fov = vertical_fov_deg(fov_x, axis, width, height)
        else:
            text = get_string(ctx, sensor, "focal_length", "50mm") or "50mm"
            try:
                f = float(text[:-2] if text.endswith("mm") else text)
            except ValueError:
                f = -1.0
            if not f > 0.0:
                v = sensor.values["focal_length"]
                raise InputError(
                    v.file,
                    f'line {v.line} <string name="focal_length">',
                    f"expected a focal length such as 50mm, got {text!r}",
                )
            diagonal_fov = 2.0 * math.degrees(math.atan(math.hypot(36.0, 24.0) / (2.0 * f)))
            fov = vertical_fov_deg(diagonal_fov, "diagonal", width, height)
        if not 0.0 < fov < 180.0:
            raise sensor.error(f"expected a vertical field of view in (0, 180) degrees, got {fov:g}")
        projection, view_height = "perspective", 2.0
    ctx.leftovers(sensor)
    f = forward / np.linalg.norm(forward)
    return Camera(
        eye=eye, look_at=eye + f, up=up / np.linalg.norm(up), projection=projection, fov_deg=float(fov),
        view_height=float(view_height), width_px=int(width), height_px=int(height), near=float(near),
        background_linear=np.zeros(3),
    )  # fmt: skip


# --- materials ------------------------------------------------------------------------------------


def ior(ctx: Context, node: Node, name: str, default: float) -> float:
    """An index of refraction: a number or one of Mitsuba's named materials."""
    v = node.values.get(name)
    if v is None:
        return default
    ctx.mark(node, name)
    if v.tag == "string":
        key = str(v.value).strip().lower()
        if key not in IOR:
            raise InputError(
                v.file,
                f'line {v.line} <string name="{name}">',
                f"expected a number or one of {', '.join(IOR)}, got {v.value!r}",
            )
        return IOR[key]
    return get_float(ctx, node, name, default, lo=0.0, lo_open=True)


def fresnel_f0(eta: float) -> float:
    """Reflectance of a dielectric interface at normal incidence, ``((eta - 1) / (eta + 1))^2``."""
    return ((eta - 1.0) / (eta + 1.0)) ** 2


def fresnel_diffuse_reflectance(eta: float) -> float:
    """Mitsuba's fit of the hemispherical Fresnel reflectance (``fresnel.h``), for ``eta`` < 1 or > 1."""
    if eta < 1.0:
        return 0.0636 / eta + eta * (eta * -1.4399 + 0.7099) + 0.6681
    inv = 1.0 / eta
    return 0.919317 + inv * (-3.4793 + inv * (6.75335 + inv * (-7.80989 + inv * (4.98554 + inv * -1.36881))))


def exponent_from_alpha(alpha: float) -> float:
    """Blinn exponent of a microfacet roughness: ``n = 2 / alpha^2 - 2`` (Walter et al. 2007)."""
    return max(2.0 / (alpha * alpha) - 2.0, 0.0)


def _alpha(ctx: Context, node: Node) -> tuple[float, bool]:
    """The roughness ``alpha`` (``alpha``, or the mean of ``alpha_u`` and ``alpha_v``) and whether it was isotropic."""
    if "alpha_u" in node.values or "alpha_v" in node.values:
        au = get_float(ctx, node, "alpha_u", DEFAULT_ALPHA, lo=0.0, lo_open=True)
        av = get_float(ctx, node, "alpha_v", au, lo=0.0, lo_open=True)
        return 0.5 * (au + av), au == av
    return get_float(ctx, node, "alpha", DEFAULT_ALPHA, lo=0.0, lo_open=True), True


def _roughness(ctx: Context, node: Node) -> tuple[float, str]:
    """A rough plugin's ``alpha`` and ``distribution`` (``beckmann``, Mitsuba's default, or ``ggx``)."""
    alpha, isotropic = _alpha(ctx, node)
    kind = get_string(ctx, node, "distribution", "beckmann")
    if kind not in ("beckmann", "ggx"):
        v = node.values["distribution"]
        raise InputError(
            v.file, f'line {v.line} <string name="distribution">', f"expected beckmann or ggx, got {kind!r}"
        )
    ctx.mark(node, "sample_visible")
    if not isotropic:
        ctx.warn(node, f"anisotropic roughness drawn isotropic with alpha {alpha:.4g}")
    return alpha, kind


def highlight(f0: np.ndarray, alpha: float | None) -> tuple[np.ndarray, float]:
    """``ks`` and ``n`` of a specular lobe with normal-incidence reflectance ``f0``.

    Rough (microfacet roughness ``alpha``, Beckmann or GGX): ``n = 2/alpha^2 - 2`` and
    ``ks = f0 (n + 2) / 8 = f0 / (4 alpha^2)``: Mitsuba's ``F D G / (4 cos(theta_i))`` where
    the light, the viewer and the normal coincide (``D = 1 / (pi alpha^2)`` there for both
    distributions), over the ``1/pi`` the lights carry; exact at the highlight's peak seen
    head-on. Smooth (``alpha`` None): ``ks = f0`` with ``n = SMOOTH_EXPONENT`` (Mitsuba's delta
    lobe shows no highlight of a point light at all).
    """
    if alpha is None:
        return f0, SMOOTH_EXPONENT
    n = exponent_from_alpha(alpha)
    return f0 * (n + 2.0) / 8.0, n


@dataclass(frozen=True)
class Surface:
    """A mapped BSDF: the thesis material and whether the object is two-sided (open)."""

    material: Material
    two_sided: bool = False


def _material(kd, ks, n, kt=0.0, ka=None, name="") -> Material:
    kd = np.broadcast_to(np.asarray(kd, np.float64), (3,)).copy()
    ks = np.broadcast_to(np.asarray(ks, np.float64), (3,)).copy()
    ka = kd + ks if ka is None else np.broadcast_to(np.asarray(ka, np.float64), (3,)).copy()
    kt = np.clip(np.broadcast_to(np.asarray(kt, np.float64), (3,)), 0.0, 1.0).copy()
    return Material(ka=ka, kd=kd, ks=ks, n=float(n), kt=kt, name=name)


DEFAULT_SURFACE = Surface(_material(0.5, 0.0, 10.0, name="default diffuse 0.5"))
"""Mitsuba's BSDF for a shape that names none: ``diffuse`` of reflectance 0.5."""


def material(ctx: Context, bsdf: Node) -> Surface:
    """One BSDF as a thesis material; see ``docs/mitsuba-xml.md`` for the table."""
    if id(bsdf.values) in ctx.surfaces:  # a BSDF used through several refs is mapped (and warns) once
        return ctx.surfaces[id(bsdf.values)]
    check_type(bsdf)
    ctx.read.setdefault(id(bsdf), set())
    name = bsdf.id or f"{bsdf.type} (line {bsdf.line})"
    t = bsdf.type
    inner = [c for c in bsdf.children if c.tag == "bsdf"]
    for c in inner:
        ctx.mark(bsdf, c.name or "bsdf")
    if t == "twosided":
        if not inner:
            raise bsdf.error("expected a nested <bsdf> in twosided")
        if len(inner) > 1:
            ctx.warn(bsdf, "a different back-side BSDF is not drawn: both sides use the front one")
        surface = Surface(material(ctx, inner[0]).material, two_sided=True)
    elif t in ("bumpmap", "normalmap"):
        if not inner:
            raise bsdf.error(f"expected a nested <bsdf> in {t}")
        ctx.mark(bsdf, *(c.name or c.tag for c in bsdf.children if c.tag == "texture"), "scale", "flip_invalid_normals")
        ctx.warn(bsdf, f"{t} not applied: the nested BSDF is drawn with the surface's own normals")
        surface = material(ctx, inner[0])
    elif t == "mask":
        if not inner:
            raise bsdf.error("expected a nested <bsdf> in mask")
        opacity = get_color(ctx, bsdf, "opacity", 0.5)
        m = material(ctx, inner[0])
        surface = Surface(_with_kt(m.material, 1.0 - opacity, name), m.two_sided)
    elif t == "blendbsdf":
        if len(inner) != 2:
            raise bsdf.error("expected two nested <bsdf> in blendbsdf")
        w = get_color(ctx, bsdf, "weight", 0.5)
        a, b = material(ctx, inner[0]).material, material(ctx, inner[1]).material
        ctx.warn(bsdf, f"drawn as the coefficients of its two BSDFs mixed by weight {_show(w)} (n the larger)")
        mix = {k: (1.0 - w) * getattr(a, k) + w * getattr(b, k) for k in ("ka", "kd", "ks", "kt")}
        surface = Surface(Material(n=max(a.n, b.n), name=name, **mix))
    elif t == "diffuse":
        rho = get_color(ctx, bsdf, "reflectance", 0.5)
        surface = Surface(_material(rho, 0.0, 10.0, name=name))
    elif t in ("plastic", "roughplastic"):
        rho = get_color(ctx, bsdf, "diffuse_reflectance", 0.5)
        spec = get_color(ctx, bsdf, "specular_reflectance", 1.0)
        eta = ior(ctx, bsdf, "int_ior", 1.49) / ior(ctx, bsdf, "ext_ior", 1.000277)
        nonlinear = get_bool(ctx, bsdf, "nonlinear", False)
        f0 = fresnel_f0(eta)
        if t == "plastic":  # Mitsuba: rho (1 - F_i)(1 - F_o) / (eta^2 (1 - fdr_int)), at normal incidence
            alpha, transmitted, internal = None, (1.0 - f0) ** 2, fresnel_diffuse_reflectance(1.0 / eta)
        else:  # the same with the rough interface's albedos t_i t_o and R_int (microfacet.py)
            alpha, kind = _roughness(ctx, bsdf)
            transmitted = float(rough_transmittance(1.0, eta, alpha, kind)[0]) ** 2
            internal = rough_internal_reflectance(eta, alpha, kind)
        kd = rho * transmitted / (eta * eta * (1.0 - (rho * internal if nonlinear else internal)))
        ks, n = highlight(spec * f0, alpha)
        surface = Surface(_material(kd, ks, n, ka=kd + spec * f0, name=name))
    elif t in ("conductor", "roughconductor"):
        f0 = _conductor_f0(ctx, bsdf)
        spec = get_color(ctx, bsdf, "specular_reflectance", 1.0)
        ks, n = highlight(spec * f0, _roughness(ctx, bsdf)[0] if t == "roughconductor" else None)
        if t == "conductor":
            ctx.warn(
                bsdf,
                f"smooth conductor: mirror reflections not rendered, a highlight of n = {SMOOTH_EXPONENT:g} instead",
            )
        surface = Surface(_material(0.0, ks, n, ka=spec * f0, name=name))
    elif t in ("dielectric", "thindielectric", "roughdielectric"):
        eta = ior(ctx, bsdf, "int_ior", 1.5046) / ior(ctx, bsdf, "ext_ior", 1.000277)
        spec = get_color(ctx, bsdf, "specular_reflectance", 1.0)
        trans = get_color(ctx, bsdf, "specular_transmittance", 1.0)
        r = fresnel_f0(eta)
        # one interface passes 1 - R; a thin sheet (two interfaces, inter-reflections) (1 - R) / (1 + R)
        kt = trans * ((1.0 - r) / (1.0 + r) if t == "thindielectric" else 1.0 - r)
        ks, n = highlight(spec * r, _roughness(ctx, bsdf)[0] if t == "roughdielectric" else None)
        ctx.warn(bsdf, f"{t}: refraction not rendered, seen through as transparency kt = {_show(kt)}")
        surface = Surface(_material(0.0, ks, n, kt=kt, ka=spec * r, name=name), two_sided=t == "thindielectric")
    elif t == "null":
        surface = Surface(_material(0.0, 0.0, 1.0, kt=1.0, name=name), two_sided=True)
    elif t == "phong":  # Mitsuba 0.6: kd/pi + ks (n + 2)/(2 pi) cos^n(R.V)
        kd = get_color(ctx, bsdf, "diffuse_reflectance", 0.5)
        ks = get_color(ctx, bsdf, "specular_reflectance", 0.2)
        exponent = get_float(ctx, bsdf, "exponent", 30.0, lo=0.0)
        # the mirror lobe as a half-vector one: n_blinn = 4 n_phong (the usual equivalence)
        surface = Surface(_material(kd, ks * (exponent + 2.0) / 2.0, 4.0 * exponent, ka=kd + ks, name=name))
    elif t in ("principled", "principledthin"):
        base = get_color(ctx, bsdf, "base_color", 0.5)
        metallic = get_float(ctx, bsdf, "metallic", 0.0, lo=0.0, hi=1.0)
        specular = get_float(ctx, bsdf, "specular", 0.5, lo=0.0)
        roughness = get_float(ctx, bsdf, "roughness", 0.5, lo=0.0, hi=1.0)
        f0 = (1.0 - metallic) * 0.08 * specular + metallic * base
        n = exponent_from_alpha(max(roughness * roughness, 1e-3))
        ctx.warn(
            bsdf,
            f"{t} drawn as diffuse base_color x (1 - metallic) plus a Blinn highlight (n = {n:.4g}); "
            "its other lobes are not drawn",
        )
        ctx.read[id(bsdf)] = set(bsdf.values) | {c.name or c.tag for c in bsdf.children}
        surface = Surface(
            _material(base * (1.0 - metallic), f0 * (n + 2.0) / 8.0, n, ka=base * (1.0 - metallic) + f0, name=name)
        )
    else:
        ctx.read[id(bsdf)] = set(bsdf.values) | {c.name or c.tag for c in bsdf.children}
        ctx.warn(bsdf, f"BSDF {t!r} has no counterpart in the thesis model: drawn as diffuse 0.5")
        surface = Surface(_material(0.5, 0.0, 10.0, name=name))
    ctx.leftovers(bsdf)
    ctx.surfaces[id(bsdf.values)] = surface
    return surface


def _with_kt(m: Material, kt: np.ndarray, name: str) -> Material:
    return Material(ka=m.ka, kd=m.kd, ks=m.ks, n=m.n, kt=np.clip(kt, 0.0, 1.0), name=name)


def _conductor_f0(ctx: Context, bsdf: Node) -> np.ndarray:
    if "eta" in bsdf.values or "k" in bsdf.values:
        eta = get_color(ctx, bsdf, "eta", 0.0)
        k = get_color(ctx, bsdf, "k", 1.0)
        ext = ior(ctx, bsdf, "ext_ior", 1.000277)
        eta, k = eta / ext, k / ext
        return ((eta - 1.0) ** 2 + k * k) / ((eta + 1.0) ** 2 + k * k)
    name = get_string(ctx, bsdf, "material", "none")
    ctx.mark(bsdf, "ext_ior")
    if name not in CONDUCTOR_F0:
        ctx.warn(bsdf, f"conductor material {name!r} has no tabulated reflectance here: drawn as 0.9 grey")
        return np.full(3, 0.9)
    return np.array(CONDUCTOR_F0[name], dtype=np.float64)


# --- shapes ---------------------------------------------------------------------------------------


def _disk_mesh(sides: int) -> Mesh:
    """Mitsuba's ``disk``: radius 1 in z = 0, facing +z (one polygon, counter-clockwise from +z)."""
    phi = np.arange(sides) * (2.0 * math.pi / sides)
    points = np.stack([np.cos(phi), np.sin(phi), np.zeros(sides)], axis=1)
    return mesh_from_faces(points, [list(range(sides))])


def _tube_mesh(sides: int) -> Mesh:
    """Mitsuba's ``cylinder``: radius 1 about z from z = 0 to 1, open (no caps), facing out."""
    phi = np.arange(sides) * (2.0 * math.pi / sides)
    ring = np.stack([np.cos(phi), np.sin(phi), np.zeros(sides)], axis=1)
    points = np.vstack([ring, ring + [0.0, 0.0, 1.0]])
    s = np.arange(sides)
    s1 = (s + 1) % sides
    normals = np.vstack([ring, ring])  # radial: the tube's own normals, as Mitsuba's
    return mesh_from_faces(points, np.stack([s, s1, sides + s1, sides + s], axis=1).tolist(), normals)


def _frame(d: np.ndarray) -> np.ndarray:
    """A rotation taking +z to unit ``d`` (Mitsuba's ``to_frame``; the roll is irrelevant for a tube)."""
    a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    s = np.cross(d, a)
    s /= np.linalg.norm(s)
    t = np.cross(d, s)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = s, t, d
    return m


def _take(ctx: Context, node: Node, mesh: Mesh) -> Mesh:
    problem = ctx.budget.take(len(mesh.points), mesh.face_count, len(mesh.face_vertices))
    if problem:
        raise node.error(problem)
    return mesh


def _scaled(s) -> np.ndarray:
    return np.diag([*np.broadcast_to(np.asarray(s, np.float64), (3,)), 1.0])


def _translated(t) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = t
    return m


# Mitsuba's rectangle ([-1, 1]^2 in z = 0, facing +z) from our plane ([-0.5, 0.5]^2 in y = 0,
# facing +y): local x -> model x / 2, local y -> -model z / 2, local z -> model y, as
# crosscheck.to_mitsuba.PLANE places Mitsuba's rectangle on ours (here the inverse)
_LOCAL_FROM_PLANE = np.array([[2.0, 0, 0, 0], [0, 0, -2.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def _shape_geometry(ctx: Context, shape: Node) -> tuple[Mesh, np.ndarray, dict | None, float]:
    """``(mesh, world_from_model, primitive, crease_angle_deg)`` of one shape."""
    t = shape.type
    to_world = get_transform(ctx, shape)
    flip = get_bool(ctx, shape, "flip_normals", False)
    if t in ("obj", "ply", "serialized"):
        filename = get_string(ctx, shape, "filename", None)
        if filename is None:
            raise shape.error('expected <string name="filename">')
        path = resolve_path(filename, shape.file, ctx.search)
        if path is None:
            raise shape.error(f"expected an existing mesh file in filename, got {filename!r}")
        if t == "serialized":
            index = get_int(ctx, shape, "shape_index", 0, lo=0, hi=2**31)
            mesh = read_serialized(path, shape_index=index, budget=ctx.budget)
        else:
            if path.suffix.lower() != f".{t}":
                raise shape.error(f"expected a .{t} file for a {t} shape, got {filename!r}")
            mesh = read_mesh(path, budget=ctx.budget)
        face_normals = get_bool(ctx, shape, "face_normals", False)
        ctx.mark(shape, "flip_tex_coords", "max_smooth_angle")
        crease = 0.0 if face_normals else get_float(ctx, shape, "max_smooth_angle", 180.0, lo=0.0, hi=180.0)
        if face_normals and mesh.normals is not None:
            mesh = dataclasses.replace(mesh, normals=None)  # Mitsuba discards the file's normals then
        if flip:
            mesh = _flipped(mesh)
        return mesh, to_world, None, crease
    if t == "sphere":
        centre = get_point(ctx, shape, "center", (0.0, 0.0, 0.0))
        radius = get_float(ctx, shape, "radius", 1.0, lo=0.0, lo_open=True)
        mesh = _take(ctx, shape, PRIMITIVES["sphere"].build(**SPHERE_TESSELLATION))
        mesh = dataclasses.replace(mesh, normals=mesh.points.copy())  # the sphere's own normals, as Mitsuba's
        world = to_world @ _translated(centre) @ _scaled(2.0 * radius)
        return (_flipped(mesh) if flip else mesh), world, {"kind": "sphere", **SPHERE_TESSELLATION}, 60.0
    if t == "cube":
        mesh = _take(ctx, shape, PRIMITIVES["cube"].build())
        return (_flipped(mesh) if flip else mesh), to_world @ _scaled(2.0), {"kind": "cube"}, 0.0
    if t == "rectangle":
        mesh = _take(ctx, shape, PRIMITIVES["plane"].build(divisions=1))
        return (_flipped(mesh) if flip else mesh), to_world @ _LOCAL_FROM_PLANE, {"kind": "plane", "divisions": 1}, 0.0
    if t == "disk":
        mesh = _take(ctx, shape, _disk_mesh(ROUND_SIDES))
        return (_flipped(mesh) if flip else mesh), to_world, None, 0.0
    if t == "cylinder":
        p0 = get_point(ctx, shape, "p0", (0.0, 0.0, 0.0))
        p1 = get_point(ctx, shape, "p1", (0.0, 0.0, 1.0))
        radius = get_float(ctx, shape, "radius", 1.0, lo=0.0, lo_open=True)
        d = p1 - p0
        length = float(np.linalg.norm(d))
        if length < 1e-12:
            raise shape.error("expected p1 away from p0 (the cylinder's axis)")
        mesh = _take(ctx, shape, _tube_mesh(ROUND_SIDES))
        world = to_world @ _translated(p0) @ _frame(d / length) @ _scaled((radius, radius, length))
        return (_flipped(mesh) if flip else mesh), world, None, 60.0
    raise AssertionError(t)


def _flipped(mesh: Mesh) -> Mesh:
    """The same faces wound the other way (``flip_normals``)."""
    faces = [f[::-1] for f in mesh.faces()]
    normals = -mesh.normals if mesh.normals is not None else None
    return Mesh(mesh.points, mesh.face_start, np.concatenate(faces) if faces else mesh.face_vertices, normals)


def shape_objects(
    ctx: Context, shape: Node, *, parent: np.ndarray, lights: list[Light], prefix: str = ""
) -> list[SceneObject]:
    """The objects of one shape (an ``instance`` gives those of its group); area emitters go to ``lights``."""
    check_type(shape)
    ctx.read.setdefault(id(shape), set())
    t = shape.type
    name = prefix + (shape.id or f"{t} (line {shape.line})")
    if t == "shapegroup":
        return []  # drawn only through instances
    if t == "instance":
        groups = [c for c in shape.children if c.tag == "shape" and c.type == "shapegroup"]
        if len(groups) != 1:
            raise shape.error("expected one <ref> to a shapegroup in instance")
        ctx.mark(shape, groups[0].name or "shape")
        world = parent @ get_transform(ctx, shape)
        ctx.leftovers(shape)
        out = []
        for member in groups[0].children:
            if member.tag != "shape":
                continue
            ctx.read.setdefault(id(groups[0]), set()).add(member.name or "shape")
            out += shape_objects(ctx, member, parent=world, lights=lights, prefix=name + "/")
        ctx.leftovers(groups[0])
        return out
    if t not in ("obj", "ply", "serialized", "sphere", "cube", "rectangle", "disk", "cylinder"):
        ctx.read[id(shape)] = set(shape.values) | {c.name or c.tag for c in shape.children}
        ctx.warn(shape, f"shape {t!r} not rendered (no polygon form here)")
        return []
    mesh, world_from_model, primitive, crease = _shape_geometry(ctx, shape)
    world_from_model = parent @ world_from_model
    surface = DEFAULT_SURFACE
    glow = np.zeros(3)
    for c in shape.children:
        if c.tag == "bsdf":
            ctx.mark(shape, c.name or "bsdf")
            surface = material(ctx, c)
        elif c.tag == "emitter":
            ctx.mark(shape, c.name or "emitter")
            if c.type != "area":
                raise c.error("expected only an area emitter inside a <shape>")
            more, radiance = area_emitter(ctx, c, mesh, world_from_model)
            lights += more
            glow = glow + radiance
        elif c.tag in ("medium",):
            ctx.mark(shape, c.name or c.tag)
            ctx.warn(c, "participating media not rendered")
    ctx.leftovers(shape)
    ctx.objects_made += 1
    if ctx.objects_made > MAX_OBJECTS:  # instances of groups could multiply them without end
        raise shape.error(f"expected at most {MAX_OBJECTS} objects in the scene")
    obj = SceneObject(
        name=name,
        mesh=mesh,
        world_from_model=world_from_model,
        material=surface.material,
        shading="phong",
        crease_angle_deg=crease,
        closed=not surface.two_sided,
        primitive=primitive,
    )
    if np.any(glow > 0.0):
        ctx.glow[id(obj)] = glow
    return [obj]


# --- lights ---------------------------------------------------------------------------------------

INVERSE_SQUARE = np.array([0.0, 0.0, 1.0])


def _position_and_axis(ctx: Context, node: Node, *, position_key: str | None) -> tuple[np.ndarray, np.ndarray]:
    to_world = get_transform(ctx, node)
    p = to_world[:3, 3].copy()
    if position_key and position_key in node.values:
        p = get_point(ctx, node, position_key, (0, 0, 0))
    d = to_world[:3, 2].copy()
    return p, d / np.linalg.norm(d)


def spot_cone_deg(cutoff_deg: float, beam_deg: float) -> float:
    """The Warn cone that stands for Mitsuba's spot: the angle where its ramp reads 0.5.

    Mitsuba's spot is 1 inside ``beam_width``, 0 outside ``cutoff_angle`` and linear in the
    angle between them; the hard cone half-way is wrong by at most 0.5, over the band of
    ``(cutoff - beam) / 2`` on either side, and carries the same power to first order.
    """
    return 0.5 * (cutoff_deg + min(beam_deg, cutoff_deg))


def emitter_lights(ctx: Context, emitter: Node) -> list[Light]:
    """One emitter outside a shape as thesis lights (``area`` emitters: :func:`area_emitter`)."""
    check_type(emitter)
    ctx.read.setdefault(id(emitter), set())
    t = emitter.type
    ctx.mark(emitter, "sampling_weight")
    out: list[Light] = []
    if t == "point":
        intensity = get_color(ctx, emitter, "intensity", 1.0)
        p, _ = _position_and_axis(ctx, emitter, position_key="position")
        out.append(Light("point", intensity / math.pi, position=p, attenuation=INVERSE_SQUARE.copy()))
    elif t == "spot":
        intensity = get_color(ctx, emitter, "intensity", 1.0)
        cutoff = get_float(ctx, emitter, "cutoff_angle", 20.0, lo=0.0, hi=180.0, lo_open=True)
        beam = get_float(ctx, emitter, "beam_width", cutoff * 0.75, lo=0.0, hi=180.0)
        if _child(ctx, emitter, "texture") is not None:
            ctx.warn(emitter, "spot texture not projected: a uniform beam")
        p, d = _position_and_axis(ctx, emitter, position_key=None)
        cone = spot_cone_deg(cutoff, beam)
        out.append(Light("spot", intensity / math.pi, position=p, direction=d, attenuation=INVERSE_SQUARE.copy(),
                         exponent=0.0, cutoff_deg=cone))  # fmt: skip
    elif t == "directional":
        irradiance = get_color(ctx, emitter, "irradiance", 1.0)
        to_world = get_transform(ctx, emitter)
        if "direction" in emitter.values:
            d = get_point(ctx, emitter, "direction", (0, 0, 1))
            if np.linalg.norm(d) < 1e-12:
                v = emitter.values["direction"]
                raise InputError(v.file, f'line {v.line} <vector name="direction">', "expected a non-zero direction")
            d = to_world[:3, :3] @ d
        else:
            d = to_world[:3, 2]
        out.append(Light("directional", irradiance / math.pi, direction=d / np.linalg.norm(d)))
    elif t == "constant":
        radiance = get_color(ctx, emitter, "radiance", 1.0)
        out.append(Light("ambient", radiance))
        ctx.background = ctx.background + radiance
        ctx.warn(emitter, "constant emitter drawn as ambient light Ia = its radiance (unoccluded, no shadows)")
    elif t == "envmap":
        scale = get_float(ctx, emitter, "scale", 1.0, lo=0.0)
        filename = get_string(ctx, emitter, "filename", None)
        mean = _envmap_mean(ctx, emitter, filename)
        ctx.mark(emitter, "to_world", "mis_compensation")
        ctx.warn(emitter, f"envmap drawn as ambient light Ia = {_show(scale * mean)} (scale x its mean radiance) "
                 "and as the background: its directions and shadows are lost")  # fmt: skip
        out.append(Light("ambient", scale * mean))
        ctx.background = ctx.background + scale * mean
    elif t == "area":
        raise emitter.error("expected an area emitter inside a <shape>")
    else:
        ctx.read[id(emitter)] = set(emitter.values) | {c.name or c.tag for c in emitter.children}
        ctx.warn(emitter, f"emitter {t!r} not rendered (no counterpart in the thesis model)")
    ctx.leftovers(emitter)
    return out


def area_emitter(
    ctx: Context, emitter: Node, mesh: Mesh, world_from_model: np.ndarray
) -> tuple[list[Light], np.ndarray]:
    """An ``area`` emitter on its shape: the point lights standing for it, and its glow (radiance).

    The glow is what a viewer sees of the emitter itself; :func:`scene_from_tree` draws it as
    the shape's ambient term (``ka * Ia`` = the radiance). An emitter with ``sampling_weight``
    0 (Mitsuba never picks it as a light: the export of an ambient term writes one) only glows.
    """
    check_type(emitter)
    ctx.read.setdefault(id(emitter), set())
    radiance = get_color(ctx, emitter, "radiance", 1.0)
    weight = get_float(ctx, emitter, "sampling_weight", 1.0, lo=0.0)
    lights = area_lights(mesh, world_from_model, radiance) if weight > 0.0 else []
    if lights:
        ctx.warn(
            emitter,
            f"area emitter drawn as {AREA_SAMPLES} point lights on its surface, its glow as the shape's ambient term",
        )
    ctx.leftovers(emitter)
    return lights, radiance


def _envmap_mean(ctx: Context, emitter: Node, filename: str | None) -> np.ndarray:
    """The mean radiance of an environment map (its pixels' mean; 1 when it cannot be read)."""
    if filename is None:
        raise emitter.error('expected <string name="filename"> for envmap')
    path = resolve_path(filename, emitter.file, ctx.search)
    if path is None:
        raise emitter.error(f"expected an existing image in filename, got {filename!r}")
    try:
        from ..image_io import read_image

        pixels, _ = read_image(path)
    except (InputError, ImportError, OSError) as error:
        ctx.warn(emitter, f"envmap {filename!r} not read ({error}): mean radiance taken as 1")
        return np.ones(3)
    rgb = pixels[..., :3] if pixels.shape[-1] >= 3 else np.repeat(pixels[..., :1], 3, axis=-1)
    # mean over the sphere: rows of an equirectangular map weighted by sin(theta)
    theta = (np.arange(rgb.shape[0]) + 0.5) * math.pi / rgb.shape[0]
    w = np.sin(theta)[:, None, None]
    return (rgb * w).sum(axis=(0, 1)) / (w.sum() * rgb.shape[1])


def _r2(k: int) -> np.ndarray:
    """``k`` points of Roberts' R2 low-discrepancy sequence in the unit square (deterministic)."""
    g = 1.32471795724474602596  # the plastic number
    i = np.arange(1, k + 1)[:, None]
    return np.mod(0.5 + i * np.array([1.0 / g, 1.0 / (g * g)]), 1.0)


def area_lights(mesh: Mesh, world_from_model: np.ndarray, radiance: np.ndarray, k: int = AREA_SAMPLES) -> list[Light]:
    """``k`` spot lights standing for a Lambertian area emitter of ``radiance``.

    The emitter's faces (fanned into triangles, world space) are sampled by area: sample ``i``
    takes the triangle where the area's cumulative distribution reaches ``(i + 0.5) / k`` and
    a point in it from the R2 sequence. Each light sits on the surface with the intensity of
    ``1/k`` of the emitter, ``L A / (k pi)`` (the ``1/pi`` of every light, see the module
    docstring), and a Phong spot exponent of 1 about the face normal: ``max(cos, 0)``, the
    Lambertian emitter's cosine, dark behind it as Mitsuba's one-sided emitter is.
    """
    p = (world_from_model[:3, :3] @ mesh.points.T).T + world_from_model[:3, 3]
    tris = []
    for face in mesh.faces():
        for j in range(1, len(face) - 1):
            tris.append((face[0], face[j], face[j + 1]))
    tri = p[np.asarray(tris, dtype=np.int64)]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    total = float(area.sum())
    if total <= 0.0:
        return []
    cdf = np.cumsum(area) / total
    chosen = np.minimum(np.searchsorted(cdf, (np.arange(k) + 0.5) / k), len(tri) - 1)
    uv = _r2(k)
    su = np.sqrt(uv[:, 0])
    b0, b1 = 1.0 - su, uv[:, 1] * su
    t = tri[chosen]
    points = b0[:, None] * t[:, 0] + b1[:, None] * t[:, 1] + (1.0 - b0 - b1)[:, None] * t[:, 2]
    normals = cross[chosen] / np.maximum(np.linalg.norm(cross[chosen], axis=1, keepdims=True), 1e-300)
    size = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    intensity = np.asarray(radiance, np.float64) * total / (k * math.pi)
    return [
        Light("spot", intensity.copy(), position=x + 1e-6 * size * n, direction=n, attenuation=INVERSE_SQUARE.copy(),
              exponent=1.0, cutoff_deg=90.0)
        for x, n in zip(points, normals, strict=True)
    ]  # fmt: skip


# --- the whole scene ------------------------------------------------------------------------------


def _draw_glow(ctx: Context, objects: list[SceneObject], lights: list[Light]) -> tuple[list[SceneObject], list[Light]]:
    """The area emitters' own radiance drawn through the ambient term, which no other term can carry.

    Per channel, with ``A`` the ambient light the scene has (its ``constant`` / ``envmap``
    emitters): ``Ia = A`` where ``A > 0``, else 1 (added as one more ambient light), and every
    object's ``ka = (albedo * A + glow) / Ia``. A glowing surface then reads its radiance plus
    what the lights give it, as in Mitsuba (both sides of a two-sided emitter, where Mitsuba's
    glows on the front only); the others keep ``ka * Ia = albedo * A``.
    """
    if not ctx.glow or ctx.hide_emitters:
        return objects, lights
    ambient = sum((light.intensity for light in lights if light.kind == "ambient"), np.zeros(3))
    ia = np.where(ambient > 0.0, ambient, 1.0)
    out = []
    for obj in objects:
        m = obj.material
        ka = (m.ka * ambient + ctx.glow.get(id(obj), np.zeros(3))) / ia
        material = Material(ka=ka, kd=m.kd, ks=m.ks, n=m.n, kt=m.kt, name=m.name)
        out.append(dataclasses.replace(obj, material=material))
    if np.any(ia != ambient):
        lights = [*lights, Light("ambient", ia - ambient)]
    return out, lights


def scene_from_tree(
    root: Node, *, search: list[Path], spectra: list[str], source: Path
) -> tuple[Scene, tuple[str, ...]]:
    """The scene of a parsed XML tree and its warnings (one line each, in document order)."""
    ctx = Context(search=search)
    for where in spectra:
        ctx.warnings.append(f"{where}: wavelength:value spectrum drawn as the grey of its mean value")
    sensors = [c for c in root.children if c.tag == "sensor"]
    if not sensors:
        raise InputError(source, "", "expected a <sensor> (perspective, thinlens or orthographic)")
    cam = camera(ctx, sensors[0])
    for extra in sensors[1:]:
        ctx.warn(extra, "only the first sensor is rendered")
    objects: list[SceneObject] = []
    lights: list[Light] = []
    if root.values:  # Mitsuba refuses properties of the scene itself as unused
        ctx.warn(root, "not mapped, ignored: " + ", ".join(root.values))
    for c in root.children:
        check_type(c)
        if c.tag == "shape":
            objects += shape_objects(ctx, c, parent=np.eye(4), lights=lights)
        elif c.tag == "emitter":
            lights += emitter_lights(ctx, c)
        elif c.tag == "integrator":
            ctx.hide_emitters = get_bool(ctx, c, "hide_emitters", False)
            ctx.read[id(c)] = set(c.values)
            if c.type != "direct":
                ctx.warn(c, f"integrator {c.type!r}: only direct light (and ambient) is rendered")
        elif c.tag in ("medium",) and c.id is None:
            ctx.warn(c, "participating media not rendered")
        if len(objects) > MAX_OBJECTS:
            raise c.error(f"expected at most {MAX_OBJECTS} objects in the scene")
        if len(lights) > MAX_LIGHTS:
            raise c.error(f"expected at most {MAX_LIGHTS} lights (an area emitter gives {AREA_SAMPLES})")
    objects, lights = _draw_glow(ctx, objects, lights)
    if not ctx.hide_emitters:  # the environment is seen where no surface is, as in Mitsuba
        cam = dataclasses.replace(cam, background_linear=ctx.background.copy())
    scene = Scene(camera=cam, objects=tuple(objects), lights=tuple(lights), specular="blinn", path=source)
    return scene, tuple(dict.fromkeys(ctx.warnings))
