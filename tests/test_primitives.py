"""The primitive registry: one entry per primitive, and every reader agrees with it."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from scanline.primitives import PRIMITIVES, Primitive
from scanline.scene import PRIMITIVE_KINDS, parse_scene
from scanline.scene.spec import ObjectSpec
from tests.scene_text import camera, scene_object

SCENE = camera(eye=[0, 1, 6], look_at=[0, 0, 0], width=8, height=8)


def test_entries_are_keyed_by_their_names_in_the_scene_format_order():
    assert list(PRIMITIVES) == ["sphere", "cylinder", "cone", "cube", "plane"]
    assert all(isinstance(p, Primitive) and p.name == name for name, p in PRIMITIVES.items())
    assert PRIMITIVE_KINDS == tuple(PRIMITIVES)


def test_curved_primitives_are_the_tessellated_ones():
    assert {name for name, p in PRIMITIVES.items() if p.curved} == {"sphere", "cylinder", "cone"}


@pytest.mark.parametrize("name", list(PRIMITIVES))
def test_parameters_are_the_builders_keywords_and_defaults(name):
    p = PRIMITIVES[name]
    signature = inspect.signature(p.build).parameters
    assert p.parameters == {key: signature[key].default for key in signature}


@pytest.mark.parametrize("name", list(PRIMITIVES))
def test_counts_are_those_of_the_built_mesh(name):
    p = PRIMITIVES[name]
    for params in (p.parameters, {key: value + 3 for key, value in p.parameters.items()}):
        mesh = p.build(**params)
        assert p.counts(params) == (len(mesh.points), mesh.face_count, len(mesh.face_vertices))


@pytest.mark.parametrize("name", list(PRIMITIVES))
def test_every_parameter_is_an_object_key_with_the_registry_default(name):
    for key, default in PRIMITIVES[name].parameters.items():
        assert ObjectSpec.model_fields[key].default == default


def test_a_scene_object_gets_the_registry_defaults():
    text = SCENE + "".join(scene_object(primitive=name) for name in PRIMITIVES)
    scene = parse_scene(text)
    for o, (name, p) in zip(scene.objects, PRIMITIVES.items(), strict=True):
        assert o.primitive == {"kind": name, **p.parameters}
        assert o.mesh.face_count == p.counts(p.parameters)[1]


def test_the_scene_budget_counts_each_primitive_once(monkeypatch):
    calls = []
    cube = PRIMITIVES["cube"]

    def counting(params):
        calls.append(params)
        return cube.counts(params)

    monkeypatch.setitem(PRIMITIVES, "cube", dataclasses.replace(cube, counts=counting))
    parse_scene(SCENE + scene_object(primitive="cube"))
    assert calls == [{}]
