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

from . import kernel_cache  # noqa: F401  (first: the kernels' cache stamp, scanline/kernel_cache.py)
from .prepare import PreparedScene
from .scene.model import NO_CUTOFF, Scene

POINT, DIRECTIONAL, SPOT = 1, 2, 3

# One row per direct light (LightTable.rows), float64, at these column offsets.
L_KIND = 0  # POINT, DIRECTIONAL or SPOT
L_POSITION = 1  # world space, 3 numbers
L_DIRECTION = 4  # travel direction (directional) or spot axis, unit, world space, 3 numbers
L_INTENSITY = 7  # linear RGB, 3 numbers
L_ATTENUATION = 10  # c0, c1, c2 of 1 / (c0 + c1 d + c2 d^2)
L_EXPONENT = 13  # Phong spot exponent c
L_COS_CUTOFF = 14  # Light.cos_cutoff: cos of the Warn cone half-angle, or NO_CUTOFF
L_FLAPS = 15  # Warn flaps, world space: x_lo, x_hi, y_lo, y_hi, z_lo, z_hi (-inf, inf: unbounded)
LIGHT_COLUMNS = 21

# One row per object (LightTable.materials), float64, at these column offsets.
M_KA, M_KD, M_KS = 0, 3, 6  # RGB, 3 numbers each
M_N = 9  # highlight exponent
M_KT_MIN, M_KT_MAX = 10, 13  # RGB: kt at the silhouette and facing the camera (both kt when linear)
M_KT_POWER = 16  # Kay-Greenberg's exponent p
M_TRANSPARENCY = 17  # OPAQUE, LINEAR or KAY_GREENBERG
MATERIAL_COLUMNS = 18
OPAQUE, LINEAR, KAY_GREENBERG = 0, 1, 2  # how a material passes light: not at all, kt, kt by slant


class LightTable(NamedTuple):
    """Lights and materials packed for the kernels: one row each, columns at ``L_*`` / ``M_*``.

    Attributes
    ----------
    rows : (L, LIGHT_COLUMNS) float64
        The direct lights (ambient lights are summed into ``ambient``).
    materials : (O, MATERIAL_COLUMNS) float64
        The material of every object.
    ambient : (3,) float64
        Sum of the ambient lights' intensities, ``Ia``.
    object_light_start : (O + 1,) int64, object_light : (K,) int64
        The lights that can reach object ``o``:
        ``object_light[object_light_start[o]:object_light_start[o + 1]]``.
    specular_phong : bool
        True for the mirror-vector ("phong") specular, False for the half-way ("blinn") one.
    object_run : (O,) bool
        Objects whose model :func:`illuminate_run` evaluates (the Phong scan's fast lane): every
        exponent whole up to 1024 (:func:`run_applies`).
    """

    rows: np.ndarray
    materials: np.ndarray
    ambient: np.ndarray
    object_light_start: np.ndarray
    object_light: np.ndarray
    specular_phong: bool
    object_run: np.ndarray


def build_light_table(scene: Scene, prepared: PreparedScene, *, specular: str, transparency: bool = True) -> LightTable:
    """Pack the scene's lights and materials, and decide which light reaches which object.

    ``transparency=False`` packs every material as opaque (``M_TRANSPARENCY`` = ``OPAQUE``).
    """
    direct = [light for light in scene.lights if light.kind != "ambient"]
    codes = {"point": POINT, "directional": DIRECTIONAL, "spot": SPOT}
    rows = np.zeros((len(direct), LIGHT_COLUMNS))
    for index, light in enumerate(direct):
        row = rows[index]
        row[L_KIND] = codes[light.kind]
        row[L_POSITION : L_POSITION + 3] = light.position
        row[L_DIRECTION : L_DIRECTION + 3] = light.direction
        row[L_INTENSITY : L_INTENSITY + 3] = light.intensity
        row[L_ATTENUATION : L_ATTENUATION + 3] = light.attenuation
        row[L_EXPONENT] = light.exponent
        row[L_COS_CUTOFF] = light.cos_cutoff
        row[L_FLAPS : L_FLAPS + 6] = np.asarray(light.flaps, dtype=np.float64).ravel()

    # which lights can reach which object: bounding box and sphere against cone and flaps
    starts, reach = [0], []
    for o in range(len(scene.objects)):
        lo, hi = prepared.object_lo_world[o], prepared.object_hi_world[o]
        centre = 0.5 * (lo + hi)
        radius = 0.5 * float(np.linalg.norm(hi - lo))
        for index, light in enumerate(direct):
            if not np.any(light.intensity > 0):
                continue
            if light.kind == "spot" and not _sphere_meets_spot(light, rows[index, L_COS_CUTOFF], centre, radius):
                continue
            if np.any(hi < light.flaps[:, 0]) or np.any(lo > light.flaps[:, 1]):
                continue
            reach.append(index)
        starts.append(len(reach))
    materials = np.zeros((len(scene.objects), MATERIAL_COLUMNS))
    for o, obj in enumerate(scene.objects):
        m = obj.material
        materials[o, M_KA : M_KA + 3], materials[o, M_KD : M_KD + 3] = m.ka, m.kd
        materials[o, M_KS : M_KS + 3], materials[o, M_N] = m.ks, m.n
        materials[o, M_KT_MIN : M_KT_MIN + 3], materials[o, M_KT_MAX : M_KT_MAX + 3] = m.kt_range
        materials[o, M_KT_POWER] = m.kt_power
        if transparency and m.transparent:
            materials[o, M_TRANSPARENCY] = KAY_GREENBERG if m.transparency == "kay-greenberg" else LINEAR
    object_light_start, object_light = np.array(starts, dtype=np.int64), np.array(reach, dtype=np.int64)
    object_run = np.array(
        [run_applies(o, rows, materials, object_light_start, object_light) for o in range(len(scene.objects))], bool
    )  # fmt: skip
    return LightTable(
        rows=rows,
        materials=materials,
        ambient=scene.ambient,
        object_light_start=object_light_start,
        object_light=object_light,
        specular_phong=specular == "phong",
        object_run=object_run,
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
    px, py, pz, nx, ny, nz, vx, vy, vz, obj, light_rows, materials, ambient, object_lights, light_index, specular_phong,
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
    light_rows, materials, ambient, object_lights, light_index, specular_phong
        The fields of a :class:`LightTable` (``object_lights`` is its ``object_light_start``,
        ``light_index`` its ``object_light``). Kernels take them out of the table once, outside
        their loops, and pass the arrays: taking an array out of a tuple inside a per-pixel
        loop costs reference counting, which was 5x the model itself (docs/design.md).

    Returns
    -------
    (r, g, b) : floats, linear RGB
    """
    # (no `continue` in this loop: each early exit made Numba keep reference counting of
    # every array argument inside the loop, 13x slower per call)
    r = ambient[0] * materials[obj, M_KA]
    g = ambient[1] * materials[obj, M_KA + 1]
    b = ambient[2] * materials[obj, M_KA + 2]
    shininess = materials[obj, M_N]
    for k in range(object_lights[obj], object_lights[obj + 1]):
        i = light_index[k]
        kind = light_rows[i, L_KIND]
        weight = 1.0
        ax, ay, az = light_rows[i, L_DIRECTION], light_rows[i, L_DIRECTION + 1], light_rows[i, L_DIRECTION + 2]
        lx, ly, lz = -ax, -ay, -az
        if kind != DIRECTIONAL:
            dx = light_rows[i, L_POSITION] - px
            dy = light_rows[i, L_POSITION + 1] - py
            dz = light_rows[i, L_POSITION + 2] - pz
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d > 0.0:
                inv = 1.0 / d
                lx, ly, lz = dx * inv, dy * inv, dz * inv
                att = L_ATTENUATION
                c0, c1, c2 = light_rows[i, att], light_rows[i, att + 1], light_rows[i, att + 2]
                weight = 1.0 / (c0 + c1 * d + c2 * d * d)
            else:
                weight = 0.0  # a light exactly at the point: no direction, contributes nothing
            if kind == SPOT:
                # gamma: angle between the spot axis and the direction light -> point
                cos_gamma = -(lx * ax + ly * ay + lz * az)
                exponent = light_rows[i, L_EXPONENT]
                if cos_gamma < light_rows[i, L_COS_CUTOFF]:
                    weight = 0.0  # outside Warn's cone
                elif exponent > 0.0:
                    weight *= power(max(cos_gamma, 0.0), exponent)
                if not (
                    light_rows[i, L_FLAPS] <= px <= light_rows[i, L_FLAPS + 1]
                    and light_rows[i, L_FLAPS + 2] <= py <= light_rows[i, L_FLAPS + 3]
                    and light_rows[i, L_FLAPS + 4] <= pz <= light_rows[i, L_FLAPS + 5]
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
            w0 = weight * light_rows[i, L_INTENSITY]
            w1 = weight * light_rows[i, L_INTENSITY + 1]
            w2 = weight * light_rows[i, L_INTENSITY + 2]
            r += w0 * (materials[obj, M_KD] * n_dot_l + materials[obj, M_KS] * highlight)
            g += w1 * (materials[obj, M_KD + 1] * n_dot_l + materials[obj, M_KS + 1] * highlight)
            b += w2 * (materials[obj, M_KD + 2] * n_dot_l + materials[obj, M_KS + 2] * highlight)
    return r, g, b


@nb.njit(cache=True, error_model="numpy", inline="always")
def light_term(i, px, py, pz, nx, ny, nz, vx, vy, vz, obj, light_rows, materials, specular_phong):
    """What direct light ``i`` (a row of the light table) adds at a surface point: linear RGB.

    The arguments are :func:`illuminate`'s (``i`` a light-table row); shadows remove or filter
    this term light by light. The same arithmetic as one turn of :func:`illuminate`'s loop,
    written out twice on purpose: with :func:`illuminate` calling this (inlined) instead, Numba
    kept reference counting of the light table's arrays per pixel and the Phong scan of the
    timing sphere ran 2x slower (6.6-7.8 ms against 3.1-3.3 ms, 400 x 400, one thread).
    """
    r = g = b = 0.0
    shininess = materials[obj, M_N]
    kind = light_rows[i, L_KIND]
    weight = 1.0
    ax, ay, az = light_rows[i, L_DIRECTION], light_rows[i, L_DIRECTION + 1], light_rows[i, L_DIRECTION + 2]
    lx, ly, lz = -ax, -ay, -az
    if kind != DIRECTIONAL:
        dx = light_rows[i, L_POSITION] - px
        dy = light_rows[i, L_POSITION + 1] - py
        dz = light_rows[i, L_POSITION + 2] - pz
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        if d > 0.0:
            inv = 1.0 / d
            lx, ly, lz = dx * inv, dy * inv, dz * inv
            att = L_ATTENUATION
            c0, c1, c2 = light_rows[i, att], light_rows[i, att + 1], light_rows[i, att + 2]
            weight = 1.0 / (c0 + c1 * d + c2 * d * d)
        else:
            weight = 0.0  # a light exactly at the point: no direction, contributes nothing
        if kind == SPOT:
            # gamma: angle between the spot axis and the direction light -> point
            cos_gamma = -(lx * ax + ly * ay + lz * az)
            exponent = light_rows[i, L_EXPONENT]
            if cos_gamma < light_rows[i, L_COS_CUTOFF]:
                weight = 0.0  # outside Warn's cone
            elif exponent > 0.0:
                weight *= power(max(cos_gamma, 0.0), exponent)
            if not (
                light_rows[i, L_FLAPS] <= px <= light_rows[i, L_FLAPS + 1]
                and light_rows[i, L_FLAPS + 2] <= py <= light_rows[i, L_FLAPS + 3]
                and light_rows[i, L_FLAPS + 4] <= pz <= light_rows[i, L_FLAPS + 5]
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
        w0 = weight * light_rows[i, L_INTENSITY]
        w1 = weight * light_rows[i, L_INTENSITY + 1]
        w2 = weight * light_rows[i, L_INTENSITY + 2]
        r = w0 * (materials[obj, M_KD] * n_dot_l + materials[obj, M_KS] * highlight)
        g = w1 * (materials[obj, M_KD + 1] * n_dot_l + materials[obj, M_KS + 1] * highlight)
        b = w2 * (materials[obj, M_KD + 2] * n_dot_l + materials[obj, M_KS + 2] * highlight)
    return r, g, b


# --- the model over a run of pixels ------------------------------------------------------------
#
# The Phong scan's pixels, a run of one span at a time, go through :func:`illuminate_run`:
# the same arithmetic as :func:`illuminate`, bit for bit, laid out so that LLVM vectorises it.
# The run's normals, points and viewer directions sit in rows of one flat scratch array
# (structure of arrays; rows ``RUN_*``, each ``RUN_CHUNK`` long, at constant offsets of one
# base pointer: the loop's dependences are then provably distant, where separate arrays would
# need more run-time alias checks than LLVM makes); the light loop is outside the pixel loop,
# each light kind its own branch-free pixel loop (what the scalar code branches on becomes a
# select), and whole exponents are raised by a fixed number of squarings (:func:`power_bits`).
# Evidence: ``python -m benchmarks.kernel_rules --asm`` counts the packed (``xmm``/``ymm``/``zmm``)
# double-precision instructions of the run kernel compiled afresh (docs/design.md, "The Phong
# pixels by runs").

RUN_CHUNK = 64  # pixels per chunk at most (a longer span is shaded in several)
RUN_NX, RUN_NY, RUN_NZ = 0, RUN_CHUNK, 2 * RUN_CHUNK  # unit shading normal, world space
RUN_PX, RUN_PY, RUN_PZ = 3 * RUN_CHUNK, 4 * RUN_CHUNK, 5 * RUN_CHUNK  # surface point, world space
RUN_VX, RUN_VY, RUN_VZ = 6 * RUN_CHUNK, 7 * RUN_CHUNK, 8 * RUN_CHUNK  # unit direction to the viewer
RUN_R, RUN_G, RUN_B = 9 * RUN_CHUNK, 10 * RUN_CHUNK, 11 * RUN_CHUNK  # the colour, linear RGB
RUN_DEPTH = 12 * RUN_CHUNK  # camera-space depth (the depth AOV)
RUN_SCRATCH = 13 * RUN_CHUNK  # the scratch array's length
WHOLE_BITS = 11  # power_bits raises to whole exponents below 2 ** 11 (power's: up to 1024)


@nb.njit(cache=True, error_model="numpy", inline="always")
def whole_exponent(exponent):
    """``exponent`` as a whole number when :func:`power` raises it by repeated squaring, else -1."""
    whole = int(exponent)
    return whole if whole == exponent and 0 <= whole <= 1024 else -1


@nb.njit(cache=True, error_model="numpy", inline="always")
def power_bits(base, whole):
    """:func:`power`'s repeated squaring for a whole exponent below ``2 ** WHOLE_BITS``, as a fixed
    number of steps (no data-dependent loop: a pixel loop calling it still vectorises). The
    products are :func:`power`'s, in its order: bit for bit the same value."""
    out = 1.0
    for bit in range(WHOLE_BITS):
        if (whole >> bit) & 1:
            out *= base
        base *= base
    return out


@nb.njit(cache=True, error_model="numpy")
def run_applies(obj, light_rows, materials, object_lights, light_index):
    """Whether :func:`illuminate_run` shades object ``obj``: every exponent of its model (its
    highlight exponent, a reaching spot's exponent) whole up to 1024, as :func:`power` raises
    by squaring (elsewhere ``power`` uses ``pow``, and the pixels are shaded one by one)."""
    ok = whole_exponent(materials[obj, M_N]) >= 0
    for k in range(object_lights[obj], object_lights[obj + 1]):
        i = light_index[k]
        if light_rows[i, L_KIND] == SPOT and light_rows[i, L_EXPONENT] > 0.0:
            ok = ok and whole_exponent(light_rows[i, L_EXPONENT]) >= 0
    return ok


@nb.njit(cache=True, error_model="numpy")
def illuminate_run(run, n, obj, light_rows, materials, ambient, object_lights, light_index, specular_phong):
    """:func:`illuminate` at the ``n`` points of a run (``n <= RUN_CHUNK``), from the scratch
    ``run``'s rows ``RUN_N*``, ``RUN_P*``, ``RUN_V*``, into its ``RUN_R``, ``RUN_G``, ``RUN_B``;
    for an object :func:`run_applies` to.

    (The helpers of the pixel loops take and return scalars only: an array handed to an
    inlined helper gets reference counting in the loop, and the loop no longer vectorises.)
    """
    shininess = whole_exponent(materials[obj, M_N])
    r0 = ambient[0] * materials[obj, M_KA]
    g0 = ambient[1] * materials[obj, M_KA + 1]
    b0 = ambient[2] * materials[obj, M_KA + 2]
    for p in range(n):
        run[RUN_R + p], run[RUN_G + p], run[RUN_B + p] = r0, g0, b0
    kd0, kd1, kd2 = materials[obj, M_KD], materials[obj, M_KD + 1], materials[obj, M_KD + 2]
    ks0, ks1, ks2 = materials[obj, M_KS], materials[obj, M_KS + 1], materials[obj, M_KS + 2]
    for k in range(object_lights[obj], object_lights[obj + 1]):
        i = light_index[k]
        kind = light_rows[i, L_KIND]
        ax, ay, az = light_rows[i, L_DIRECTION], light_rows[i, L_DIRECTION + 1], light_rows[i, L_DIRECTION + 2]
        qx, qy, qz = light_rows[i, L_POSITION], light_rows[i, L_POSITION + 1], light_rows[i, L_POSITION + 2]
        c0, c1, c2 = light_rows[i, L_ATTENUATION], light_rows[i, L_ATTENUATION + 1], light_rows[i, L_ATTENUATION + 2]
        i0, i1, i2 = light_rows[i, L_INTENSITY], light_rows[i, L_INTENSITY + 1], light_rows[i, L_INTENSITY + 2]
        cutoff, spot_whole = light_rows[i, L_COS_CUTOFF], whole_exponent(light_rows[i, L_EXPONENT])
        spot_power = light_rows[i, L_EXPONENT] > 0.0
        f = L_FLAPS
        x_lo, x_hi, y_lo, y_hi = light_rows[i, f], light_rows[i, f + 1], light_rows[i, f + 2], light_rows[i, f + 3]
        z_lo, z_hi = light_rows[i, f + 4], light_rows[i, f + 5]
        # one branch-free pixel loop per light kind (and specular form)
        if kind == DIRECTIONAL:
            lx, ly, lz = -ax, -ay, -az
            for p in range(n):
                dr, dg, db = _light_adds(
                    run[RUN_NX + p], run[RUN_NY + p], run[RUN_NZ + p], run[RUN_VX + p], run[RUN_VY + p],
                    run[RUN_VZ + p], lx, ly, lz, 1.0, i0, i1, i2, kd0, kd1, kd2, ks0, ks1, ks2, shininess,
                    specular_phong,
                )  # fmt: skip
                run[RUN_R + p] += dr
                run[RUN_G + p] += dg
                run[RUN_B + p] += db
        else:
            spot = kind == SPOT
            for p in range(n):
                px, py, pz = run[RUN_PX + p], run[RUN_PY + p], run[RUN_PZ + p]
                dx, dy, dz = qx - px, qy - py, qz - pz
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                inv = 1.0 / d
                apart = d > 0.0  # a light exactly at the point: no direction, contributes nothing
                lx = dx * inv if apart else -ax
                ly = dy * inv if apart else -ay
                lz = dz * inv if apart else -az
                weight = 1.0 / (c0 + c1 * d + c2 * d * d) if apart else 0.0
                if spot:
                    # Warn's cone, exponent and flaps, illuminate's branches as selects
                    cos_gamma = -(lx * ax + ly * ay + lz * az)
                    lit = weight * power_bits(max(cos_gamma, 0.0), spot_whole) if spot_power else weight
                    inside = (x_lo <= px) & (px <= x_hi) & (y_lo <= py) & (py <= y_hi) & (z_lo <= pz) & (pz <= z_hi)
                    weight = lit if (not (cos_gamma < cutoff)) & inside else 0.0
                dr, dg, db = _light_adds(
                    run[RUN_NX + p], run[RUN_NY + p], run[RUN_NZ + p], run[RUN_VX + p], run[RUN_VY + p],
                    run[RUN_VZ + p], lx, ly, lz, weight, i0, i1, i2, kd0, kd1, kd2, ks0, ks1, ks2, shininess,
                    specular_phong,
                )  # fmt: skip
                run[RUN_R + p] += dr
                run[RUN_G + p] += dg
                run[RUN_B + p] += db


@nb.njit(cache=True, error_model="numpy", inline="always")
def _light_adds(nx, ny, nz, vx, vy, vz, lx, ly, lz, weight, i0, i1, i2, kd0, kd1, kd2, ks0, ks1, ks2, shininess,
                specular_phong):  # fmt: skip
    """One light's diffuse and specular terms at a point of a run (0 where :func:`illuminate`
    adds nothing): linear RGB."""
    n_dot_l = nx * lx + ny * ly + nz * lz
    if specular_phong:
        s = (2.0 * n_dot_l * nx - lx) * vx + (2.0 * n_dot_l * ny - ly) * vy + (2.0 * n_dot_l * nz - lz) * vz
    else:
        hx, hy, hz = lx + vx, ly + vy, lz + vz
        h = math.sqrt(hx * hx + hy * hy + hz * hz)
        s = (nx * hx + ny * hy + nz * hz) / h if h > 0.0 else 0.0
    highlight = power_bits(max(s, 0.0), shininess)
    lit = (n_dot_l > 0.0) & (weight > 0.0)
    w0, w1, w2 = weight * i0, weight * i1, weight * i2
    r = w0 * (kd0 * n_dot_l + ks0 * highlight) if lit else 0.0
    g = w1 * (kd1 * n_dot_l + ks1 * highlight) if lit else 0.0
    b = w2 * (kd2 * n_dot_l + ks2 * highlight) if lit else 0.0
    return r, g, b
