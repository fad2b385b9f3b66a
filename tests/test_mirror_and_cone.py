"""Geometry defects of issue 16: mirroring transforms.

Mirroring: a transform with a negative determinant turns a counter-clockwise face clockwise,
so ``prepare_scene`` reverses each face's corners; a mirrored symmetric object is the same
point set as the unmirrored one and must render as it does (the same polygons, so to float
rounding), with the ``face`` AOV still naming faces of the object's own mesh.
"""

from __future__ import annotations

import numpy as np
import pytest

import scanline
from scanline.prepare import prepare_scene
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
