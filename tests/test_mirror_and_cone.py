"""Two geometry defects of issue 16: mirroring transforms and the cone's apex normal.

Mirroring: a transform with a negative determinant turns a counter-clockwise face clockwise,
so ``prepare_scene`` reverses each face's corners; a mirrored symmetric object is the same
point set as the unmirrored one and must render as it does (the same polygons, so to float
rounding), with the ``face`` AOV still naming faces of the object's own mesh.

The cone: the true cone's normal is constant along each ruling, ``(2 r_hat + y_hat) / sqrt 5``
for ours (radius 0.5, height 1), ``y = 1/sqrt 5 = 0.447`` everywhere. One apex vertex shared by
all the sides gave the apex corners a crease average of several sides, tilting every Phong
normal up (``y`` 0.485 at mid-height, 20 sides).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import scanline
from scanline.prepare import prepare_scene
from scanline.primitives import cone
from tests.scene_text import light, scene_object, scene_text

LIT = light("ambient", intensity=0.6) + light("point", position=[4.0, 5.0, 3.0], intensity=7.0)
OFF_AXIS = "eye = [2.2, 1.8, 3.0]\nlook_at = [0.0, 0.0, 0.0]\nfov = 36.0"
MATERIAL = {"ka": 0.15, "kd": [0.2, 0.5, 0.8], "ks": 0.2, "n": 12}


def _render(primitive: str, scale, *, shading: str, rotate=None, aovs=("face",), size=64) -> scanline.Frame:
    fields = {"primitive": primitive, "scale": scale, "shading": shading, "material": MATERIAL}
    if rotate is not None:
        fields["rotate"] = rotate
    scene = scanline.parse_scene(scene_text(scene_object(**fields) + LIT, width=size, height=size, camera=OFF_AXIS))
    return scanline.render(scene, scanline.RenderOptions(aovs=aovs))


# --- mirroring -----------------------------------------------------------------------------------

#: Scales of a cube that map it onto itself; the first three mirror (negative determinant), the
#: last is a half turn about z (two mirrors) and was always right.
CUBE_SCALES = {
    "mirror-x": [-1.4, 1.4, 1.4],
    "mirror-z": [1.4, 1.4, -1.4],
    "point-reflection": -1.4,
    "half-turn": [-1.4, -1.4, 1.4],
}


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("name", list(CUBE_SCALES))
def test_a_mirrored_cube_renders_as_the_unmirrored_one(name, shading):
    """The mirrored cube fills the same polygons, corner for corner (the rewound faces start
    where the unmirrored ones do, and ``-0.5 * s`` is exactly ``-(0.5 * s)``): the very same
    image, pixel for pixel, and the mirrored face where the unmirrored one was."""
    plain = _render("cube", 1.4, shading=shading, rotate={"y": 20.0})
    mirrored = _render("cube", CUBE_SCALES[name], shading=shading, rotate={"y": 20.0})
    assert (plain.aovs["face"] >= 0).sum() > 1000
    np.testing.assert_array_equal(mirrored.rgb, plain.rgb)
    # the face AOV keeps naming faces of the cube's own mesh: +x and -x (0, 1), +y and -y
    # (2, 3), +z and -z (4, 5) trade places along each mirrored axis
    flips = np.asarray(CUBE_SCALES[name]) * np.ones(3) < 0
    swap = np.arange(6) ^ np.repeat(flips, 2).astype(int)  # face 2a + b <-> 2a + 1 - b
    face = plain.aovs["face"]
    np.testing.assert_array_equal(mirrored.aovs["face"], np.where(face >= 0, swap[np.maximum(face, 0)], -1))


@pytest.mark.parametrize("shading", ["flat", "phong"])
def test_a_mirrored_sphere_renders_as_the_unmirrored_one(shading):
    """The 38-slice sphere is symmetric about x = 0 up to the rounding of its sines and
    cosines (1e-16), so the images agree except where that rounding moves an edge across a
    pixel centre: at most 0.1 % of the pixels may differ by more than 1e-6 (none do here)."""
    plain = _render("sphere", 1.4, shading=shading, size=96).rgb
    mirrored = _render("sphere", [-1.4, 1.4, 1.4], shading=shading, size=96).rgb
    off = np.abs(mirrored - plain).max(axis=-1) > 1e-6
    assert off.sum() <= 0.001 * off.size, f"{off.sum()} pixels differ"


@pytest.mark.parametrize("primitive", ["sphere", "cylinder", "cone", "cube"])
@pytest.mark.parametrize("scale", [[-1.0, 2.0, 1.5], -1.0, [1.0, 1.0, -0.5]])
def test_mirrored_faces_keep_outward_normals_and_their_local_indices(primitive, scale):
    """Every face normal of a convex closed primitive points away from its centre after a
    mirroring transform, and the face and corner records keep their mesh order."""
    text = scene_text(scene_object(primitive=primitive, scale=scale, rotate={"x": 30.0}, translate=[0.5, -1.0, 2.0]))
    scene = scanline.parse_scene(text)
    prepared = prepare_scene(scene)
    centre = scene.objects[0].world_from_model[:3, 3]
    outward = np.einsum("ij,ij->i", prepared.n_face_world, prepared.p_centroid_world - centre)
    assert (outward > 0).all()
    n_face_of_corner = np.repeat(prepared.n_face_world, np.diff(prepared.face_start), axis=0)
    assert (np.einsum("ij,ij->i", prepared.n_corner_world, n_face_of_corner) > 0).all()
    np.testing.assert_array_equal(prepared.face_local, np.arange(scene.objects[0].mesh.face_count))
    # each face keeps its own vertices (a reversal, not a renumbering), first corner first
    mesh = scene.objects[0].mesh
    for f in range(mesh.face_count):
        s, e = mesh.face_start[f], mesh.face_start[f + 1]
        mine = prepared.corner_vertex[prepared.face_start[f] : prepared.face_start[f + 1]]
        assert mine[0] == mesh.face_vertices[s]
        assert sorted(mine) == sorted(mesh.face_vertices[s:e])


# --- the cone's normal ---------------------------------------------------------------------------

#: y of the true cone's unit normal, everywhere on its side (radius 0.5, height 1).
CONE_NORMAL_Y = 1.0 / math.sqrt(5.0)


@pytest.mark.parametrize("sides", [20, 64])
def test_phong_cone_normals_at_mid_height_are_the_true_cones(sides):
    """A parallel camera on the z axis (camera space is world space, screen-space
    interpolation is affine on the surface) sees the Phong cone's row at mid-height, y = 0;
    on its middle 60 % (away from the silhouette) the normal AOV must be the true cone's
    normal there, ``(2 (x, 0, z) / r + (0, 1, 0)) / sqrt 5`` at radius r = 0.25.

    Bound (tessellation, ``d = pi / sides``, half a side's angle): every corner normal is the
    true normal of an azimuth within ``2 d`` of the pixel's (base corners: the average of the
    two sides there, exactly the ruling's direction; apex corners: the side's own face normal,
    whose slope is that of the flat triangle, ``y`` low by ``0.18 d^2``). Their normalised mix
    has ``|y - 1/sqrt 5| <= 0.2 d^2`` (0.0049 at 20 sides), and at mid-height, where the apex
    weighs 1/2, an azimuth within ``d / 2`` of the true one, an angle of at most
    ``(2 / sqrt 5) d / 2 + 0.2 d^2`` (0.075 rad at 20 sides). The shared apex was 0.038 off in y.
    """
    size = 121  # odd: the middle row's centres lie at y = 0 exactly
    camera = 'eye = [0.0, 0.0, 4.0]\nlook_at = [0.0, 0.0, 0.0]\nprojection = "parallel"\nview_height = 1.2'
    body = scene_object(primitive="cone", sides=sides, shading="phong") + light("ambient", intensity=1.0)
    scene = scanline.parse_scene(scene_text(body, width=size, height=size, camera=camera))
    normal = scanline.render(scene, scanline.RenderOptions(aovs=("normal",))).aovs["normal"].astype(np.float64)
    row = size // 2
    x = -0.6 + (np.arange(size) + 0.5) * 1.2 / size
    radius = 0.25  # of the true cone at y = 0
    interior = np.abs(x) <= 0.6 * radius
    x = x[interior]
    got = normal[row, interior]
    truth = np.c_[2.0 * x / radius, np.ones_like(x), 2.0 * np.sqrt(radius**2 - x**2) / radius] / math.sqrt(5.0)
    d = math.pi / sides
    assert len(x) >= 20
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(got[:, 1], CONE_NORMAL_Y, rtol=0, atol=0.2 * d * d)
    angle = np.arccos(np.clip(np.einsum("ij,ij->i", got, truth), -1.0, 1.0))
    assert angle.max() <= (2.0 / math.sqrt(5.0)) * d / 2 + 0.2 * d * d, angle.max()


def test_each_side_of_the_cone_has_its_own_apex_corner():
    """No vertex is shared by more than two sides of the cone's wall (the apex was shared by all)."""
    mesh = cone(12)
    wall = mesh.face_vertices[: 3 * 12].reshape(12, 3)
    apex = wall[:, 2]
    assert len(set(apex.tolist())) == 12
    np.testing.assert_array_equal(mesh.points[apex], np.tile([0.0, 0.5, 0.0], (12, 1)))
