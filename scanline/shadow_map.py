"""Shadow maps (Williams 1978): depth images rendered from each light, looked up per shading point.

``[render] shadows = "map"``. Each shadowing light gets one or six depth images, rendered by this
renderer itself (:func:`scanline.pipeline.render`, flat shading, the ``depth`` AOV) from a camera
at the light:

- a **point light**: a cube map, six 90-degree frusta along +x, -x, +y, -y, +z, -z (the
  face a point is looked up in is the major axis of ``p - L``);
- a **spot light**: one square frustum along its axis covering the Warn cone; a spot without a
  cone, or with a cutoff above :data:`SPOT_FRUSTUM_MAX_CUTOFF_DEG`, gets a cube map;
- a **directional light**: one parallel (orthographic) camera looking along the light, fitted to
  the bounds of every object of the scene, casters and receivers.

Every face is widened by a border of :func:`border_texels` texels on each side, so that the
filter's whole window (and the texels around it that the slope estimate reads) lies inside the
face a point is looked up in: the cube map has no seams, and a spot's cone and a directional
map's scene bounds are covered with the whole window. A point outside every face of a spot or
directional map (or behind its camera) counts as lit.

What the maps hold
------------------
Caster objects only (``casters[o]`` True). **Transparent casters are left out** (their material
has ``kt > 0`` anywhere, :attr:`~scanline.scene.model.Material.transparent`): the map technique
has one depth per texel and cannot filter light through a surface; the volumes technique does.
The remaining casters are rendered opaque (``transparency="off"``). Closed objects are culled as
usual (their front faces towards the light block); open objects keep their back faces, so an
open caster blocks light whichever side faces the light. Texels seeing no caster hold 0.

The comparison
--------------
A texel stores ``d``, the caster's depth along the face's view axis at the texel centre. The
point's own depth is compared as the renderer's depth key (``kappa = -1 / depth`` for a
perspective face, ``depth`` for a parallel one), which is affine across the map for a planar
surface. The point ``p`` is lit by texel ``t`` when::

    kappa(p) <= kappa(d_t) + g_x (|u_t - u| + bias) + g_y (|v_t - v| + bias) + bias * texel(p)

- ``(u, v)`` is ``p``'s position on the map and ``(u_t, v_t)`` the texel centre, in texels;
- ``g_x, g_y`` (key units per texel) is the larger of the caster surface's slope at texel ``t``
  and at the texel ``p`` falls in (when that texel is ``p``'s own surface, within the same
  allowance). A slope is, per axis, the smaller of the two one-sided differences to the
  neighbouring texels (the smooth side of a silhouette; 0 with no caster neighbour). On a plane
  it is exact, so a lit plane is not self-shadowed at any angle (no acne); on a convex surface
  ``p``'s own slope covers the surface bending away from its tangent plane under the filter;
- ``bias`` is in **texels of the map**: the surface may lie ``bias`` texels further along its
  slope, and ``bias`` times ``texel(p)`` deeper, ``texel(p)`` being the world width of one texel
  at the point's depth (``2 depth / (x_scale R)``, perspective; ``view_height / R``, parallel)
  expressed in key units. It absorbs float32 rounding of ``d`` and the facets of a tessellated
  curve. Scale-free: the same ``bias`` works for a scene in millimetres or kilometres.

Filtering
---------
``filter = "none"``: one comparison, the texel ``p`` falls in (0 or 1).
``filter = "pcf"``: percentage-closer filtering (Reeves, Salesin and Cook 1987) over
``pcf_taps x pcf_taps`` taps one texel apart centred on ``p`` (``pcf_taps`` is taps **per
side**), each tap the bilinear blend of its four texels' comparisons (as graphics hardware
does), so the visible fraction varies continuously with ``p``: 0 or 1 away from a shadow's
boundary, between them within about ``pcf_taps / 2`` texels of it. ``pcf_taps = 1`` is the
hardware's 2 x 2 bilinear comparison.

Camera near plane
-----------------
Each map camera's near plane is :data:`NEAR_FRACTION` of the diagonal of the box holding every
object and the light (1e-5: a caster closer than that to a point light is clipped). The depth key
is float64, so a small near costs no precision.

Defaults and the measurements behind them
-----------------------------------------
``python tests/test_shadow_map.py --measure`` builds maps of one scene (a sphere of 760 faces, a
tilted cube dipping into an 8 x 8 floor, a tilted open square, an open tilted cylinder) under a
point light, a spot of 40 degrees and a directional light 70 degrees from the floor's normal,
and compares the lookup at 4000 points sampled uniformly by area on the faces turned towards
the light with the exact visibility by brute-force ray casting against the scene's triangles
(CONVENTIONS.md, "Shadows": a point's own polygon does not shadow it). ``err`` is the mean of
``|map - exact|`` over the points; ``acne`` the share of the points that are exactly lit, on faces
turned at least 10 degrees towards the light, with 8 points 3 texels of the 256 map around them
exactly lit too, that read below 1. Measured on a shared 2-core machine:

=========  ======  ====================  ====================  ====================
res        filter  point err / acne      spot err / acne       directional err / acne
=========  ======  ====================  ====================  ====================
256        none    0.0045 / 0            0.0020 / 0            0.0050 / 0.0003
256        pcf1    0.0033 / 0            0.0027 / 0.0003       0.0059 / 0.0015
256        pcf3    0.0071 / 0.0003       0.0076 / 0.0006       0.0132 / 0.0070
1024       none    0.0000 / 0            0.0000 / 0            0.0013 / 0
1024       pcf1    0.0009 / 0            0.0004 / 0            0.0014 / 0
1024       pcf3    0.0016 / 0            0.0016 / 0.0003       0.0033 / 0.0006
2048       pcf1    0.0004 / 0            0.0006 / 0            0.0003 / 0
=========  ======  ====================  ====================  ====================

(all at ``bias = 1``.) ``bias = 0`` has acne everywhere (4-16 % of lit points with ``"none"``,
12-98 % with PCF: float32 rounding of the stored depth alone); 0.25 leaves a little more than 1
(spot, 256, none: 0.0006 against 0); from 0.5 to 2 the acne and the error barely move (the slope
term does the work), and a 128-texel map of a 760-face sphere needs 1 with PCF
(``test_lit_sphere_is_not_self_shadowed``): **bias = 1**.
The error falls about linearly with the resolution (it lives within a texel or two of the
shadow's outline); building a 1000-face scene's maps took 0.04 s (cube map), 0.016 s (spot),
0.008 s (directional) at 1024 and 0.14 / 0.044 / 0.025 s at 2048, and a cube map holds
6 R^2 float32 (24 MiB at 1024, 96 MiB at 2048): **resolution = 1024**. Against a hard-shadow
truth every filter adds error at the outline (it blurs it on purpose, which removes the
texel staircase); ``pcf_taps = 1`` (2 x 2 bilinear) adds the least and costs least per lookup
(1M random floor points on a 1024 cube map: none 120 ns, pcf1 140 ns, pcf3 320 ns, pcf5
830 ns each): **filter = "pcf", pcf_taps = 1**. Wider soft edges: raise ``pcf_taps``.

References
----------
Williams, L. (1978). Casting curved shadows on curved surfaces. SIGGRAPH '78, 270-274.
Reeves, W. T., Salesin, D. H., Cook, R. L. (1987). Rendering antialiased shadows with depth
maps. SIGGRAPH '87, 283-291.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from . import kernel_cache  # noqa: F401  (first: the kernels' cache stamp, scanline/kernel_cache.py)
from .camera import make_view
from .scene.model import Camera, Light, Scene

# The map layout of a shadow light (ShadowMaps.light_kind)
MAP_CUBE = 0  # six perspective faces, 90 degrees plus the border: point lights, wide spots
MAP_FRUSTUM = 1  # one perspective face along the spot axis
MAP_PARALLEL = 2  # one parallel face along the light: directional lights

FILTERS = ("none", "pcf")  # ShadowMaps.params[P_FILTER] is the index

# One map face's camera as the lookup reads it (ShadowMaps.camera rows), offsets named once here
C_CAMERA_FROM_WORLD = 0  # the rotation camera_from_world[:3, :3], row-major, 9 numbers
C_EYE = 9  # eye_world, 3 numbers
C_PERSPECTIVE = 12  # 1.0 perspective, 0.0 parallel
C_X_SCALE, C_Y_SCALE = 13, 14  # x_clip = x_scale * x_camera (see scanline.camera.View)
C_TEXEL = 15  # world width of one texel at unit depth (perspective) or anywhere (parallel)
CAMERA_COLUMNS = 16

# ShadowMaps.params
P_BIAS = 0  # depth bias in texels
P_FILTER = 1  # index into FILTERS
P_TAPS = 2  # PCF taps per side
PARAM_COLUMNS = 3

SPOT_FRUSTUM_MAX_CUTOFF_DEG = 80.0  # a wider cone (or none) gets a cube map
NEAR_FRACTION = 1e-5  # the map cameras' near plane, as a fraction of the scene's diagonal

# Cube faces: view axis and an up vector not parallel to it
CUBE_AXES = (
    ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
)


@dataclass(frozen=True)
class ShadowMapSettings:
    """``[render] shadow_map``: the shadow-map technique's options.

    Attributes
    ----------
    resolution : int
        Texels per side of each map face, border included (a cube map has six faces).
    bias : float
        Constant depth bias in texels of the map (the world width of one texel at the point's
        depth), on top of the slope term; see the module docstring.
    filter : {"none", "pcf"}
        One comparison per lookup, or percentage-closer filtering.
    pcf_taps : int
        Taps per side of the filter's square grid (``pcf_taps ** 2`` taps in all).
    """

    resolution: int = 1024
    bias: float = 1.0
    filter: str = "pcf"
    pcf_taps: int = 1

    def __post_init__(self) -> None:
        if not (isinstance(self.resolution, int | np.integer) and 16 <= self.resolution <= 8192):
            raise ValueError(f"shadow map resolution: expected 16..8192 texels, got {self.resolution!r}")
        if not (math.isfinite(self.bias) and self.bias >= 0.0):
            raise ValueError(f"shadow map bias: expected a finite number >= 0 (texels), got {self.bias!r}")
        if self.filter not in FILTERS:
            raise ValueError(f"shadow map filter: expected one of {', '.join(FILTERS)}, got {self.filter!r}")
        if not (isinstance(self.pcf_taps, int | np.integer) and 1 <= self.pcf_taps <= 15):
            raise ValueError(f"shadow map pcf_taps: expected 1..15 taps per side, got {self.pcf_taps!r}")


def border_texels(settings: ShadowMapSettings) -> int:
    """Texels added on each side of a face: the filter's half window, and one for the slope."""
    taps = settings.pcf_taps if settings.filter == "pcf" else 0
    return (taps + 1) // 2 + 2


class ShadowMaps(NamedTuple):
    """Every shadow light's depth maps, as the kernels read them (Numba types it as a tuple).

    Attributes
    ----------
    depth : (M, R, R) float32
        The ``M`` map faces, each ``R x R`` texels (row 0 at the top, as an image): the casters'
        depth along the face's view axis at the texel centre, world units; 0 where no caster.
    camera : (M, CAMERA_COLUMNS) float64
        Each face's camera at the ``C_*`` offsets.
    light_first : (S + 1,) int64
        Shadow light ``s`` owns faces ``light_first[s]:light_first[s + 1]`` (6 for a cube map,
        in the order of :data:`CUBE_AXES`; else 1).
    light_kind : (S,) int64
        Each shadow light's map layout: :data:`MAP_CUBE`, :data:`MAP_FRUSTUM`, :data:`MAP_PARALLEL`.
    params : (PARAM_COLUMNS,) float64
        ``bias`` (texels), ``filter`` (index into :data:`FILTERS`), ``pcf_taps`` (per side).
    """

    depth: np.ndarray
    camera: np.ndarray
    light_first: np.ndarray
    light_kind: np.ndarray
    params: np.ndarray

    @classmethod
    def empty(cls, settings: ShadowMapSettings | None = None) -> ShadowMaps:
        """No shadow light (S = 0, M = 0), with the arrays' kernel types."""
        return cls(
            depth=np.zeros((0, 1, 1), np.float32),
            camera=np.zeros((0, CAMERA_COLUMNS), np.float64),
            light_first=np.zeros(1, np.int64),
            light_kind=np.zeros(0, np.int64),
            params=_params(settings or ShadowMapSettings()),
        )

    @property
    def light_count(self) -> int:
        return len(self.light_kind)

    @property
    def resolution(self) -> int:
        return self.depth.shape[1] if len(self.depth) else 0


def _params(settings: ShadowMapSettings) -> np.ndarray:
    params = np.zeros(PARAM_COLUMNS, np.float64)
    params[P_BIAS] = settings.bias
    params[P_FILTER] = FILTERS.index(settings.filter)
    params[P_TAPS] = settings.pcf_taps
    return params


def _camera_row(camera: Camera, resolution: int) -> np.ndarray:
    """A map camera packed at the ``C_*`` offsets, from the view the renderer builds of it."""
    view = make_view(camera, width_px=resolution, height_px=resolution)
    row = np.zeros(CAMERA_COLUMNS, np.float64)
    row[C_CAMERA_FROM_WORLD : C_CAMERA_FROM_WORLD + 9] = view.camera_from_world[:3, :3].ravel()
    row[C_EYE : C_EYE + 3] = view.eye_world
    row[C_PERSPECTIVE] = float(view.perspective)
    row[C_X_SCALE], row[C_Y_SCALE] = view.x_scale, view.y_scale
    row[C_TEXEL] = 2.0 / (view.x_scale * resolution)
    return row


def _up_for(forward: np.ndarray) -> np.ndarray:
    """A world axis far from parallel to ``forward``."""
    return np.eye(3)[int(np.argmin(np.abs(forward)))]


def scene_bounds(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """World-space ``(lo, hi)`` (3,) of every object's vertices (zeros for an empty scene)."""
    los, his = [], []
    for obj in scene.objects:
        if len(obj.mesh.points):
            m = obj.world_from_model
            p_world = obj.mesh.points @ m[:3, :3].T + m[:3, 3]
            los.append(p_world.min(axis=0))
            his.append(p_world.max(axis=0))
    if not los:
        return np.zeros(3), np.zeros(3)
    return np.min(los, axis=0), np.max(his, axis=0)


def map_cameras(light: Light, scene: Scene, settings: ShadowMapSettings) -> tuple[int, list[Camera]]:
    """The map layout of one shadow light and its face cameras (square, ``resolution`` texels)."""
    lo, hi = scene_bounds(scene)
    resolution = settings.resolution
    widen = resolution / (resolution - 2 * border_texels(settings))  # the border, as a factor
    black = np.zeros(3)

    def camera(eye, forward, up, **lens) -> Camera:
        return Camera(
            eye=np.asarray(eye, np.float64), look_at=np.asarray(eye, np.float64) + forward,
            up=np.asarray(up, np.float64), width_px=resolution, height_px=resolution, background_linear=black, **lens,
        )  # fmt: skip

    if light.kind == "directional":
        forward = light.direction / np.linalg.norm(light.direction)
        up = _up_for(forward)
        right = np.cross(forward, up)
        right /= np.linalg.norm(right)
        true_up = np.cross(right, forward)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        a, b, t = corners @ right, corners @ true_up, corners @ forward
        diagonal = max(float(np.linalg.norm(hi - lo)), 1e-12)
        half = max(a.max() - a.min(), b.max() - b.min(), 1e-9 * diagonal) / 2.0 * widen
        centre = (a.max() + a.min()) / 2.0 * right + (b.max() + b.min()) / 2.0 * true_up
        # the eye behind everything along the light, a tenth of the diagonal back from the nearest corner
        eye = centre + (t.min() - 0.1 * diagonal) * forward
        lens = dict(projection="parallel", fov_deg=90.0, view_height=2.0 * half, near=NEAR_FRACTION * diagonal)
        return MAP_PARALLEL, [camera(eye, forward, true_up, **lens)]

    position = light.position.astype(np.float64)
    diagonal = max(float(np.linalg.norm(np.maximum(hi, position) - np.minimum(lo, position))), 1e-12)
    near = NEAR_FRACTION * diagonal
    if light.kind == "spot" and light.cutoff_deg is not None and light.cutoff_deg <= SPOT_FRUSTUM_MAX_CUTOFF_DEG:
        forward = light.direction / np.linalg.norm(light.direction)
        fov = 2.0 * math.degrees(math.atan(math.tan(math.radians(light.cutoff_deg)) * widen))
        lens = dict(projection="perspective", fov_deg=fov, view_height=1.0, near=near)
        return MAP_FRUSTUM, [camera(position, forward, _up_for(forward), **lens)]
    fov = 2.0 * math.degrees(math.atan(widen))  # 90 degrees plus the border
    lens = dict(projection="perspective", fov_deg=fov, view_height=1.0, near=near)
    return MAP_CUBE, [camera(position, np.array(axis), np.array(up), **lens) for axis, up in CUBE_AXES]


def build_shadow_maps(
    scene: Scene, lights: Sequence[Light], settings: ShadowMapSettings, *, casters: Sequence[bool]
) -> ShadowMaps:
    """Render the depth maps of every shadow light.

    Parameters
    ----------
    scene : Scene
        The scene being rendered: its objects are the casters (and, for a directional light,
        the bounds the map covers).
    lights : sequence of Light
        The shadowing lights (point, spot, directional), shadow light ``s = 0 .. S - 1`` in order.
    settings : ShadowMapSettings
    casters : sequence of bool, one per scene object
        True: the object casts shadows (a transparent one is left out all the same, see the
        module docstring).

    Returns
    -------
    ShadowMaps
    """
    from .pipeline import RenderOptions, render  # the pipeline will import this module
    from .prepare import prepare_scene

    if len(casters) != len(scene.objects):
        raise ValueError(f"casters: expected one flag per object ({len(scene.objects)}), got {len(casters)}")
    if not lights:
        return ShadowMaps.empty(settings)
    kinds, rows, first, cameras = [], [], [0], []
    for light in lights:
        if light.kind not in ("point", "spot", "directional"):
            raise ValueError(f"shadow lights: expected point, spot or directional, got {light.kind!r}")
        kind, faces = map_cameras(light, scene, settings)
        kinds.append(kind)
        cameras += faces
        rows += [_camera_row(c, settings.resolution) for c in faces]
        first.append(first[-1] + len(faces))

    kept = tuple(
        dataclasses.replace(obj, interpolation="scanline")
        for obj, casts in zip(scene.objects, casters, strict=True)
        if casts and not obj.material.transparent
    )
    resolution = settings.resolution
    depth = np.zeros((len(cameras), resolution, resolution), np.float32)
    if kept:
        casting = dataclasses.replace(scene, objects=kept, lights=(), antialias=(1, 1), load_warnings=())
        prepared = prepare_scene(casting, shading="flat")  # once: it does not depend on the camera
        options = RenderOptions(aovs=("depth",), shading="flat", transparency="off", antialias=(1, 1), shadows="none")
        frame = None
        for m, face_camera in enumerate(cameras):
            # each face renders into the previous face's buffers (same size, same AOVs)
            frame = render(dataclasses.replace(casting, camera=face_camera), options, prepared=prepared, out=frame)
            depth[m] = frame.aovs["depth"]
    return ShadowMaps(
        depth=depth,
        camera=np.array(rows, np.float64).reshape(-1, CAMERA_COLUMNS),
        light_first=np.asarray(first, np.int64),
        light_kind=np.asarray(kinds, np.int64),
        params=_params(settings),
    )


@nb.njit(cache=True, error_model="numpy", inline="always")
def _key(d, perspective):
    """The renderer's depth key of a depth (affine across the map for a plane)."""
    return -1.0 / d if perspective else d


@nb.njit(cache=True, error_model="numpy", inline="always")
def _slope(depth, face, j, i, dj, di, k0, perspective):
    """One axis's slope of the caster surface at texel (j, i), key units per texel.

    The smaller of the two one-sided differences to caster neighbours (the smooth side of an
    edge), 0 with neither.
    """
    size = depth.shape[1]
    best = -1.0
    ja, ia, jb, ib = j + dj, i + di, j - dj, i - di
    if 0 <= ja < size and 0 <= ia < size:
        d = depth[face, ja, ia]
        if d > 0.0:
            best = abs(_key(d, perspective) - k0)
    if 0 <= jb < size and 0 <= ib < size:
        d = depth[face, jb, ib]
        if d > 0.0:
            g = abs(_key(d, perspective) - k0)
            if best < 0.0 or g < best:
                best = g
    return best if best > 0.0 else 0.0


@nb.njit(cache=True, error_model="numpy", inline="always")
def _tap_weight(c, u, n):
    """Weight of a texel centred at ``c`` in ``n`` bilinear taps one texel apart centred on ``u``."""
    w = 0.0
    for a in range(n):
        t = abs(c - (u + a - 0.5 * (n - 1)))
        if t < 1.0:
            w += 1.0 - t
    return w


@nb.njit(cache=True, error_model="numpy")
def map_visibility(depth, camera, light_first, light_kind, params, s, px, py, pz):
    """Visible fraction of shadow light ``s`` at a world point, by its shadow map.

    Parameters
    ----------
    depth, camera, light_first, light_kind, params
        The arrays of a :class:`ShadowMaps`, in its field order (unpack the record once).
    s : int
        The shadow light (``0 <= s < S``).
    px, py, pz : float
        The point, world space.

    Returns
    -------
    float
        1 lit, 0 shadowed, between with PCF (``params[P_FILTER] == 1``). A point outside every
        face of a spot or directional light's map, or behind its camera, is lit.
    """
    face = light_first[s]
    ex, ey, ez = camera[face, C_EYE], camera[face, C_EYE + 1], camera[face, C_EYE + 2]
    if light_kind[s] == MAP_CUBE:
        # the face of the major axis of p - L (+x, -x, +y, -y, +z, -z)
        dx, dy, dz = px - ex, py - ey, pz - ez
        ax, ay, az = abs(dx), abs(dy), abs(dz)
        if ax >= ay and ax >= az:
            face += 0 if dx >= 0.0 else 1
        elif ay >= az:
            face += 2 if dy >= 0.0 else 3
        else:
            face += 4 if dz >= 0.0 else 5
    # to the face's camera space
    qx, qy, qz = px - ex, py - ey, pz - ez
    r = C_CAMERA_FROM_WORLD
    xc = camera[face, r] * qx + camera[face, r + 1] * qy + camera[face, r + 2] * qz
    yc = camera[face, r + 3] * qx + camera[face, r + 4] * qy + camera[face, r + 5] * qz
    zc = camera[face, r + 6] * qx + camera[face, r + 7] * qy + camera[face, r + 8] * qz
    z = -zc  # depth along the view axis
    perspective = camera[face, C_PERSPECTIVE] > 0.5
    size = depth.shape[1]
    visible = 1.0
    if z > 0.0:
        w = z if perspective else 1.0
        u = (camera[face, C_X_SCALE] * xc / w + 1.0) * 0.5 * size  # raster x, texels
        v = (1.0 - camera[face, C_Y_SCALE] * yc / w) * 0.5 * size  # raster y, texels (down)
        key = _key(z, perspective)
        texel = camera[face, C_TEXEL] * (z if perspective else 1.0)  # world width of a texel at p
        b = params[P_BIAS]  # texels
        bias = b * texel / (z * z) if perspective else b * texel  # b texels of lateral width, in key units
        pcf = params[P_FILTER] > 0.5
        n = int(params[P_TAPS]) if pcf else 1
        if pcf:
            i0 = int(math.floor(u - 0.5 - 0.5 * (n - 1)))
            j0 = int(math.floor(v - 0.5 - 0.5 * (n - 1)))
            width = n + 1
        else:
            i0, j0, width = int(math.floor(u)), int(math.floor(v)), 1
        # the receiver's own slope, from the texel p falls in when that texel is p's surface:
        # on a convex surface the taps' surface bends away from p's tangent plane
        px_slope, py_slope = 0.0, 0.0
        ip, jp = int(math.floor(u)), int(math.floor(v))
        if 0 <= ip < size and 0 <= jp < size:
            d = depth[face, jp, ip]
            if d > 0.0:
                kp = _key(d, perspective)
                gx = _slope(depth, face, jp, ip, 0, 1, kp, perspective)
                gy = _slope(depth, face, jp, ip, 1, 0, kp, perspective)
                if abs(key - kp) <= gx * (abs(ip + 0.5 - u) + b) + gy * (abs(jp + 0.5 - v) + b) + bias:
                    px_slope, py_slope = gx, gy
        lit = 0.0
        total = 0.0
        for jj in range(width):
            j = j0 + jj
            wy = _tap_weight(j + 0.5, v, n) if pcf else 1.0
            for ii in range(width):
                i = i0 + ii
                wx = _tap_weight(i + 0.5, u, n) if pcf else 1.0
                weight = wx * wy
                total += weight
                # outside the face, or no caster at the texel: lit
                texel_lit = True
                if 0 <= i < size and 0 <= j < size and weight > 0.0:
                    d = depth[face, j, i]
                    if d > 0.0:
                        k0 = _key(d, perspective)
                        gx = max(_slope(depth, face, j, i, 0, 1, k0, perspective), px_slope)
                        gy = max(_slope(depth, face, j, i, 1, 0, k0, perspective), py_slope)
                        # the surface's plane at the texel carried to p, `bias` texels deeper
                        allowed = k0 + gx * (abs(i + 0.5 - u) + b) + gy * (abs(j + 0.5 - v) + b) + bias
                        texel_lit = key <= allowed
                if texel_lit:
                    lit += weight
        visible = lit / total if total > 0.0 else 1.0
    return visible


@nb.njit(cache=True, error_model="numpy")
def _visibility_batch(depth, camera, light_first, light_kind, params, s, points, out):
    for k in range(points.shape[0]):
        out[k] = map_visibility(
            depth, camera, light_first, light_kind, params, s, points[k, 0], points[k, 1], points[k, 2]
        )


def visibility_at(maps: ShadowMaps, s: int, points: np.ndarray) -> np.ndarray:
    """:func:`map_visibility` at many points: (N, 3) world -> (N,) float64 in [0, 1]."""
    points = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    out = np.empty(len(points), np.float64)
    if not 0 <= s < maps.light_count:
        raise ValueError(f"shadow light: expected 0..{maps.light_count - 1}, got {s}")
    _visibility_batch(maps.depth, maps.camera, maps.light_first, maps.light_kind, maps.params, s, points, out)
    return out
