"""Shadow maps (:mod:`scanline.shadow_map`): analytic shadows, cube-map seams, bias, PCF.

Each scene's shadow is known in closed form (a square's projection onto a floor) or by
brute-force ray casting against the scene's triangles (:func:`exact_visibility`, the oracle of
CONVENTIONS.md "Shadows"). The maps are small (128-512 texels) so the file runs in seconds once
the kernels are compiled.

``python tests/test_shadow_map.py --measure`` runs the sweep behind the defaults of
:class:`~scanline.shadow_map.ShadowMapSettings` (the table is in :mod:`scanline.shadow_map`'s docstring).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

import numpy as np
import pytest

from scanline import primitives
from scanline.prepare import prepare_scene
from scanline.scene.model import Camera, Light, Material, Scene, SceneObject, world_from_model
from scanline.shadow_map import (
    C_TEXEL,
    MAP_CUBE,
    MAP_FRUSTUM,
    MAP_PARALLEL,
    ShadowMaps,
    ShadowMapSettings,
    build_shadow_maps,
    map_visibility,
    visibility_at,
)

OPAQUE = Material(ka=np.zeros(3), kd=np.full(3, 0.8), ks=np.zeros(3), n=10.0, kt=np.zeros(3))
GLASS = Material(ka=np.zeros(3), kd=np.full(3, 0.2), ks=np.zeros(3), n=10.0, kt=np.full(3, 0.5))
VIEWER = Camera(
    eye=np.array([0.0, 6.0, 6.0]), look_at=np.zeros(3), up=np.array([0.0, 1.0, 0.0]), projection="perspective",
    fov_deg=40.0, view_height=1.0, width_px=64, height_px=64, near=0.1, background_linear=np.zeros(3),
)  # fmt: skip


def thing(name, mesh, *, scale=1.0, rotate=(0.0, 0.0, 0.0), at=(0.0, 0.0, 0.0), closed=False, material=OPAQUE):
    return SceneObject(
        name=name, mesh=mesh, world_from_model=world_from_model(scale, list(rotate), list(at)), material=material,
        shading="flat", crease_angle_deg=30.0, closed=closed,
    )  # fmt: skip


def floor(size=20.0, y=0.0):
    return thing("floor", primitives.plane(), scale=size, at=(0.0, y, 0.0))


def square(side=1.0, y=1.0):
    """An open square of ``side`` in the plane ``y``, facing +y, centred on the y axis."""
    return thing("square", primitives.plane(), scale=side, at=(0.0, y, 0.0))


def point_light(position):
    return Light(kind="point", intensity=np.ones(3), position=np.asarray(position, np.float64))


def directional(direction):
    d = np.asarray(direction, np.float64)
    return Light(kind="directional", intensity=np.ones(3), direction=d / np.linalg.norm(d))


def spot(position, direction, cutoff_deg):
    d = np.asarray(direction, np.float64)
    return Light(
        kind="spot", intensity=np.ones(3), position=np.asarray(position, np.float64),
        direction=d / np.linalg.norm(d), cutoff_deg=cutoff_deg,
    )  # fmt: skip


def maps_for(objects, light, *, casters=None, **settings):
    scene = Scene(camera=VIEWER, objects=tuple(objects), lights=(light,))
    casters = [True] * len(objects) if casters is None else casters
    return build_shadow_maps(scene, [light], ShadowMapSettings(**settings), casters=casters)


def floor_grid(half, n, y=0.0):
    """(n * n, 3) points of the plane ``y`` on an n x n grid over ``[-half, half]^2``."""
    t = np.linspace(-half, half, n)
    x, z = np.meshgrid(t, t, indexing="ij")
    return np.stack([x.ravel(), np.full(x.size, y), z.ravel()], axis=1)


# --- the oracle: brute-force ray casting against the scene's triangles ---------------------------


def scene_triangles(scene: Scene, casters):
    """(T, 3, 3) world triangles (faces fanned) of the casters and (T,) their face in prepared order."""
    prepared = prepare_scene(scene, shading="flat")
    tris, owner = [], []
    for f in range(prepared.face_count):
        if casters[prepared.face_object[f]]:
            corners = prepared.p_world[prepared.corner_vertex[prepared.face_start[f] : prepared.face_start[f + 1]]]
            for k in range(1, len(corners) - 1):
                tris.append([corners[0], corners[k], corners[k + 1]])
                owner.append(f)
    return np.array(tris, np.float64).reshape(-1, 3, 3), np.array(owner, np.int64)


def exact_visibility(points, own_face, light, tris, owner, chunk=256):
    """1.0 where the open segment from each point to the light meets no triangle, else 0.0.

    ``own_face`` (N,) is each point's face (-1: none); a point's own face never shadows it.
    Moller-Trumbore, vectorised over triangles, chunked over points.
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    out = np.ones(len(points))
    if len(tris) == 0:
        return out
    v0, e1, e2 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    for a in range(0, len(points), chunk):
        p = points[a : a + chunk, None, :]
        if light.kind == "directional":
            d = np.broadcast_to(-light.direction, p.shape)
            t_max = np.inf
        else:
            d = light.position - p
            t_max = 1.0
        h = np.cross(d, e2[None])
        det = np.einsum("ptk,tk->pt", h, e1)
        inv = np.where(np.abs(det) > 1e-300, 1.0 / np.where(det == 0, 1.0, det), 0.0)
        s = p - v0[None]
        u = np.einsum("ptk,ptk->pt", s, h) * inv
        q = np.cross(s, e1[None])
        v = np.einsum("ptk,ptk->pt", np.broadcast_to(d, q.shape), q) * inv
        t = np.einsum("ptk,tk->pt", q, e2) * inv
        hit = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (t < t_max * (1 - 1e-9))
        hit &= owner[None, :] != np.asarray(own_face[a : a + chunk])[:, None]
        out[a : a + chunk] = np.where(hit.any(axis=1), 0.0, 1.0)
    return out


# --- analytic shadows --------------------------------------------------------------------------


def test_directional_square_over_a_plane():
    """Straight down: the shadow is the square itself, off by at most 1.5 texels at its border."""
    objects = [floor(size=4.0), square(side=1.0, y=1.0)]
    maps = maps_for(objects, directional([0.0, -1.0, 0.0]), casters=[False, True], resolution=256, filter="none")
    assert maps.light_kind.tolist() == [MAP_PARALLEL] and maps.depth.shape == (1, 256, 256)
    texel = maps.camera[0, C_TEXEL]
    points = floor_grid(1.5, 121)
    got = visibility_at(maps, 0, points)
    inside = np.maximum(np.abs(points[:, 0]), np.abs(points[:, 2]))  # Chebyshev distance: the square
    clear = np.abs(inside - 0.5) > 1.5 * texel
    expected = np.where(inside < 0.5, 0.0, 1.0)
    assert clear.sum() > 0.9 * len(points)
    np.testing.assert_array_equal(got[clear], expected[clear])


def test_directional_slanted_shadow_is_displaced():
    """At 45 degrees along +x the shadow of a square at height h is shifted by h."""
    h = 1.0
    objects = [floor(size=6.0), square(side=1.0, y=h)]
    maps = maps_for(objects, directional([1.0, -1.0, 0.0]), casters=[False, True], resolution=256, filter="none")
    texel = maps.camera[0, C_TEXEL] * math.sqrt(2.0)  # a texel's footprint on the floor along x
    points = floor_grid(2.0, 101)
    got = visibility_at(maps, 0, points)
    dx, dz = np.abs(points[:, 0] - h), np.abs(points[:, 2])
    expected = np.where(np.maximum(dx, dz) < 0.5, 0.0, 1.0)
    clear = (np.abs(dx - 0.5) > 1.5 * texel) & (np.abs(dz - 0.5) > 1.5 * texel) | (
        np.maximum(dx, dz) > 0.5 + 1.5 * texel
    )
    np.testing.assert_array_equal(got[clear], expected[clear])


@pytest.mark.parametrize("height", [2.0, 4.0])
def test_point_light_shadow_scales_with_distance_ratio(height):
    """A square at y = 1 under a point light at y = H throws a square of side H / (H - 1)."""
    objects = [floor(size=20.0), square(side=1.0, y=1.0)]
    maps = maps_for(objects, point_light([0.0, height, 0.0]), casters=[False, True], resolution=256, filter="none")
    assert maps.light_kind.tolist() == [MAP_CUBE] and len(maps.depth) == 6
    half = 0.5 * height / (height - 1.0)
    points = floor_grid(2.0 * half, 101)
    got = visibility_at(maps, 0, points)
    # a texel of the -y face at the floor's depth H (the face's border widens it slightly)
    texel = maps.camera[3, C_TEXEL] * height
    inside = np.maximum(np.abs(points[:, 0]), np.abs(points[:, 2]))
    clear = np.abs(inside - half) > 1.5 * texel
    np.testing.assert_array_equal(got[clear], np.where(inside < half, 0.0, 1.0)[clear])


def test_spot_light_frustum_and_cone():
    """A spot of 30 degrees straight down: one frustum, the square's scaled shadow, lit outside."""
    height = 3.0
    objects = [floor(size=20.0), square(side=1.0, y=1.0)]
    light = spot([0.0, height, 0.0], [0.0, -1.0, 0.0], 30.0)
    maps = maps_for(objects, light, casters=[False, True], resolution=256, filter="none")
    assert maps.light_kind.tolist() == [MAP_FRUSTUM] and len(maps.depth) == 1
    half = 0.5 * height / (height - 1.0)
    texel = maps.camera[0, C_TEXEL] * height
    points = floor_grid(1.7, 101)  # the cone reaches 3 tan 30 = 1.73 on the floor
    got = visibility_at(maps, 0, points)
    inside = np.maximum(np.abs(points[:, 0]), np.abs(points[:, 2]))
    clear = np.abs(inside - half) > 1.5 * texel
    np.testing.assert_array_equal(got[clear], np.where(inside < half, 0.0, 1.0)[clear])
    # outside the map (beyond the frustum, behind the spot): lit
    far = np.array([[10.0, 0.0, 0.0], [0.0, 5.0, 0.0], [-9.0, 0.0, 9.0]])
    np.testing.assert_array_equal(visibility_at(maps, 0, far), 1.0)


def test_wide_spot_gets_a_cube_map():
    for cutoff in (None, 85.0):
        light = dataclasses.replace(spot([0.0, 3.0, 0.0], [0.0, -1.0, 0.0], 30.0), cutoff_deg=cutoff)
        maps = maps_for([floor(), square()], light, resolution=32)
        assert maps.light_kind.tolist() == [MAP_CUBE] and len(maps.depth) == 6


def test_cube_map_all_six_directions_and_face_borders():
    """A point light inside a closed box of six walls with a hole pattern: every direction,
    including points on the cube's face borders (the diagonals), agrees with ray casting."""
    box = thing("box", primitives.cube(), scale=4.0, closed=True)
    light = point_light([0.15, 0.1, -0.05])
    # a small cube along each axis, and one on each of six of the cube map's edge directions
    places = [np.eye(3)[k] * sign for k in range(3) for sign in (1.0, -1.0)]
    places += [
        np.array(d, float) / math.sqrt(2.0)
        for d in ((1, 1, 0), (-1, 0, 1), (0, -1, -1), (1, 0, -1), (0, 1, 1), (-1, -1, 0))
    ]
    blockers = [
        thing(f"b{k}", primitives.cube(), scale=0.3, at=light.position + 0.9 * d, closed=True)
        for k, d in enumerate(places)
    ]
    scene = Scene(camera=VIEWER, objects=(box, *blockers), lights=(light,))
    casters = [False] + [True] * len(blockers)
    maps = build_shadow_maps(scene, [light], ShadowMapSettings(resolution=256, filter="none"), casters=casters)
    rng = np.random.default_rng(7)
    # directions spread over the sphere, and directions on the cube's edges (|d_i| = |d_j|)
    dirs = rng.normal(size=(3000, 3))
    edges = rng.normal(size=(1500, 3))
    axis_a, axis_b = rng.integers(0, 3, 1500), rng.integers(1, 3, 1500)
    axis_b = (axis_a + axis_b) % 3
    edges[np.arange(1500), axis_b] = np.sign(edges[np.arange(1500), axis_b]) * np.abs(edges[np.arange(1500), axis_a])
    dirs = np.concatenate([dirs, edges])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    # where each ray from the light meets the box's walls (half side 2)
    t = np.min(
        np.where(dirs != 0, (2.0 * np.sign(dirs) - light.position) / np.where(dirs == 0, 1, dirs), np.inf), axis=1
    )
    points = light.position + dirs * t[:, None] * (1 - 1e-9)
    got = visibility_at(maps, 0, points)
    tris, owner = scene_triangles(scene, casters)
    exact = exact_visibility(points, np.full(len(points), -1), light, tris, owner)
    # the blocker shadows some of them, not all, and on every face of the map
    assert 0.05 < 1 - exact.mean() < 0.5
    faces = np.argmax(np.abs(dirs), axis=1) * 2 + (
        np.take_along_axis(dirs, np.argmax(np.abs(dirs), axis=1)[:, None], 1)[:, 0] < 0
    )
    assert set(faces[exact == 0].tolist()) == set(range(6))
    # disagreement only at the shadow's border (within a texel or two of the blocker's outline)
    wrong = got != exact
    assert wrong.mean() < 0.01, wrong.mean()
    # and never on the cube map's seams away from the blocker's outline
    seam = np.sort(np.abs(dirs), axis=1)
    on_seam = seam[:, 2] - seam[:, 1] < 1e-9
    assert on_seam.sum() > 500
    assert wrong[on_seam].mean() < 0.01


# --- bias: no acne on lit surfaces --------------------------------------------------------------


@pytest.mark.parametrize("filter_, taps", [("none", 1), ("pcf", 3), ("pcf", 5)])
@pytest.mark.parametrize("angle_deg", [0.0, 45.0, 75.0, 85.0])
def test_lit_plane_is_not_self_shadowed(angle_deg, filter_, taps):
    """A floor lit at up to 85 degrees from its normal by a directional, and 80 by a point light."""
    a = math.radians(angle_deg)
    objects = [floor(size=4.0)]
    points = floor_grid(1.8, 61)
    # the floor is its only caster: exactly lit everywhere
    maps = maps_for(
        objects, directional([math.sin(a), -math.cos(a), 0.0]), resolution=128, filter=filter_, pcf_taps=taps
    )
    np.testing.assert_array_equal(visibility_at(maps, 0, points), 1.0)
    b = math.radians(min(angle_deg, 80.0))
    light = point_light([-3.0 * math.tan(b) if b else 0.0, 3.0, 0.0])
    maps = maps_for([floor(size=60.0)], light, resolution=128, filter=filter_, pcf_taps=taps)
    np.testing.assert_array_equal(visibility_at(maps, 0, points), 1.0)


def test_lit_sphere_is_not_self_shadowed():
    """A tessellated sphere's lit side (n . l > 0.2) reads lit: curvature and facets within the bias."""
    ball = thing("ball", primitives.sphere(38, 20), scale=1.0, closed=True)
    light = point_light([3.0, 4.0, 2.0])
    scene = Scene(camera=VIEWER, objects=(ball,), lights=(light,))
    prepared = prepare_scene(scene, shading="flat")
    to_light = light.position - prepared.p_centroid_world
    facing = np.einsum("fk,fk->f", prepared.n_face_world, to_light) / np.linalg.norm(to_light, axis=1) > 0.2
    points = prepared.p_centroid_world[facing]
    for resolution in (128, 512):
        maps = build_shadow_maps(scene, [light], ShadowMapSettings(resolution=resolution), casters=[True])
        np.testing.assert_array_equal(visibility_at(maps, 0, points), 1.0)


# --- PCF -------------------------------------------------------------------------------------


def test_pcf_is_fractional_at_the_boundary_and_binary_away_from_it():
    objects = [floor(size=4.0), square(side=1.0, y=1.0)]
    taps = 3
    maps = maps_for(objects, directional([0.0, -1.0, 0.0]), casters=[False, True], resolution=128, pcf_taps=taps)
    texel = maps.camera[0, C_TEXEL]
    # a line of floor points crossing the shadow's edge at x = 0.5
    x = np.linspace(0.2, 0.8, 601)
    points = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    got = visibility_at(maps, 0, points)
    # the filter reaches taps / 2 texels either side of the map's edge, itself within half a texel
    near_edge = np.abs(x - 0.5) < (0.5 * taps - 0.5) * texel
    far = np.abs(x - 0.5) > (0.5 * taps + 0.5) * texel
    np.testing.assert_array_equal(got[far], (x[far] > 0.5).astype(float))
    assert np.all((got[near_edge] > 0.0) & (got[near_edge] < 1.0))
    assert np.all(np.diff(got) >= -1e-12)  # leaving the shadow only ever brightens
    assert got[np.argmin(np.abs(x - 0.5))] == pytest.approx(0.5, abs=0.15)


def test_transparent_and_non_casters_are_left_out():
    objects = [floor(size=4.0), thing("glass", primitives.plane(), at=(0.0, 1.0, 0.0), material=GLASS)]
    maps = maps_for(objects, directional([0.0, -1.0, 0.0]), resolution=64)
    np.testing.assert_array_equal(visibility_at(maps, 0, [[0.0, 0.0, 0.0]]), 1.0)  # the glass: left out
    maps = maps_for([floor(size=4.0), square()], directional([0.0, -1.0, 0.0]), casters=[False, False], resolution=64)
    assert not maps.depth.any()


def test_open_caster_blocks_from_its_back():
    """The square faces +y; lit from below (light travelling +y) its back face still blocks."""
    objects = [floor(size=4.0, y=2.0), square(side=1.0, y=1.0)]
    maps = maps_for(objects, directional([0.0, 1.0, 0.0]), casters=[False, True], resolution=64, filter="none")
    np.testing.assert_array_equal(visibility_at(maps, 0, [[0.0, 2.0, 0.0], [1.5, 2.0, 0.0]]), [0.0, 1.0])


def test_empty_record_and_kernel_types():
    empty = ShadowMaps.empty()
    assert empty.light_count == 0 and empty.light_first.tolist() == [0]
    scene = Scene(camera=VIEWER, objects=(floor(),), lights=())
    assert build_shadow_maps(scene, [], ShadowMapSettings(), casters=[True]).light_count == 0
    maps = maps_for([floor(), square()], point_light([0.0, 3.0, 0.0]), resolution=32)
    for got, want in zip(maps, empty, strict=True):
        assert got.dtype == want.dtype and got.ndim == want.ndim and got.flags.c_contiguous
    # the kernel itself, on the record's arrays
    assert map_visibility(*maps, 0, 0.0, 0.0, 0.0) == 0.0


def test_settings_are_checked():
    for bad in ({"resolution": 8}, {"bias": -1.0}, {"filter": "vsm"}, {"pcf_taps": 0}):
        with pytest.raises(ValueError):
            ShadowMapSettings(**bad)


# --- the measurement behind the defaults (python tests/test_shadow_map.py --measure) -----------


def measurement_scenes():
    """Three scenes (name, scene, light): closed and open casters, curved and flat, three light kinds."""
    ball = thing("ball", primitives.sphere(38, 20), scale=0.7, at=(0.0, 1.0, 0.0), closed=True)
    box = thing("box", primitives.cube(), scale=0.8, rotate=(20.0, 35.0, 0.0), at=(1.6, 0.6, -0.8), closed=True)
    sheet = thing("sheet", primitives.plane(), scale=1.2, rotate=(30.0, 0.0, 15.0), at=(-1.4, 1.2, 0.6))
    ring = thing("ring", primitives.cylinder(24), scale=(0.5, 0.3, 0.5), rotate=(60.0, 0.0, 0.0), at=(0.3, 1.3, 1.6))
    objects = (floor(size=8.0), ball, box, sheet, ring)
    lights = {
        "point": point_light([0.8, 4.0, 0.5]),
        "spot": spot([0.8, 4.0, 0.5], [-0.2, -1.0, -0.1], 40.0),
        "directional": directional([math.sin(math.radians(70.0)), -math.cos(math.radians(70.0)), 0.3]),
    }
    return [(name, Scene(camera=VIEWER, objects=objects, lights=(light,)), light) for name, light in lights.items()]


def sample_lit_side(scene, light, n, rng):
    """Points uniformly by area on the faces turned towards the light, their face, and n . l."""
    prepared = prepare_scene(scene, shading="flat")
    tris, owner = scene_triangles(scene, [True] * len(scene.objects))
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    centre = tris.mean(axis=1)
    to_light = -light.direction[None] if light.kind == "directional" else light.position - centre
    to_light = to_light / np.linalg.norm(to_light, axis=1, keepdims=True)
    cos = np.einsum("tk,tk->t", prepared.n_face_world[owner], to_light)
    weight = area * (cos > 0)
    pick = rng.choice(len(tris), size=n, p=weight / weight.sum())
    a, b = rng.random(n), rng.random(n)
    flip = a + b > 1
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    t = tris[pick]
    points = t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])
    return points, owner[pick], cos[pick], prepared.n_face_world[owner[pick]], tris, owner


def measure(n_points=6000, resolutions=(256, 512, 1024, 2048), biases=(0.0, 0.25, 0.5, 1.0, 2.0)):
    """Print mean |map - exact| and the acne rate per scene, resolution, filter and bias."""
    rng = np.random.default_rng(1)
    configs = [("none", 1), ("pcf", 1), ("pcf", 3), ("pcf", 5)]
    print("scene        res  filter  bias  mean|err|  acne   build_s")
    for name, scene, light in measurement_scenes():
        points, own, cos, normal, tris, owner = sample_lit_side(scene, light, n_points, rng)
        exact = exact_visibility(points, own, light, tris, owner)
        # "clear": exactly lit here and 3 texels of the coarsest map around (in the face's plane)
        coarse = build_shadow_maps(scene, [light], ShadowMapSettings(resolution=resolutions[0]), casters=[True] * 5)
        clear = (exact == 1.0) & (cos > math.sin(math.radians(10.0)))
        for k, offset in enumerate([(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1)]):
            tangent = np.cross(normal, [0.0, 1.0, 0.0] if k % 2 else [1.0, 0.0, 0.0])
            tangent = np.where(
                np.linalg.norm(tangent, axis=1, keepdims=True) < 1e-6, np.cross(normal, [0, 0, 1.0]), tangent
            )
            tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
            other = np.cross(normal, tangent)
            if light.kind == "directional":
                size = coarse.camera[0, C_TEXEL]
            else:
                size = coarse.camera[0, C_TEXEL] * np.linalg.norm(points - light.position, axis=1)  # about
            moved = points + 3.0 * np.asarray(size).reshape(-1, 1) * (
                offset[0] * tangent + offset[1] * other
            ) / cos.reshape(-1, 1)
            clear &= exact_visibility(moved, own, light, tris, owner) == 1.0
        for resolution in resolutions:
            for filter_, taps in configs:
                start = time.perf_counter()
                maps = build_shadow_maps(
                    scene, [light], ShadowMapSettings(resolution=resolution, filter=filter_, pcf_taps=taps),
                    casters=[True] * len(scene.objects),
                )  # fmt: skip
                built = time.perf_counter() - start
                for bias in biases:
                    params = maps.params.copy()
                    params[0] = bias
                    got = visibility_at(maps._replace(params=params), 0, points)
                    err = np.abs(got - exact).mean()
                    acne = (got[clear] < 1.0).mean()
                    label = f"{filter_}{taps if filter_ == 'pcf' else ''}"
                    print(f"{name:12s} {resolution:4d}  {label:6s} {bias:5.2f}  {err:9.5f}  {acne:6.4f} {built:6.2f}")
        sys.stdout.flush()


if __name__ == "__main__":
    if "--measure" in sys.argv:
        measure()
