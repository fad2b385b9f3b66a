"""scanline/prepare.py prepared_for: a scene rendered again reuses its prepared geometry."""

from __future__ import annotations

import dataclasses
import gc

import numpy as np
import pytest

import scanline
from scanline import prepare
from tests.scene_text import light, scene_object, scene_text


def _scene():
    return scanline.parse_scene(
        scene_text(scene_object(primitive="sphere", slices=24, stacks=12) + light("point", position=[1.0, 2.0, 3.0]))
    )


def test_the_same_scene_is_prepared_once_per_shading(monkeypatch):
    calls = []
    real = prepare.prepare_scene
    monkeypatch.setattr(
        prepare, "prepare_scene", lambda scene, shading=None: calls.append(shading) or real(scene, shading=shading)
    )
    scene = _scene()
    first = scanline.render(scene)
    again = scanline.render(scene)
    np.testing.assert_array_equal(first.rgb, again.rgb)
    assert calls == [None]
    flat = scanline.render(scene, scanline.RenderOptions(shading="flat"))
    assert calls == [None, "flat"]
    assert not np.array_equal(flat.rgb, first.rgb)
    # an edited copy is another scene: prepared anew
    moved = dataclasses.replace(
        scene, objects=(dataclasses.replace(scene.objects[0], world_from_model=np.diag([0.5, 0.5, 0.5, 1.0])),)
    )
    assert not np.array_equal(scanline.render(moved).rgb, first.rgb)
    assert calls == [None, "flat", None]


def test_a_dropped_scene_is_not_kept():
    scene = _scene()
    prepare.prepared_for(scene)
    del scene
    gc.collect()
    alive = _scene()
    prepare.prepared_for(alive)  # the dead entry is pruned when a new one comes
    assert all(ref() is not None for ref, _, _ in prepare._KEPT)
    assert prepare._KEPT[0][0]() is alive
    assert len(prepare._KEPT) <= prepare.KEEP_PREPARED


def test_what_the_prepare_stage_reads_cannot_change_in_place():
    # a reused preparation could only go stale if an array of the scene changed under it
    scene = _scene()
    scanline.render(scene)
    obj = scene.objects[0]
    for array in (obj.mesh.points, obj.mesh.face_start, obj.mesh.face_vertices, obj.world_from_model):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = array[0] + 1
    # the way to change it: a copy, in a new scene object, prepared anew
    points = obj.mesh.points.copy()
    points *= 0.5
    smaller = dataclasses.replace(
        scene, objects=(dataclasses.replace(obj, mesh=dataclasses.replace(obj.mesh, points=points)),)
    )
    assert np.count_nonzero(scanline.render(smaller).rgb.sum(axis=2)) < np.count_nonzero(
        scanline.render(scene).rgb.sum(axis=2)
    )
