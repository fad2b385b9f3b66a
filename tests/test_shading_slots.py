"""scanline/shade.py by slots: one evaluation per vertex and normal, bit for bit the per-corner colours."""

from __future__ import annotations

import numpy as np
import pytest

import scanline
from scanline import pipeline, shade
from scanline.prepare import prepare_scene
from tests.scene_text import camera, light, scene_object


def _scene(slices: int):
    text = (
        camera(eye=[0.5, 1.5, 4.0], look_at=[0.0, 0.0, 0.0], width=64, height=48)
        + scene_object(primitive="sphere", slices=slices, stacks=slices // 2, shading="gouraud", translate=[-1.0, 0.0, 0.0])
        + scene_object(primitive="cube", shading="gouraud", crease_angle=30.0, rotate=[20.0, 30.0, 0.0])
        + scene_object(primitive="plane", shading="gouraud", type="open", rotate=[-100.0, 0.0, 0.0], translate=[1.2, 0.0, 0.0])
        + scene_object(primitive="sphere", shading="phong", scale=0.3, translate=[0.0, 1.0, 0.0])
        + light("point", position=[2.0, 3.0, 2.0])
        + light("ambient", intensity=0.1)
    )  # fmt: skip
    return scanline.parse_scene(text)


@pytest.mark.parametrize("slices", [16, 200], ids=["serial", "parallel"])  # 200 x 100: above PARALLEL_MIN_ITEMS
def test_slots_give_the_per_corner_colours_bit_for_bit(slices):
    scene = _scene(slices)
    g = pipeline.build_geometry(scene, scanline.RenderOptions())
    p = g.prepared
    assert (g.face_side < 0).any()  # the open plane is seen from behind: a slot evaluated for its back side
    args = (
        g.face_side, p.face_object, p.object_shading, p.face_start, p.corner_vertex, p.p_world, p.n_face_world,
        p.p_centroid_world, p.n_corner_world, g.view.eye_world, g.view.forward_world, g.view.perspective, g.lights,
    )  # fmt: skip
    _, per_corner = shade.shade_faces_and_corners(*args)
    _, by_slot = shade.shade_faces_and_corners(
        *args, corner_slot=p.corner_slot, slot_corner=p.slot_corner, slot_face=p.slot_face
    )
    np.testing.assert_array_equal(by_slot, per_corner)
    assert np.count_nonzero(per_corner) > 0


def test_a_smooth_vertex_has_one_slot_and_a_crease_one_per_side():
    prepared = prepare_scene(_scene(16))
    corners_of = {
        o: np.flatnonzero(
            prepared.face_object[
                np.searchsorted(prepared.face_start, np.arange(len(prepared.corner_vertex)), side="right") - 1
            ]
            == o
        )
        for o in range(4)
    }
    sphere_slots = np.unique(prepared.corner_slot[corners_of[0]])
    sphere_vertices = np.unique(prepared.corner_vertex[corners_of[0]])
    assert len(sphere_slots) == len(sphere_vertices) - 0  # one slot per vertex of the smooth sphere
    cube_slots = np.unique(prepared.corner_slot[corners_of[1]])
    assert len(cube_slots) == 24  # 8 corners x 3 faces meeting at 90 degrees (crease 30)
    assert (prepared.corner_slot[corners_of[3]] == -1).all()  # Phong corners have no slot


@pytest.mark.parametrize("slices", [16, 200], ids=["serial", "parallel"])
def test_corner_attributes_read_from_the_slots_equal_the_per_corner_ones(slices):
    """The render hands each Gouraud corner its slot's colour straight into the corner attributes
    (no per-corner colour array): the same columns, bit for bit, as from per-corner colours."""
    scene = _scene(slices)
    g = pipeline.build_geometry(scene, scanline.RenderOptions())
    p = g.prepared
    args = (
        g.face_side, p.face_object, p.object_shading, p.face_start, p.corner_vertex, p.p_world, p.n_face_world,
        p.p_centroid_world, p.n_corner_world, g.view.eye_world, g.view.forward_world, g.view.perspective, g.lights,
    )  # fmt: skip
    _, per_corner = shade.shade_faces_and_corners(*args)
    slot_rgb = shade.shade_slots(
        g.face_side, p.face_object, p.object_shading, p.face_start, p.corner_vertex, p.p_world, p.n_corner_world,
        p.corner_slot, p.slot_corner, p.slot_face, g.view.eye_world, g.view.forward_world, g.view.perspective,
        g.lights, parallel=slices > 16,
    )  # fmt: skip
    layout = g.plan.layout
    from_corners = pipeline.corner_attributes(p, g.face_side, per_corner, layout)
    from_slots = pipeline.corner_attributes(p, g.face_side, np.zeros((0, 3)), layout, slot_rgb)
    np.testing.assert_array_equal(from_slots, from_corners)
    rgb = layout.column("rgb")
    assert np.count_nonzero(from_slots[:, rgb : rgb + 3]) > 0
