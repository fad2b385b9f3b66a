"""The illumination model of the thesis (eq. 4.2, fig. 5.15), as written in CONVENTIONS.md.

    I = Ia*ka + sum_i  Ii * att_i * spot_i * ( kd * max(N.L_i, 0) + ks * spec_i^n )

evaluated per colour channel, with the specular term only where ``N.L_i > 0``. Lights are
packed once per render into a :class:`LightTable` of flat arrays that the kernels read; the
table also lists, per object, the lights that can reach it at all (a spot whose cone or flaps
miss an object's bounding sphere is never evaluated for it).

References
----------
Phong, B. T. (1975). Illumination for computer generated pictures. CACM 18(6).
Blinn, J. F. (1977). Models of light reflection for computer synthesized pictures. SIGGRAPH.
Warn, D. R. (1983). Lighting controls for synthetic images. SIGGRAPH.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from .prepare import PreparedScene
from .scene import Scene

POINT, DIRECTIONAL, SPOT = 1, 2, 3
NO_CUTOFF = -2.0  # cos of the Warn cone when there is none


class LightTable(NamedTuple):
    """Lights and materials packed for the kernels (all float64 unless said).

    Attributes
    ----------
    kind : (L,) int32
        POINT, DIRECTIONAL or SPOT (ambient lights are summed into ``ambient``).
    position, direction, intensity, attenuation : (L, 3)
        World space; ``direction`` is the travel direction (directional) or spot axis, unit.
    exponent : (L,)
        Phong spot exponent ``c``.
    cos_cutoff : (L,)
        Cosine of the Warn cone half-angle, or ``NO_CUTOFF``.
    flaps : (L, 3, 2)
        World-space ranges; ``-inf, inf`` where unbounded.
    ambient : (3,)
        Sum of the ambient lights' intensities, ``Ia``.
    object_light_start : (O + 1,) int64, object_light : (K,) int64
        The lights that can reach object ``o``:
        ``object_light[object_light_start[o]:object_light_start[o + 1]]``.
    ka, kd, ks : (O, 3)
        Material of every object.
    n : (O,)
        Highlight exponent of every object.
    specular_phong : bool
        True for the mirror-vector ("phong") specular, False for the half-way ("blinn") one.
    """

    kind: np.ndarray
    position: np.ndarray
    direction: np.ndarray
    intensity: np.ndarray
    attenuation: np.ndarray
    exponent: np.ndarray
    cos_cutoff: np.ndarray
    flaps: np.ndarray
    ambient: np.ndarray
    object_light_start: np.ndarray
    object_light: np.ndarray
    ka: np.ndarray
    kd: np.ndarray
    ks: np.ndarray
    n: np.ndarray
    specular_phong: bool


def build_light_table(scene: Scene, prepared: PreparedScene, *, specular: str) -> LightTable:
    """Pack the scene's lights and materials, and decide which light reaches which object."""
    direct = [light for light in scene.lights if light.kind != "ambient"]
    codes = {"point": POINT, "directional": DIRECTIONAL, "spot": SPOT}
    count = len(direct)
    kind = np.array([codes[light.kind] for light in direct], dtype=np.int32)
    position = np.array([light.position for light in direct], dtype=np.float64).reshape(count, 3)
    direction = np.array([light.direction for light in direct], dtype=np.float64).reshape(count, 3)
    intensity = np.array([light.intensity for light in direct], dtype=np.float64).reshape(count, 3)
    attenuation = np.array([light.attenuation for light in direct], dtype=np.float64).reshape(
        count, 3
    )
    exponent = np.array([light.exponent for light in direct], dtype=np.float64)
    cos_cutoff = np.array(
        [
            math.cos(math.radians(light.cutoff_deg)) if light.cutoff_deg is not None else NO_CUTOFF
            for light in direct
        ],
        dtype=np.float64,
    )
    flaps = np.array([light.flaps for light in direct], dtype=np.float64).reshape(count, 3, 2)
    ambient = np.zeros(3)
    for light in scene.lights:
        if light.kind == "ambient":
            ambient += light.intensity

    # which lights can reach which object: bounding box and sphere against cone and flaps
    starts, reach = [0], []
    for o in range(len(scene.objects)):
        lo, hi = prepared.object_lo_world[o], prepared.object_hi_world[o]
        centre = 0.5 * (lo + hi)
        radius = 0.5 * float(np.linalg.norm(hi - lo))
        for index, light in enumerate(direct):
            if not np.any(light.intensity > 0):
                continue
            if light.kind == "spot" and not _sphere_meets_spot(light, cos_cutoff[index], centre, radius):
                continue
            if np.any(hi < light.flaps[:, 0]) or np.any(lo > light.flaps[:, 1]):
                continue
            reach.append(index)
        starts.append(len(reach))
    materials = [obj.material for obj in scene.objects]
    return LightTable(
        kind=kind,
        position=position,
        direction=direction,
        intensity=intensity,
        attenuation=attenuation,
        exponent=exponent,
        cos_cutoff=cos_cutoff,
        flaps=flaps,
        ambient=ambient,
        object_light_start=np.array(starts, dtype=np.int64),
        object_light=np.array(reach, dtype=np.int64),
        ka=np.array([m.ka for m in materials], dtype=np.float64).reshape(-1, 3),
        kd=np.array([m.kd for m in materials], dtype=np.float64).reshape(-1, 3),
        ks=np.array([m.ks for m in materials], dtype=np.float64).reshape(-1, 3),
        n=np.array([m.n for m in materials], dtype=np.float64),
        specular_phong=specular == "phong",
    )


def _sphere_meets_spot(light, cos_cutoff: float, centre: np.ndarray, radius: float) -> bool:
    """Conservative test: can any point of the sphere lie inside the spot's cone?"""
    if cos_cutoff == NO_CUTOFF:
        return True
    to_centre = centre - light.position
    distance = float(np.linalg.norm(to_centre))
    if distance <= radius:
        return True
    half_angle = math.acos(max(-1.0, min(1.0, cos_cutoff)))
    spread = math.asin(min(1.0, radius / distance))  # angular radius of the sphere
    angle = math.acos(max(-1.0, min(1.0, float(to_centre @ light.direction) / distance)))
    return angle - spread <= half_angle


@nb.njit(cache=True, error_model="numpy", inline="always")
def power(base, exponent):
    """``base ** exponent`` for ``base >= 0``; by repeated squaring when the exponent is a whole
    number up to 1024 (the usual highlight exponents: a third of the cost of ``pow``, and within
    a few ulps of it), else by ``pow``."""
    whole = int(exponent)
    if whole != exponent or whole > 1024:
        return base**exponent
    out = 1.0
    while whole > 0:
        if whole & 1:
            out *= base
        base *= base
        whole >>= 1
    return out


@nb.njit(cache=True, error_model="numpy", inline="always")
def illuminate(
    px, py, pz, nx, ny, nz, vx, vy, vz, obj, kind_of, position, direction, intensity,
    attenuation, exponent, cos_cutoff, flaps, ambient, object_light_start, object_light,
    ka, kd, ks, shininess_of, specular_phong,
):  # fmt: skip
    """Linear RGB leaving a surface point toward the viewer.

    Parameters
    ----------
    px, py, pz : float
        The point, world space.
    nx, ny, nz : float
        Unit shading normal, world space, facing the viewer's side.
    vx, vy, vz : float
        Unit direction from the point to the viewer, world space.
    obj : int
        Object index (material and reachable lights).
    kind_of ... specular_phong
        The fields of a :class:`LightTable`, in its order (``*table``). Kernels unpack the
        table once, outside their loops, and pass the arrays: taking an array out of a tuple
        costs reference counting, which in a per-pixel call was 5x the model itself.

    Returns
    -------
    (r, g, b) : floats, linear RGB
    """
    # (no `continue` in this loop: each early exit made Numba keep reference counting of
    # every array argument inside the loop, 13x slower per call)
    r = ambient[0] * ka[obj, 0]
    g = ambient[1] * ka[obj, 1]
    b = ambient[2] * ka[obj, 2]
    shininess = shininess_of[obj]
    for k in range(object_light_start[obj], object_light_start[obj + 1]):
        i = object_light[k]
        kind = kind_of[i]
        weight = 1.0
        lx, ly, lz = -direction[i, 0], -direction[i, 1], -direction[i, 2]
        if kind != DIRECTIONAL:
            dx = position[i, 0] - px
            dy = position[i, 1] - py
            dz = position[i, 2] - pz
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d > 0.0:
                inv = 1.0 / d
                lx, ly, lz = dx * inv, dy * inv, dz * inv
                weight = 1.0 / (attenuation[i, 0] + attenuation[i, 1] * d + attenuation[i, 2] * d * d)
            else:
                weight = 0.0  # a light exactly at the point: no direction, contributes nothing
            if kind == SPOT:
                # gamma: angle between the spot axis and the direction light -> point
                cos_gamma = -(lx * direction[i, 0] + ly * direction[i, 1] + lz * direction[i, 2])
                if cos_gamma < cos_cutoff[i]:
                    weight = 0.0  # outside Warn's cone
                elif exponent[i] > 0.0:
                    weight *= power(max(cos_gamma, 0.0), exponent[i])
                if not (
                    flaps[i, 0, 0] <= px <= flaps[i, 0, 1]
                    and flaps[i, 1, 0] <= py <= flaps[i, 1, 1]
                    and flaps[i, 2, 0] <= pz <= flaps[i, 2, 1]
                ):
                    weight = 0.0  # outside Warn's flaps
        n_dot_l = nx * lx + ny * ly + nz * lz
        if n_dot_l > 0.0 and weight > 0.0:
            if specular_phong:
                # R: the mirror of L about N
                rx = 2.0 * n_dot_l * nx - lx
                ry = 2.0 * n_dot_l * ny - ly
                rz = 2.0 * n_dot_l * nz - lz
                s = rx * vx + ry * vy + rz * vz
            else:
                hx, hy, hz = lx + vx, ly + vy, lz + vz
                h = math.sqrt(hx * hx + hy * hy + hz * hz)
                s = (nx * hx + ny * hy + nz * hz) / h if h > 0.0 else 0.0
            highlight = power(max(s, 0.0), shininess)
            w0 = weight * intensity[i, 0]
            w1 = weight * intensity[i, 1]
            w2 = weight * intensity[i, 2]
            r += w0 * (kd[obj, 0] * n_dot_l + ks[obj, 0] * highlight)
            g += w1 * (kd[obj, 1] * n_dot_l + ks[obj, 1] * highlight)
            b += w2 * (kd[obj, 2] * n_dot_l + ks[obj, 2] * highlight)
    return r, g, b
