"""Shadows (issue 9): analytic cases, an independent visibility oracle, and the robustness cases.

The analytic cases know the shadow in closed form (a square's projection along a sun's
direction or from a point light, a transparent caster's ``kt``); the oracle casts, for each
visible point, the exact segment to the light against every caster triangle (Möller-Trumbore,
the point's own face left out: CONVENTIONS.md), with nothing of the renderer but the prepared
geometry. A pixel is shadowed by a light in a render when shadows take more than a little of
that light's own contribution there (a render with the light alone, with and without shadows).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import scanline
from scanline.camera import make_view
from scanline.prepare import prepare_scene
from tests.conftest import assert_finite
from tests.scene_text import camera, light, polygon_object, scene_object

TOP = camera(
    eye=[0.0, 5.0, 0.0], look_at=[0.0, 0.0, 0.0], up=[0.0, 0.0, -1.0], projection="parallel", view_height=4.0,
    width=96, height=96,
)  # fmt: skip
FLOOR = polygon_object(
    [[-4.0, 0.0, -4.0], [-4.0, 0.0, 4.0], [4.0, 0.0, 4.0], [4.0, 0.0, -4.0]], [[0, 1, 2, 3]], name="floor",
    shading="flat", material={"ka": 0.2, "kd": 0.8},
)  # fmt: skip
SQUARE = [[-0.6, 1.0, -0.4], [-0.6, 1.0, 0.5], [0.3, 1.0, 0.5], [0.3, 1.0, -0.4]]


def _doc(text: str) -> str:
    """A whole scene file: its camera table first, then what follows."""
    return text


def _render(text: str, **options) -> scanline.Frame:
    frame = scanline.render(scanline.parse_scene(text), scanline.RenderOptions(aovs=("object", "face"), **options))
    assert_finite(frame)
    return frame


def _floor_points(scene) -> np.ndarray:
    """(H, W, 3): where each pixel centre's camera ray meets the plane y = 0 (parallel camera)."""
    view = make_view(scene.camera)
    j, i = np.mgrid[0 : view.height_px, 0 : view.width_px] + 0.5
    x = (2.0 * i / view.width_px - 1.0) / view.x_scale
    y = (1.0 - 2.0 * j / view.height_px) / view.y_scale
    origin = view.eye_world + np.einsum("ab,hwb->hwa", view.world_from_camera[:3, :2], np.stack([x, y], -1))
    d = view.forward_world
    t = -origin[..., 1] / d[1]
    return origin + t[..., None] * d


def _raster_of(scene, points: np.ndarray) -> np.ndarray:
    """World points to raster (x, y) under the scene's parallel camera."""
    view = make_view(scene.camera)
    cam = (points - view.eye_world) @ view.world_from_camera[:3, :3]
    return np.stack(
        [(view.x_scale * cam[:, 0] + 1) * 0.5 * view.width_px, (1 - view.y_scale * cam[:, 1]) * 0.5 * view.height_px],
        axis=1,
    )


def _inside_convex(polygon: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether 2D ``points`` (..., 2) lie inside a convex ``polygon`` (either winding), and their
    distance to its boundary."""
    inside_pos = np.ones(points.shape[:-1], bool)
    inside_neg = np.ones(points.shape[:-1], bool)
    distance = np.full(points.shape[:-1], np.inf)
    for k in range(len(polygon)):
        a, b = polygon[k], polygon[(k + 1) % len(polygon)]
        edge = b - a
        rel = points - a
        cross = edge[0] * rel[..., 1] - edge[1] * rel[..., 0]
        inside_pos &= cross >= 0
        inside_neg &= cross <= 0
        t = np.clip((rel @ edge) / (edge @ edge), 0, 1)
        distance = np.minimum(distance, np.linalg.norm(rel - t[..., None] * edge, axis=-1))
    return inside_pos | inside_neg, distance


def _shadowed(text_with: str, text_without: str, floor_object: int = 0, **options):
    """Floor pixels shadowed (darker with shadows) and the floor mask."""
    lit = _render(text_without, **options)
    shadowed = _render(text_with, **options)
    floor = shadowed.aovs["object"] == floor_object
    darker = (lit.rgb - shadowed.rgb).max(axis=2) > 1e-4
    return darker & floor, floor, lit, shadowed


@pytest.mark.parametrize("technique", ["volumes"])
def test_square_under_a_sun_casts_exactly_its_projection(technique):
    d = np.array([0.9, -1.0, 0.6]) / np.linalg.norm([0.9, -1.0, 0.6])
    body = FLOOR + polygon_object(SQUARE, [[0, 1, 2, 3]], type="open", shading="flat") + light(
        "directional", direction=d.tolist()
    ) + light("ambient", intensity=0.1)  # fmt: skip
    text = _doc(TOP + f'[render]\nshadows = "{technique}"\n' + body)
    darker, floor, _, _ = _shadowed(text, _doc(TOP + body))
    scene = scanline.parse_scene(text)
    # the square moved along d to the floor
    shadow = np.array(SQUARE) - (np.array(SQUARE)[:, 1:2] / d[1]) * d
    inside, distance = _inside_convex(_raster_of(scene, shadow), np.stack(np.mgrid[0:96, 0:96][::-1], -1) + 0.5)
    differ = (inside != darker) & floor
    assert darker.sum() > 250  # the shadow is there, and mostly in view
    assert np.all(distance[differ] < 1e-6), np.argwhere(differ)[:5]


def test_point_light_shadow_scales_with_the_distance_ratio():
    height = 3.0
    body = FLOOR + polygon_object(SQUARE, [[0, 1, 2, 3]], type="open", shading="flat") + light(
        "point", position=[0.0, height, 0.0], attenuation=[1.0, 0.0, 0.0]
    )  # fmt: skip
    text = _doc(TOP + '[render]\nshadows = "volumes"\n' + body)
    darker, floor, _, _ = _shadowed(text, _doc(TOP + body))
    scene = scanline.parse_scene(text)
    # from the light's foot the square's shadow is the square times H / (H - h)
    ratio = height / (height - 1.0)
    shadow = np.array(SQUARE) * [ratio, 0.0, ratio]
    inside, distance = _inside_convex(_raster_of(scene, shadow), np.stack(np.mgrid[0:96, 0:96][::-1], -1) + 0.5)
    differ = (inside != darker) & floor
    assert darker.sum() > 400
    assert np.all(distance[differ] < 1e-6), np.argwhere(differ)[:5]


def test_transparent_caster_passes_kt_of_the_light():
    kt = [0.6, 0.3, 0.1]
    # a caster that reflects nothing: seen through, a pixel is kt times the floor behind it
    black = {"kt": kt, "ka": 0.0, "kd": 0.0, "ks": 0.0}
    caster = polygon_object(SQUARE, [[0, 1, 2, 3]], type="open", shading="flat", material=black)
    sun = light("directional", direction=[0.0, -1.0, 0.0])
    ambient = light("ambient", intensity=0.1)
    shadowed = _render(_doc(TOP + '[render]\nshadows = "volumes"\n' + FLOOR + caster + sun + ambient))
    lit = _render(_doc(TOP + FLOOR + caster + sun + ambient))
    dark = _render(_doc(TOP + FLOOR + caster + ambient))
    # a floor pixel under the caster is seen through it: compare the floor alone
    scene = scanline.parse_scene(_doc(TOP + FLOOR + caster + sun + ambient))
    points = _floor_points(scene)
    under = (points[..., 0] > -0.6 + 0.05) & (points[..., 0] < 0.3 - 0.05)
    under &= (points[..., 2] > -0.4 + 0.05) & (points[..., 2] < 0.5 - 0.05)
    outside = ~((points[..., 0] > -0.7) & (points[..., 0] < 0.4) & (points[..., 2] > -0.5) & (points[..., 2] < 0.6))
    # seen through the caster: I = kt I_floor, I_floor shadowed = ambient + kt * direct
    direct = lit.rgb - dark.rgb  # what the sun adds (through the layer), unshadowed
    expected = dark.rgb + direct * np.array(kt, np.float32)
    np.testing.assert_allclose(shadowed.rgb[under], expected[under], atol=2e-6)
    np.testing.assert_array_equal(shadowed.rgb[outside], lit.rgb[outside])


def test_closed_transparent_caster_filters_twice_everywhere_in_its_shadow():
    """Watertight volumes: in and out of a closed caster is kt^2 at every floor pixel of its
    shadow (a silhouette edge counted twice or missed would show as kt or kt^3)."""
    kt = 0.5
    sphere = scene_object(
        primitive="sphere",
        slices=16,
        stacks=8,
        translate=[-1.2, 1.0, 0.0],
        scale=0.8,
        shading="flat",
        material={"kt": kt},
    )
    sun = light("directional", direction=[0.5, -1.0, 0.1])
    ambient = light("ambient", intensity=0.1)
    shadowed = _render(_doc(TOP + '[render]\nshadows = "volumes"\n' + FLOOR + sphere + sun + ambient))
    lit = _render(_doc(TOP + FLOOR + sphere + sun + ambient))
    floor = shadowed.aovs["object"] == 0
    ratio = (shadowed.rgb[..., 0] - 0.1 * 0.2) / (lit.rgb[..., 0] - 0.1 * 0.2)
    seen = floor & (ratio < 1 - 1e-6)
    assert seen.sum() > 100
    np.testing.assert_allclose(ratio[seen], kt**2, rtol=1e-5)


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_self_shadowing_leaves_the_lit_side_unchanged_pixel_for_pixel(shading):
    sphere = scene_object(primitive="sphere", slices=12, stacks=8, shading=shading, material={"ks": 0.4, "n": 20.0})
    view = camera(eye=[0.0, 0.5, 3.0], look_at=[0.0, 0.0, 0.0], fov=40.0, width=80, height=80)
    lights = light("point", position=[2.0, 2.0, 1.0]) + light("ambient", intensity=0.1)
    with_shadows = _render(_doc(view + '[render]\nshadows = "volumes"\n' + sphere + lights))
    without = _render(_doc(view + sphere + lights))
    scene = scanline.parse_scene(_doc(view + sphere + lights))
    prepared = prepare_scene(scene)
    face = with_shadows.aovs["face"]
    facing = np.einsum("fj,fj->f", prepared.n_face_world, np.array([2.0, 2.0, 1.0]) - prepared.p_centroid_world) > 0
    lit_side = (face >= 0) & facing[np.maximum(face, 0)]
    assert lit_side.sum() > 500
    np.testing.assert_array_equal(with_shadows.rgb[lit_side], without.rgb[lit_side])
    # the far side from the light lost the light: at most its ambient part is left where N . L > 0
    dark_side = (face >= 0) & ~facing[np.maximum(face, 0)]
    assert np.all(with_shadows.rgb[dark_side] <= without.rgb[dark_side])


# --- the oracle ---------------------------------------------------------------------------------


def _triangles(prepared, casting: np.ndarray):
    """Fan triangles of the casting objects' faces: (T, 3, 3) and each one's face."""
    tris, faces = [], []
    for f in range(prepared.face_count):
        if not casting[prepared.face_object[f]]:
            continue
        c = prepared.corner_vertex[prepared.face_start[f] : prepared.face_start[f + 1]]
        for k in range(1, len(c) - 1):
            tris.append(prepared.p_world[[c[0], c[k], c[k + 1]]])
            faces.append(f)
    return np.array(tris), np.array(faces)


def oracle_blocked(points, own_face, light, tris, tri_face) -> np.ndarray:
    """Whether the open segment from each point to ``light`` meets a caster triangle (not the
    point's own face): Möller-Trumbore against every triangle."""
    out = np.zeros(len(points), bool)
    a, e1, e2 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    for start in range(0, len(points), 512):
        p = points[start : start + 512, None, :]
        if light.kind == "directional":
            d = np.broadcast_to(-light.direction, p.shape)
            t_max = np.inf
        else:
            d = light.position - p
            t_max = 1.0
        h = np.cross(d, e2)
        det = np.einsum("ptk,tk->pt", h, e1)
        ok = np.abs(det) > 1e-14
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = p - a
        u = np.einsum("ptk,ptk->pt", s, h) * inv
        q = np.cross(s, e1)
        v = np.einsum("ptk,ptk->pt", d, q) * inv
        t = np.einsum("tk,ptk->pt", e2, q) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (t < t_max)
        hit &= tri_face[None, :] != own_face[start : start + 512, None]
        out[start : start + 512] = hit.any(axis=1)
    return out


def _world_points(scene, frame) -> np.ndarray:
    """Each pixel's visible point from the depth AOV (camera depth along the view axis)."""
    view = make_view(scene.camera)
    j, i = np.mgrid[0 : view.height_px, 0 : view.width_px] + 0.5
    x = (2.0 * i / view.width_px - 1.0) / view.x_scale
    y = (1.0 - 2.0 * j / view.height_px) / view.y_scale
    depth = frame.aovs["depth"].astype(np.float64)
    rot = view.world_from_camera[:3, :3]
    if view.perspective:
        cam = np.stack([x * depth, y * depth, -depth], -1)
    else:
        cam = np.stack([x, y, -depth], -1)
    return view.eye_world + cam @ rot.T


ROBUSTNESS_SCENES = [
    "shadow-sphere-point", "shadow-sphere-spot", "shadow-sphere-directional", "shadow-camera-inside",
    "shadow-near-plane", "shadow-caster-outside-view", "shadow-grazing", "shadow-open-caster", "shadow-overlap",
]  # fmt: skip


@pytest.mark.parametrize("name", ROBUSTNESS_SCENES)
def test_volumes_agree_with_ray_cast_visibility(name):
    """Each light alone: the pixels the volumes shadow are the pixels whose point cannot see the
    light, but for pixels on the shadow's outline (a neighbour of the other state)."""
    scene = scanline.load_scene(f"scenes/technique/{name}.toml")
    scene = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, width_px=120, height_px=90))
    prepared = prepare_scene(scene)
    tris, tri_face = _triangles(prepared, np.array([o.casts_shadows for o in scene.objects]))
    face_offset = np.concatenate([[0], np.cumsum([o.mesh.face_count for o in scene.objects])])
    direct = [x for x in scene.lights if x.kind != "ambient" and x.shadows]
    assert direct
    for lamp in direct:
        alone = dataclasses.replace(scene, lights=(lamp,))
        options = dict(aovs=("depth", "object", "face"), shading="phong")
        with_shadows = scanline.render(dataclasses.replace(alone, shadows="volumes"), scanline.RenderOptions(**options))
        without = scanline.render(dataclasses.replace(alone, shadows="none"), scanline.RenderOptions(**options))
        obj, face = with_shadows.aovs["object"], with_shadows.aovs["face"]
        seen = obj >= 0
        receives = np.array([o.receives_shadows for o in scene.objects])[np.maximum(obj, 0)]
        lights_it = without.rgb.max(axis=2) > 1e-3
        judged = seen & receives & lights_it
        shadowed = (without.rgb - with_shadows.rgb).max(axis=2) > 1e-4 * np.maximum(without.rgb.max(axis=2), 1)
        points = _world_points(alone, with_shadows)[judged]
        own = (face_offset[obj] + face)[judged]
        expected = np.zeros_like(shadowed)
        expected[judged] = oracle_blocked(points, own, lamp, tris, tri_face)
        differ = judged & (shadowed != expected)
        # outline pixels: a 3 x 3 neighbour judged in the other state
        padded = np.pad(expected, 1, mode="edge")
        mixed = np.zeros_like(expected)
        for dj in (0, 1, 2):
            for di in (0, 1, 2):
                mixed |= padded[dj : dj + expected.shape[0], di : di + expected.shape[1]] != expected
        assert expected[judged].any(), f"{name}: no shadow to test"
        assert not np.any(differ & ~mixed), f"{name}: {np.argwhere(differ & ~mixed)[:5].tolist()} off the outline"
        assert differ.sum() <= max(3, 0.01 * judged.sum())


def test_silhouette_mode_misses_the_object_inside_a_transparent_caster():
    """Claim 9, at the renderer: the per-face mode filters the light reaching the inner object,
    the thesis' silhouette economy does not."""
    scene = scanline.load_scene("scenes/technique/shadow-inside-transparent.toml")
    options = dict(aovs=("object",), width_px=100, height_px=75)
    per_face = scanline.render(scene, scanline.RenderOptions(transparent_casters="per-face", **options))
    silhouette = scanline.render(scene, scanline.RenderOptions(transparent_casters="silhouette", **options))
    unshadowed = scanline.render(scene, scanline.RenderOptions(shadows="none", **options))
    names = [o.name for o in scene.objects]
    inner = next(k for k, n in enumerate(names) if "inner" in n or "inside" in n)
    pixels = per_face.aovs["object"] == inner  # (the nearest surface: the glass is a layer in front)
    pixels |= silhouette.aovs["object"] == inner
    # through the glass the inner object is a base behind a layer: compare where it is the base
    assert np.any(per_face.rgb.sum(2) < unshadowed.rgb.sum(2) - 1e-4)
    darker_per_face = (unshadowed.rgb - per_face.rgb).max(axis=2) > 1e-4
    darker_silhouette = (unshadowed.rgb - silhouette.rgb).max(axis=2) > 1e-4
    assert darker_per_face.sum() > darker_silhouette.sum()


@pytest.mark.parametrize("technique", ["volumes", "map"])
def test_shadows_are_deterministic_across_threads_and_bands(technique):
    scene = scanline.load_scene("scenes/technique/shadow-overlap.toml")
    frames = [
        scanline.render(scene, scanline.RenderOptions(shadows=technique, threads=t, band_height=b))
        for t, b in ((1, None), (2, None), (2, 5), (1, 64))
    ]
    for frame in frames[1:]:
        np.testing.assert_array_equal(frame.rgb, frames[0].rgb)


def test_no_shadow_light_or_none_renders_exactly_the_unshadowed_image():
    scene = scanline.load_scene("scenes/technique/shadow-overlap.toml")
    plain = scanline.render(scene, scanline.RenderOptions(shadows="none"))
    off = dataclasses.replace(scene, lights=tuple(dataclasses.replace(x, shadows=False) for x in scene.lights))
    assert scanline.render(off).plan.shadows == "none"
    np.testing.assert_array_equal(scanline.render(off).rgb, plain.rgb)
    no_casters = dataclasses.replace(
        scene, objects=tuple(dataclasses.replace(o, casts_shadows=False) for o in scene.objects)
    )
    np.testing.assert_array_equal(scanline.render(no_casters).rgb, plain.rgb)


def test_receives_shadows_false_keeps_an_object_lit():
    scene = scanline.load_scene("scenes/technique/shadow-sphere-point.toml")
    floor = next(k for k, o in enumerate(scene.objects) if "floor" in o.name)
    objects = list(scene.objects)
    objects[floor] = dataclasses.replace(objects[floor], receives_shadows=False)
    options = scanline.RenderOptions(aovs=("object",))
    frame = scanline.render(dataclasses.replace(scene, objects=tuple(objects)), options)
    plain = scanline.render(scene, scanline.RenderOptions(shadows="none", aovs=("object",)))
    on_floor = frame.aovs["object"] == floor
    np.testing.assert_array_equal(frame.rgb[on_floor], plain.rgb[on_floor])
    shadowed = scanline.render(scene, options)
    assert np.any(shadowed.rgb[on_floor] < plain.rgb[on_floor])


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("technique", ["volumes", "map"])
def test_every_technique_and_shading_darkens_only(shading, technique):
    scene = scanline.load_scene("scenes/technique/shadow-overlap.toml")
    options = dict(shading=shading, width_px=100, height_px=75)
    shadowed = scanline.render(scene, scanline.RenderOptions(shadows=technique, **options))
    plain = scanline.render(scene, scanline.RenderOptions(shadows="none", **options))
    assert_finite(shadowed)
    assert np.all(shadowed.rgb <= plain.rgb + 1e-6)
    assert np.any(shadowed.rgb < plain.rgb - 1e-3)


def test_a_caster_half_inside_a_spot_cone_shadows_only_inside_it():
    """The spot's cone limits its shadow like its light: outside the cone the caster changes
    nothing; inside it the shadow is the caster's (the ray-cast oracle's)."""
    spot_at, axis, cutoff = np.array([0.0, 3.0, 0.0]), np.array([0.0, -1.0, 0.0]), 25.0
    sphere = scene_object(primitive="sphere", slices=16, stacks=8, scale=0.7, translate=[1.0, 1.4, 0.2], shading="flat")
    lamp = light("spot", position=spot_at.tolist(), direction=axis.tolist(), cutoff=cutoff, attenuation=[1.0, 0.0, 0.0])
    # a Phong floor: the cone is decided per pixel (a flat floor takes the light at its barycentre)
    floor_phong = FLOOR.replace('shading = "flat"', 'shading = "phong"')
    assert floor_phong != FLOOR
    body = floor_phong + sphere + lamp
    text = TOP + '[render]\nshadows = "volumes"\n' + body
    darker, floor, _, _ = _shadowed(text, TOP + body)
    scene = scanline.parse_scene(text)
    points = _floor_points(scene)
    to_point = points - spot_at
    cos_gamma = (to_point @ axis) / np.linalg.norm(to_point, axis=-1)
    in_cone = cos_gamma >= np.cos(np.radians(cutoff))
    prepared = prepare_scene(scene)
    # the sphere straddles the cone: part of its shadow would fall outside it
    tris, tri_face = _triangles(prepared, np.array([False, True]))
    blocked = oracle_blocked(points.reshape(-1, 3), np.full(points.size // 3, -1), scene.lights[0], tris, tri_face)
    blocked = blocked.reshape(in_cone.shape) & floor
    assert np.any(blocked & ~in_cone) and np.any(blocked & in_cone)
    assert not np.any(darker & ~in_cone)
    outline = np.zeros_like(blocked)
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            outline |= np.roll(np.roll(blocked, dj, 0), di, 1) != blocked
    differ = (darker != (blocked & in_cone)) & floor & ~outline
    assert not np.any(differ), np.argwhere(differ)[:5].tolist()
