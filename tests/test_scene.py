"""Scene files: what loads, what it turns into, and the exact key path of every mistake."""

from __future__ import annotations

import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from scanline.errors import InputError
from scanline.primitives import PRIMITIVES, cone, cube, cylinder, plane, sphere
from scanline.scene import (
    MAX_SCENE_BYTES,
    load_scene,
    parse_scene,
    world_from_model,
)
from scanline.scene import spec as spec_module  # the scene limits are read where the validators check them

DATA = Path(__file__).parent / "data"

BASE = """
[camera]
eye = [0, 1, 6]
look_at = [0, 0, 0]
width = 64
height = 48

[materials.red]
kd = [0.8, 0.1, 0.1]
ks = 0.3
n = 40

[[objects]]
name = "ball"
primitive = "sphere"
material = "red"

[[objects]]
primitive = "cube"
scale = [1, 2, 3]
rotate = {y = 30, x = 10}
translate = [1, 0, 0]
shading = "flat"
material = { kd = 0.5, ks = [0.1, 0.2, 0.3], n = 20 }

[[objects]]
points = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
faces = [[0, 1, 2, 3]]
type = "open"
material = { kd = [0.2, 0.3, 0.4] }

[[lights]]
type = "ambient"
intensity = 0.1

[[lights]]
type = "point"
position = [2, 3, 4]

[[lights]]
type = "directional"
direction = [0, -2, 0]
intensity = [1, 0.9, 0.8]

[[lights]]
type = "spot"
position = [0, 5, 0]
direction = [0, -1, 0]
exponent = 5
cutoff = 30
flaps = { x = [-1, 1] }
"""


def rejected(text: str) -> InputError:
    with pytest.raises(InputError) as caught:
        parse_scene(text, source="s.toml", base=DATA)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith("s.toml: ")
    return caught.value


def apply(m: np.ndarray, p) -> np.ndarray:
    return (m @ np.append(np.asarray(p, dtype=np.float64), 1.0))[:3]


# --- what a valid scene becomes --------------------------------------------------------------


def test_base_scene_loads_with_every_value_and_default():
    s = parse_scene(BASE, source="s.toml")
    cam = s.camera
    np.testing.assert_array_equal(cam.eye, [0, 1, 6])
    np.testing.assert_array_equal(cam.up, [0, 1, 0])
    assert (cam.width_px, cam.height_px, cam.projection, cam.fov_deg) == (64, 48, "perspective", 40)
    assert cam.near == 1e-3 and cam.view_height == 2.0
    np.testing.assert_array_equal(cam.background_linear, [0, 0, 0])
    ball, box, quad = s.objects
    assert ball.name == "ball" and box.name == "object 1"
    assert ball.primitive == {"kind": "sphere", "slices": 38, "stacks": 20}
    assert ball.mesh.face_count == 760 and box.mesh.face_count == 6 and quad.mesh.face_count == 1
    assert quad.primitive is None and not quad.closed and ball.closed
    assert (ball.shading, box.shading, ball.crease_angle_deg) == ("phong", "flat", 60.0)
    np.testing.assert_array_equal(ball.material.kd, [0.8, 0.1, 0.1])
    np.testing.assert_array_equal(ball.material.ks, [0.3, 0.3, 0.3])
    np.testing.assert_array_equal(ball.material.ka, [0.1, 0.1, 0.1])  # default
    assert ball.material.name == "red" and ball.material.n == 40
    np.testing.assert_array_equal(box.material.ks, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(quad.material.kt, [0, 0, 0])
    ambient, point, sun, spot = s.lights
    assert [light.kind for light in s.lights] == ["ambient", "point", "directional", "spot"]
    np.testing.assert_array_equal(ambient.intensity, [0.1] * 3)
    np.testing.assert_array_equal(point.attenuation, [0, 1, 0])  # the thesis' 1/(k d), k = 1
    np.testing.assert_array_equal(point.position, [2, 3, 4])
    np.testing.assert_array_equal(sun.direction, [0, -1, 0])  # normalised
    np.testing.assert_array_equal(sun.intensity, [1, 0.9, 0.8])
    assert spot.exponent == 5 and spot.cutoff_deg == 30
    np.testing.assert_array_equal(spot.attenuation, [0, 1, 0])
    np.testing.assert_array_equal(spot.flaps, [[-1, 1], [-np.inf, np.inf], [-np.inf, np.inf]])
    assert spot.has_flaps and not point.has_flaps
    assert s.specular == "blinn" and s.path == Path("s.toml")
    assert s.face_count == 767


def test_named_material_is_shared_by_every_object_using_it():
    text = BASE.replace('primitive = "cube"', 'primitive = "cube"\nmaterial = "red"', 1)
    text = text.replace("material = { kd = 0.5, ks = [0.1, 0.2, 0.3], n = 20 }\n", "")
    s = parse_scene(text)
    assert s.objects[0].material is s.objects[1].material


def test_parallel_camera_and_render_table():
    text = BASE.replace("width = 64", 'projection = "parallel"\nview_height = 3.5\nwidth = 64')
    s = parse_scene(text + '\n[render]\nspecular = "phong"\n')
    assert s.camera.projection == "parallel" and s.camera.view_height == 3.5
    assert s.specular == "phong"


def test_a_scene_may_be_empty_of_objects_and_lights():
    s = parse_scene("[camera]\neye = [0, 0, 1]\nlook_at = [0, 0, 0]\n")
    assert s.objects == () and s.lights == ()


# --- transforms ---------------------------------------------------------------------------------


def test_scale_then_rotate_then_translate():
    m = world_from_model((2, 3, 4), (0, 0, 90), (10, 20, 30))
    # scale (1, 1, 1) -> (2, 3, 4); 90 degrees about z takes x to y -> (-3, 2, 4); translate
    np.testing.assert_allclose(apply(m, (1, 1, 1)), (7, 22, 34), atol=1e-12)


def test_rotations_are_right_handed():
    np.testing.assert_allclose(apply(world_from_model(1, (90, 0, 0), 0), (0, 1, 0)), (0, 0, 1), atol=1e-12)
    np.testing.assert_allclose(apply(world_from_model(1, (0, 90, 0), 0), (0, 0, 1)), (1, 0, 0), atol=1e-12)
    np.testing.assert_allclose(apply(world_from_model(1, (0, 0, 90), 0), (1, 0, 0)), (0, 1, 0), atol=1e-12)


def test_rotate_array_applies_x_then_y_then_z():
    s = parse_scene(BASE.replace("rotate = {y = 30, x = 10}", "rotate = [90, 90, 0]"))
    # (0, 1, 0): about x by 90 -> (0, 0, 1); then about y by 90 -> (1, 0, 0)
    m = s.objects[1].world_from_model
    np.testing.assert_allclose(apply(m, (0, 1 / 2, 0)) - m[:3, 3], (1, 0, 0), atol=1e-12)


def test_rotate_table_applies_in_the_order_written():
    yx = parse_scene(BASE.replace("rotate = {y = 30, x = 10}", "rotate = {y = 90, x = 90}"))
    xy = parse_scene(BASE.replace("rotate = {y = 30, x = 10}", "rotate = {x = 90, y = 90}"))
    p = (0, 0.5, 0)  # scale (1, 2, 3) makes it (0, 1, 0)
    m_yx, m_xy = yx.objects[1].world_from_model, xy.objects[1].world_from_model
    # y first leaves (0, 1, 0) alone, then x takes it to (0, 0, 1)
    np.testing.assert_allclose(apply(m_yx, p) - m_yx[:3, 3], (0, 0, 1), atol=1e-12)
    np.testing.assert_allclose(apply(m_xy, p) - m_xy[:3, 3], (1, 0, 0), atol=1e-12)


def test_uniform_scale_and_scene_matrix():
    s = parse_scene(BASE.replace("scale = [1, 2, 3]", "scale = 2"))
    m = s.objects[1].world_from_model
    expected = world_from_model((2, 2, 2), {"y": 30, "x": 10}, (1, 0, 0))
    np.testing.assert_allclose(m, expected)
    assert math.isclose(abs(np.linalg.det(m[:3, :3])), 8.0)


# --- primitives ---------------------------------------------------------------------------------


def test_thesis_primitive_counts():
    assert sphere(38, 20).face_count == 760  # scene 1 of the thesis
    assert (cylinder(20).face_count, len(cylinder(20).points)) == (22, 40)  # scenes 2-5
    assert (cube().face_count, len(cube().points)) == (6, 8)
    assert (cone(20).face_count, len(cone(20).points)) == (21, 40)  # an apex point per side
    assert (plane(4).face_count, len(plane(4).points)) == (16, 25)


@pytest.mark.parametrize(
    "kind, params",
    [
        ("sphere", {"slices": 38, "stacks": 20}),
        ("sphere", {"slices": 3, "stacks": 2}),
        ("cylinder", {"sides": 7}),
        ("cone", {"sides": 5}),
        ("cube", {}),
        ("plane", {"divisions": 3}),
    ],
)
def test_primitive_counts_match_the_meshes(kind, params):
    mesh = PRIMITIVES[kind].build(**params)
    assert PRIMITIVES[kind].counts(params) == (
        len(mesh.points),
        mesh.face_count,
        len(mesh.face_vertices),
    )


@pytest.mark.parametrize(
    "lines, kind, faces",
    [
        ('primitive = "sphere"\nslices = 12\nstacks = 6', "sphere", 72),
        ('primitive = "cylinder"\nsides = 8', "cylinder", 10),
        ('primitive = "cone"\nsides = 8', "cone", 9),
        ('primitive = "plane"\ndivisions = 3', "plane", 9),
    ],
)
def test_primitive_parameters_reach_the_mesh(lines, kind, faces):
    s = parse_scene(BASE.replace('primitive = "sphere"', lines))
    assert s.objects[0].primitive["kind"] == kind and s.objects[0].mesh.face_count == faces


def test_inline_concave_polygon_is_kept_as_one_face():
    text = BASE.replace(
        "points = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]\nfaces = [[0, 1, 2, 3]]",
        "points = [[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0]]\nfaces = [[0, 1, 2, 3, 4, 5]]",
    )
    quad = parse_scene(text).objects[2]
    assert quad.mesh.face_count == 1 and quad.mesh.faces()[0].tolist() == [0, 1, 2, 3, 4, 5]


# --- mesh files -------------------------------------------------------------------------------


def _mesh_scene(mesh: str) -> str:
    return BASE.replace('primitive = "cube"', f'mesh = "{mesh}"')


@pytest.mark.parametrize("name", ["cube.obj", "cube-ascii.ply", "cube-le.ply", "cube-be.ply", "pyramid-vtvn.obj"])
def test_mesh_files_resolve_relative_to_the_scene_file(tmp_path, monkeypatch, name):
    (tmp_path / "scenes" / "meshes").mkdir(parents=True)
    shutil.copy(DATA / name, tmp_path / "scenes" / "meshes" / name)
    path = tmp_path / "scenes" / "scene.toml"
    path.write_text(_mesh_scene(f"meshes/{name}"))
    monkeypatch.chdir(tmp_path)  # not the scene's folder
    s = load_scene(Path("scenes/scene.toml"))
    assert s.objects[1].primitive is None
    assert s.objects[1].mesh.face_count == (5 if "pyramid" in name else 6)


def test_mesh_paths_may_be_absolute_or_climb(tmp_path):
    (tmp_path / "a").mkdir()
    shutil.copy(DATA / "cube.obj", tmp_path / "cube.obj")
    (tmp_path / "a" / "up.toml").write_text(_mesh_scene("../cube.obj"))
    (tmp_path / "a" / "abs.toml").write_text(_mesh_scene(str(tmp_path / "cube.obj")))
    assert load_scene(tmp_path / "a" / "up.toml").objects[1].mesh.face_count == 6
    assert load_scene(tmp_path / "a" / "abs.toml").objects[1].mesh.face_count == 6


def test_mesh_errors_name_the_mesh_file_and_where_in_it(tmp_path):
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    (tmp_path / "s.toml").write_text(_mesh_scene("bad.obj"))
    with pytest.raises(InputError) as caught:
        load_scene(tmp_path / "s.toml")
    assert caught.value.file == str(tmp_path / "bad.obj") and caught.value.key == "line 4"


@pytest.mark.parametrize(
    "mesh, expected",
    [
        ("missing.obj", "expected an existing mesh file"),
        ("", 'expected a file path, got ""'),
        ("a\\u0000b.obj", "expected a file path"),
        ("x" * 5000 + ".obj", "expected a string of at most 4096 characters"),
        ("x" * 300 + ".obj", "expected an existing mesh file"),  # a name too long for the OS
        ("../data", "data is not a regular file (a directory)"),
        ("cube.stl", "expected an existing mesh file"),
        ("../test_scene.py", "expected a mesh file ending in .obj or .ply"),
    ],
)
def test_bad_mesh_references(mesh, expected):
    error = rejected(_mesh_scene(mesh).replace("[camera]", "[camera]", 1))
    if "file path" in expected or "string" in expected:
        assert error.key == "objects[1].mesh"
    assert expected in error.expected, error


def test_mesh_faces_count_against_the_scene_budget(tmp_path, monkeypatch):
    monkeypatch.setattr(spec_module, "MAX_FACES", 760 + 6 + 1 + 5)
    shutil.copy(DATA / "cube.obj", tmp_path / "cube.obj")
    (tmp_path / "s.toml").write_text(_mesh_scene("cube.obj"))
    assert load_scene(tmp_path / "s.toml").face_count == 767
    monkeypatch.setattr(spec_module, "MAX_FACES", 760 + 1 + 5)
    with pytest.raises(InputError, match="expected at most 5 faces"):
        load_scene(tmp_path / "s.toml")


# --- every kind of mistake, with its exact key path -------------------------------------------

CAMERA = "eye = [0, 1, 6]"
KD = "kd = [0.2, 0.3, 0.4]"
CUBE = 'primitive = "cube"'
AMBIENT = 'type = "ambient"'
SPOT_DIR = "direction = [0, -1, 0]"

MISTAKES = [
    # (what it is, old text, new text, key path, part of the message)
    ("unknown top-level key", "[camera]", "colour = 1\n[camera]", "colour", "unknown key (expected one of: camera, materials, objects, lights, render)"),
    ("unknown camera key", "width = 64", "widht = 64", "camera.widht", "unknown key (expected one of: eye, look_at,"),
    ("unknown material key", KD, "kd = 0.5, kx = 1", "objects[2].material.kx", "unknown key (expected one of: ka, kd, ks, n, kt, transparency, kt_min, kt_max, kt_power)"),
    ("unknown light key", AMBIENT, AMBIENT + "\nposition = [0, 0, 0]", "lights[0].position", "unknown key (expected one of: type, intensity)"),
    ("unknown flap axis", "flaps = { x = [-1, 1] }", "flaps = { w = [-1, 1] }", "lights[3].flaps.w", "unknown key (expected one of: x, y, z)"),
    ("unknown rotate axis", "rotate = {y = 30, x = 10}", "rotate = {y = 30, w = 10}", "objects[1].rotate.w", 'unknown key (expected one of "x", "y" or "z")'),
    ("missing camera", "[camera]\neye = [0, 1, 6]\nlook_at = [0, 0, 0]\nwidth = 64\nheight = 48", "", "camera", "required key is missing"),
    ("missing eye", CAMERA, "", "camera.eye", "required key is missing"),
    ("missing light position", 'type = "point"\nposition = [2, 3, 4]', 'type = "point"', "lights[1].position", "required key is missing"),
    ("light without type", AMBIENT, "", "lights[0].type", 'required key is missing (expected one of "ambient", "point", "directional", "spot")'),
    ("unknown light type", AMBIENT, 'type = "sun"', "lights[0].type", 'expected one of "ambient", "point", "directional", "spot", got "sun"'),
    ("light type not a string", AMBIENT, "type = 3", "lights[0].type", "got 3"),
    ("string for a number", "width = 64", 'width = "64"', "camera.width", 'expected an integer in [1, 16384], got "64"'),
    ("float for an integer", "width = 64", "width = 64.0", "camera.width", "expected an integer in [1, 16384], got 64.0"),
    ("bool for an integer", "width = 64", "width = true", "camera.width", "got true"),
    ("bool for a number", "n = 40", "n = false", "materials.red.n", "expected a number in [0, 1e+06], got false"),
    ("date for a number", "n = 40", "n = 1979-05-27", "materials.red.n", "got a date/time (1979-05-27)"),
    ("negative resolution", "width = 64", "width = -64", "camera.width", "expected an integer in [1, 16384], got -64"),
    ("zero resolution", "height = 48", "height = 0", "camera.height", "got 0"),
    ("absurd resolution", "width = 64", "width = 100000", "camera.width", "got 100000"),
    ("huge integer", "width = 64", "width = 123456789012345678901234567890123", "camera.width", "got an integer of 33 digits"),
    ("too many pixels", "width = 64\nheight = 48", "width = 16384\nheight = 8192", "camera.width", "expected width * height at most 67108864 pixels, got 16384 * 8192"),
    ("nan in a vector", KD, "kd = [0.2, nan, 0.4]", "objects[2].material.kd[1]", "expected a finite number (a number in [0, 1e+09]), got nan"),
    ("inf in a vector", CAMERA, "eye = [0, inf, 6]", "camera.eye[1]", "got inf"),
    ("-inf scalar", "n = 40", "n = -inf", "materials.red.n", "got -inf"),
    ("nan scalar colour", KD, "kd = nan", "objects[2].material.kd", "expected a finite number"),
    ("huge coordinate", CAMERA, "eye = [0, 1e300, 6]", "camera.eye[1]", "expected a number in [-1e+09, 1e+09], got 1e+300"),
    ("negative colour", KD, "kd = [0.2, -0.3, 0.4]", "objects[2].material.kd[1]", "expected a number in [0, 1e+09], got -0.3"),
    ("kt above one", KD, "kt = [0.5, 1.5, 0]", "objects[2].material.kt[1]", "expected a number in [0, 1], got 1.5"),
    ("string colour", KD, 'kd = "red"', "objects[2].material.kd", 'expected a number or an array [r, g, b] of 3 numbers, got "red"'),
    ("short colour", KD, "kd = [0.2, 0.3]", "objects[2].material.kd", "expected an array of 3 numbers [r, g, b], got an array of 2"),
    ("long vector", CAMERA, "eye = [0, 1, 6, 1]", "camera.eye", "expected an array of 3 numbers, got an array of 4"),
    ("table for a vector", CAMERA, "eye = {x = 0}", "camera.eye", "expected an array of 3 numbers, got a table"),
    ("nested wrongly", KD, "kd = [[0.2], 0.3, 0.4]", "objects[2].material.kd[0]", "got an array of 1"),
    ("table for a table of tables", "[camera]", "camera = 5\n[x]", "camera", "expected a table, got 5"),
    ("fov out of range", "width = 64", "fov = 180\nwidth = 64", "camera.fov", "expected a number in (0, 180), got 180"),
    ("zero view height", "width = 64", "view_height = 0\nwidth = 64", "camera.view_height", "expected a number in [1e-09, 1e+09], got 0"),
    ("unknown projection", "width = 64", 'projection = "fisheye"\nwidth = 64', "camera.projection", 'expected one of "perspective" or "parallel", got "fisheye"'),
    ("eye at look_at", "look_at = [0, 0, 0]", "look_at = [0, 1, 6]", "camera.look_at", "expected look_at away from eye"),
    ("up along the view", CAMERA, "eye = [0, 6, 0]", "camera.up", "expected up not parallel to the view direction"),
    ("zero up", CAMERA, CAMERA + "\nup = [0, 0, 0]", "camera.up", "expected a direction of length at least 1e-12"),
    ("unknown primitive", CUBE, 'primitive = "torus"', "objects[1].primitive", 'expected one of "sphere", "cylinder", "cone", "cube" or "plane", got "torus"'),
    ("parameter of another primitive", CUBE, CUBE + "\nsides = 8", "objects[1].sides", 'unknown key for primitive "cube" (sides belongs to cylinder and cone)'),
    ("sphere slices too few", 'primitive = "sphere"', 'primitive = "sphere"\nslices = 2', "objects[0].slices", "expected an integer in [3, 4096], got 2"),
    ("two sources", CUBE, CUBE + '\nmesh = "cube.obj"', "objects[1]", "expected exactly one of primitive, mesh or points (with faces), got primitive and mesh"),
    ("no source", CUBE, "", "objects[1]", "got none"),
    ("faces without points", "points = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]", "", "objects[2].points", "required key is missing (faces need points)"),
    ("points without faces", "faces = [[0, 1, 2, 3]]", "", "objects[2].faces", "required key is missing (points need faces)"),
    ("face index out of range", "faces = [[0, 1, 2, 3]]", "faces = [[0, 1, 2], [0, 2, 4]]", "objects[2].faces[1][2]", "expected a point index in 0..3, got 4"),
    ("negative face index", "faces = [[0, 1, 2, 3]]", "faces = [[0, -1, 2]]", "objects[2].faces[0][1]", "expected a point index (an integer from 0), got -1"),
    ("face of two vertices", "faces = [[0, 1, 2, 3]]", "faces = [[0, 1, 2], [0, 1]]", "objects[2].faces[1]", "expected a face of at least 3 point indices, got 2"),
    ("fractional face index", "faces = [[0, 1, 2, 3]]", "faces = [[0, 1.5, 2]]", "objects[2].faces[0][1]", "got 1.5"),
    ("point of two numbers", "[1, 1, 0], [0, 1, 0]]", "[1, 1], [0, 1, 0]]", "objects[2].points[2]", "expected an array of 3 numbers, got an array of 2"),
    ("zero scale", "scale = [1, 2, 3]", "scale = [1, 0, 3]", "objects[1].scale[1]", "expected a non-zero scale factor, got 0"),
    ("zero uniform scale", "scale = [1, 2, 3]", "scale = 0", "objects[1].scale", "expected a non-zero scale factor, got 0"),
    ("string scale", "scale = [1, 2, 3]", 'scale = "big"', "objects[1].scale", "expected a number or an array [sx, sy, sz] of 3 numbers"),
    ("nan rotation", "rotate = {y = 30, x = 10}", "rotate = {y = nan}", "objects[1].rotate.y", "expected a finite number"),
    ("rotation of two angles", "rotate = {y = 30, x = 10}", "rotate = [30, 10]", "objects[1].rotate", "expected an array of 3 angles [x, y, z] in degrees, got an array of 2"),
    ("rotation a number", "rotate = {y = 30, x = 10}", "rotate = 30", "objects[1].rotate", "expected an array [x, y, z] of angles in degrees or a table"),
    ("unknown shading", 'shading = "flat"', 'shading = "smooth"', "objects[1].shading", 'expected one of "flat", "gouraud" or "phong", got "smooth"'),
    ("unknown object type", 'type = "open"', 'type = "solid"', "objects[2].type", 'expected one of "closed" or "open", got "solid"'),
    ("crease angle", 'shading = "flat"', "crease_angle = 200", "objects[1].crease_angle", "expected a number in [0, 180], got 200"),
    ("undefined material", 'material = "red"', 'material = "blue"', "objects[0].material", 'expected the name of a material in [materials] (red), got "blue"'),
    ("material a number", 'material = "red"', "material = 7", "objects[0].material", "expected the name of a material in [materials] or a table of ka, kd, ks, n, kt, got 7"),
    ("name a number", 'name = "ball"', "name = 1", "objects[0].name", "expected a string, got 1"),
    ("zero direction", "direction = [0, -2, 0]", "direction = [0, 0, 0]", "lights[2].direction", "expected a non-zero direction (length at least 1e-12)"),
    ("zero spot direction", SPOT_DIR, "direction = [0, 0, 0]", "lights[3].direction", "expected a non-zero direction"),
    ("zero attenuation", 'type = "point"', 'type = "point"\nattenuation = [0, 0, 0]', "lights[1].attenuation", "expected at least one of c0, c1, c2 to be 1e-09 or more"),
    ("negative attenuation", 'type = "point"', 'type = "point"\nattenuation = [0, -1, 0]', "lights[1].attenuation[1]", "expected a number in [0, 1e+09], got -1"),
    ("cutoff out of range", "cutoff = 30", "cutoff = 181", "lights[3].cutoff", "expected a number in [0, 180], got 181"),
    ("negative exponent", "exponent = 5", "exponent = -5", "lights[3].exponent", "got -5"),
    ("flaps reversed", "flaps = { x = [-1, 1] }", "flaps = { x = [1, -1] }", "lights[3].flaps.x", "expected [min, max] with min <= max, got [1, -1]"),
    ("flaps not a range", "flaps = { x = [-1, 1] }", "flaps = { x = [1] }", "lights[3].flaps.x", "expected an array of 2 numbers [min, max], got an array of 1"),
    ("negative intensity", "intensity = 0.1", "intensity = -0.1", "lights[0].intensity", "expected a number in [0, 1e+09], got -0.1"),
    ("unknown specular", "[camera]", '[render]\nspecular = "cook-torrance"\n[camera]', "render.specular", 'expected one of "blinn" or "phong", got "cook-torrance"'),
    ("unknown render option", "[camera]", "[render]\nfog = true\n[camera]", "render.fog", "unknown key (expected one of: specular, interpolation, antialias, antialias_shading, shadows, transparent_casters, shadow_map)"),
    ("shadows not a technique", "[camera]", "[render]\nshadows = true\n[camera]", "render.shadows", 'expected one of "none", "volumes" or "map", got true'),
    ("negative shadow map", "[camera]", "[render]\nshadow_map = { resolution = -1 }\n[camera]", "render.shadow_map.resolution", "expected an integer in [16, 8192], got -1"),
    ("unknown shadow filter", "[camera]", '[render]\nshadow_map = { filter = "gauss" }\n[camera]', "render.shadow_map.filter", 'expected one of "none" or "pcf", got "gauss"'),
    ("too many faces", 'primitive = "sphere"', 'primitive = "sphere"\nslices = 4096\nstacks = 2048', "objects[0]", "expected primitives of at most 4194304 faces in all, got 8388608 with this one (use a mesh file for more)"),
    ("plane too fine", 'primitive = "sphere"', 'primitive = "plane"\ndivisions = 2048', "objects[0]", "expected at most 4194304 vertices (left of the scene limit), got 4198401"),
]  # fmt: skip


@pytest.mark.parametrize("old, new, key, expected", [m[1:] for m in MISTAKES], ids=[m[0] for m in MISTAKES])
def test_each_mistake_names_its_key_path(old, new, key, expected):
    assert old in BASE
    error = rejected(BASE.replace(old, new, 1))
    assert error.key == key, str(error)
    assert expected in error.expected, str(error)
    assert error.expected.startswith(("expected", "unknown key", "required key is missing"))


MINIMAL = "[camera]\neye = [0, 0, 1]\nlook_at = [0, 0, 0]\n"


@pytest.mark.parametrize(
    "text, key, expected",
    [
        ("objects = 3\n" + MINIMAL, "objects", "expected an array, got 3"),
        ("objects = [3]\n" + MINIMAL, "objects[0]", "expected a table, got 3"),
        ("lights = [1]\n" + MINIMAL, "lights[0]", "expected a table, got 1"),
        ("lights = {type = 'point'}\n" + MINIMAL, "lights", "expected an array, got a table"),
        ("materials = [1]\n" + MINIMAL, "materials", "expected a table, got an array of 1"),
        ("render = 'fast'\n" + MINIMAL, "render", 'expected a table, got "fast"'),
        (MINIMAL + "[materials]\nred = 0.5\n", "materials.red", "expected a table, got 0.5"),
        (
            MINIMAL + "[[lights]]\ntype = 'spot'\nposition = [0, 0, 0]\ndirection = [0, 0, 1]\nflaps = [1, 2]\n",
            "lights[0].flaps",
            "expected a table, got an array of 2",
        ),
    ],
)
def test_structural_mistakes(text, key, expected):
    error = rejected(text)
    assert (error.key, error.expected) == (key, expected)


def test_bad_toml_is_one_line_with_the_position():
    error = rejected(BASE.replace("width = 64", "width = = 64"))
    assert error.key == "" and error.expected.startswith("expected valid TOML (")
    assert "line 5" in error.expected


def test_deeply_nested_toml_is_rejected_not_a_crash():
    error = rejected("x = " + "[" * 20000 + "]" * 20000)
    assert "nested too deeply" in error.expected


def test_limits_on_objects_and_lights(monkeypatch):
    monkeypatch.setattr(spec_module, "MAX_LIGHTS", 3)
    assert rejected(BASE).key == "lights" and "expected at most 3 lights" in str(rejected(BASE))
    monkeypatch.setattr(spec_module, "MAX_OBJECTS", 2)
    assert rejected(BASE).key == "objects"


def test_primitives_share_one_face_cap(monkeypatch):
    monkeypatch.setattr(spec_module, "MAX_PRIMITIVE_FACES", 2**18)
    big = '[[objects]]\nprimitive = "sphere"\nslices = 512\nstacks = 511\n'  # 261 632 faces
    error = rejected(BASE + big)  # with BASE's sphere and cube, 262 398 faces
    assert error.key == "objects[3]"
    assert "expected primitives of at most 262144 faces in all, got 262398" in error.expected


def test_inline_meshes_count_against_the_face_budget(monkeypatch):
    monkeypatch.setattr(spec_module, "MAX_FACES", 1000)
    assert parse_scene(BASE).face_count == 767
    error = rejected(BASE + '[[objects]]\nprimitive = "sphere"\nslices = 20\nstacks = 12\n')
    assert error.key == "objects[3]" and "expected at most 233 faces" in error.expected


# --- files --------------------------------------------------------------------------------------


def test_load_scene_file_errors(tmp_path):
    def error(path):
        with pytest.raises(InputError) as caught:
            load_scene(path)
        assert caught.value.file == str(path) and "\n" not in str(caught.value)
        return caught.value.expected

    assert error(tmp_path / "none.toml") == "scene file not found"
    assert error(tmp_path) == "scene file is not a regular file (a directory)"
    (tmp_path / "latin1.toml").write_bytes(BASE.replace("ball", "bal\xe9").encode("latin-1"))
    assert error(tmp_path / "latin1.toml").startswith("expected a UTF-8 TOML file (invalid byte")
    (tmp_path / "big.toml").write_bytes(b"#" * (MAX_SCENE_BYTES + 1))
    assert error(tmp_path / "big.toml") == f"expected a scene file of at most {MAX_SCENE_BYTES} bytes"
    (tmp_path / "nul.toml").write_bytes(b"[camera]\0")
    assert error(tmp_path / "nul.toml").startswith("expected valid TOML")


def test_special_files_are_not_regular_files_and_are_never_opened(tmp_path):
    # issue 16 item 8: a FIFO (opening it would block), a device, a link to either
    os.mkfifo(tmp_path / "fifo.toml")
    os.mkfifo(tmp_path / "fifo.obj")
    (tmp_path / "null.toml").symlink_to(os.devnull)
    (tmp_path / "null.ply").symlink_to(os.devnull)
    for name, kind in (("fifo.toml", "a FIFO"), ("null.toml", "a character device")):
        with pytest.raises(InputError) as caught:
            load_scene(tmp_path / name)
        assert caught.value.expected == f"scene file is not a regular file ({kind})"
    for mesh, kind in (("fifo.obj", "a FIFO"), ("null.ply", "a character device")):
        path = tmp_path / "m.toml"
        path.write_text(BASE.replace('primitive = "sphere"', f'mesh = "{mesh}"'))
        with pytest.raises(InputError) as caught:
            load_scene(path)
        assert caught.value.expected == f"expected an existing mesh file, {tmp_path / mesh} is not a regular file ({kind})"


def test_empty_inline_mesh_is_refused():
    # issue 16 item 4: an object that renders nothing is a mistake
    error = rejected(BASE.replace('primitive = "sphere"', "points = []\nfaces = []"))
    assert str(error) == "s.toml: objects[0].faces: expected at least one face"


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_unreadable_scene_file(tmp_path):
    path = tmp_path / "locked.toml"
    path.write_text(BASE)
    path.chmod(0)
    with pytest.raises(InputError, match="cannot read scene file"):
        load_scene(path)


def test_utf8_bom_and_names_in_any_script(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + BASE.replace("ball", "bola \u00e9 \u7403").encode())
    assert load_scene(path).objects[0].name == "bola \u00e9 \u7403"


def test_scene_files_have_no_output_paths():
    # nothing in a scene file may say where to write: the schema has no such key anywhere
    from scanline.scene import scene_json_schema

    text = str(scene_json_schema()).lower()
    for word in ("output", "out_path", "write", "save"):
        assert f"'{word}" not in text


def test_committed_json_schema_is_current():
    from scanline.schema import DEFAULT_PATH, schema_text

    assert DEFAULT_PATH.read_text(encoding="utf-8") == schema_text(), (
        "docs/scene-schema.json is out of date: run python -m scanline.schema"
    )


# --- the documentation's examples -----------------------------------------------------------


def _doc_examples() -> list[str]:
    text = (Path(__file__).parent.parent / "docs" / "scene-format.md").read_text(encoding="utf-8")
    return re.findall(r"```toml\n(.*?)```", text, flags=re.S)


def test_the_documentation_has_an_example_per_feature():
    examples = "\n".join(_doc_examples())
    for feature in (
        'projection = "perspective"', 'projection = "parallel"', 'primitive = "sphere"',
        'primitive = "cylinder"', 'primitive = "cone"', 'primitive = "cube"',
        'primitive = "plane"', ".obj", ".ply", "faces = [[0, 1, 2, 3, 4, 5]]",
        "[materials.", 'type = "ambient"', 'type = "point"', 'type = "directional"',
        'type = "spot"', "exponent =", "cutoff =", "flaps =", 'specular = "phong"',
        "rotate = {", "rotate = [", 'shading = "gouraud"', 'type = "open"',
        'shadows = "volumes"', 'shadows = "map"', 'transparent_casters = "silhouette"', "shadow_map = {",
        "pcf_taps =", "casts_shadows = false", "receives_shadows = false", "shadows = false",
    ):  # fmt: skip
        assert feature in examples, feature


DOC_EXAMPLES = Path(__file__).parent.parent / "docs" / "examples"  # the meshes the examples name


@pytest.mark.parametrize("index", range(len(_doc_examples())))
def test_each_documentation_example_loads(index):
    scene = parse_scene(_doc_examples()[index], source="example.toml", base=DOC_EXAMPLES)
    assert scene.camera.width_px >= 1
    assert scene.objects, "every example shows at least one object"


@pytest.mark.parametrize("index", range(len(_doc_examples())))
def test_each_documentation_example_renders_something_lit(index):
    # issue 16 item 12: seven examples had no light and rendered black
    from scanline import RenderOptions, render
    from scanline.scene_warnings import scene_warnings

    scene = parse_scene(_doc_examples()[index], source="example.toml", base=DOC_EXAMPLES)
    assert scene_warnings(scene) == ()
    rgb = render(scene, RenderOptions(width_px=96, height_px=72)).rgb
    lit = np.abs(rgb - scene.camera.background_linear).max(axis=-1) > 0.05  # differs from the background
    assert lit.mean() > 0.02, f"{lit.mean():.1%} of the pixels show an object"
    assert np.percentile(rgb[lit].max(axis=-1), 90) > 0.2, "the objects are dark"


def test_each_shadow_example_casts_a_shadow():
    """The examples of [render] shadows darken some pixels against the same scene without shadows."""
    from scanline import RenderOptions, render

    shadowed = [e for e in _doc_examples() if re.search(r'^shadows = "(volumes|map)"', e, flags=re.M)]
    assert len(shadowed) >= 3
    for example in shadowed:
        scene = parse_scene(example, source="example.toml", base=DOC_EXAMPLES)
        lit, shown = (render(scene, RenderOptions(width_px=96, height_px=72, shadows=s)).rgb for s in ("none", None))
        assert (lit - shown).max(axis=-1).max() > 0.1 and (shown <= lit + 1e-6).all(), scene.shadows


def test_the_mesh_example_is_a_file_of_the_repository():
    example = next(e for e in _doc_examples() if "meshes/torus.ply" in e)
    assert (DOC_EXAMPLES / "mesh.toml").read_text(encoding="utf-8").split("\n", 1)[1] == example
    load_scene(DOC_EXAMPLES / "mesh.toml")
