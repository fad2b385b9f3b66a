"""``crosscheck export`` (crosscheck/export.py): the XML and PLY files render as the scene dict
they are written from, that dict is the crosscheck's own reference, Mitsuba's ``mitsuba``
executable renders a ``--builtin`` file as is, the built-in equivalents are exact where the
module docstring says so, bad input is one line and exit 2 with nothing written, and a scene
exported then imported (``scanline.load_scene("scene.xml")``) renders as the original.

Tolerance model: every render here is deterministic (one centred ray per pixel, one light, a
fixed seed), so two renders of one scene agree to float32 rounding. Reading the scene back from
XML adds two roundings: a PLY mesh's normals are renormalised in float32 on loading (1e-5 on
values up to 1), and a transform read from XML has its inverse computed in double instead of
float32, which moves an analytic shape's silhouette by a rounding step (a few edge pixels).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from crosscheck_testing import ROOT

from tests.conftest import unavailable
from tests.scene_text import camera, light, scene_object, write_scene

#: float32 rounding of a PLY's normals on loading (see the module docstring).
MESH_TOLERANCE = 1e-5
#: An analytic shape read back from XML: pixels off by more than MESH_TOLERANCE, at most.
EDGE_FRACTION = 0.01

SHINY = {"ka": [0.1, 0.1, 0.1], "kd": [0.6, 0.3, 0.2], "ks": [0.4, 0.4, 0.4], "n": 20.0}
MATTE = {"ka": [0.05, 0.08, 0.1], "kd": [0.2, 0.5, 0.7], "ks": 0.0, "n": 1.0}


def _scene(tmp_path: Path, *, material=SHINY, lights: str = "", background=(0.02, 0.02, 0.03)) -> Path:
    """A sphere, a cube and an open plane (a mirrored one: its faces rewound) under the given lights."""
    text = camera(eye=[0.5, 1.5, 5.0], look_at=[0.0, 0.0, 0.0], fov=40.0, width=40, height=32,
                  background=list(background))  # fmt: skip
    text += scene_object(name="ball", primitive="sphere", slices=16, stacks=8, translate=[-0.8, 0.2, 0.0],
                         material=material)  # fmt: skip
    text += scene_object(name="box", primitive="cube", scale=0.8, rotate={"y": 25.0}, translate=[0.8, 0.0, 0.0],
                         shading="flat", material=material)  # fmt: skip
    text += scene_object(name="floor", primitive="plane", type="open", scale=[4.0, 1.0, -3.0],
                         translate=[0.0, -0.6, 0.0], material=material)  # fmt: skip
    text += light("ambient", intensity=0.5)
    text += lights or light("point", position=[2.0, 3.0, 3.0], intensity=9.0, attenuation=[0.0, 0.0, 1.0])
    return write_scene(tmp_path, text)


SPOTS = (
    light("point", position=[2.0, 3.0, 3.0], intensity=3.0, attenuation=[0.2, 0.5, 0.0])
    + light("spot", position=[-2.0, 3.0, 2.0], direction=[0.5, -0.8, -0.5], intensity=6.0,
            attenuation=[0.0, 1.0, 0.0], exponent=4.0, cutoff=35.0, flaps={"y": [-0.55, 10.0]})
    + light("directional", direction=[0.0, -1.0, -0.3], intensity=0.4)
)  # fmt: skip


def _render_dict(mi, d) -> np.ndarray:
    from crosscheck import export as ex

    return np.array(mi.render(mi.load_dict(ex.loadable(d)), seed=0), dtype=np.float32)[..., :3]


def _render_file(mi, path: Path) -> np.ndarray:
    return np.array(mi.render(mi.load_file(str(path)), seed=0), dtype=np.float32)[..., :3]


def _export(tmp_path, scene_path, **kwargs):
    from crosscheck import export as ex
    from scanline.scene import load_scene

    out = tmp_path / "export"
    paths = ex.export_scene(scene_path, out, **kwargs)
    return paths, ex.export_dict(load_scene(scene_path), **kwargs)


@pytest.mark.parametrize("plugin_set", ["plugins", "builtin"])
@pytest.mark.parametrize(
    ("reference", "technique"),
    [("same-mesh", "phong"), ("same-mesh", None), ("true-surface", None), ("exact-shadows", "phong")],
)
def test_written_xml_renders_as_the_dict_it_is_written_from(mitsuba, tmp_path, plugin_set, reference, technique):
    scene = _scene(tmp_path, lights=SPOTS if plugin_set == "plugins" else "")
    paths, export = _export(tmp_path, scene, reference=reference, technique=technique, plugin_set=plugin_set)
    from_dict = _render_dict(mitsuba, export.scene_dict)
    from_file = _render_file(mitsuba, paths["xml"])
    assert from_dict.shape == (32, 40, 3) and from_dict.max() > 0.05  # something lit
    off = np.abs(from_file - from_dict).max(axis=2) > MESH_TOLERANCE
    if reference != "true-surface":
        assert not off.any(), np.abs(from_file - from_dict).max()
    else:  # analytic shapes: the transform's inverse rounds otherwise (module docstring)
        assert off.mean() <= EDGE_FRACTION, off.mean()
    meshes = sorted(p.name for p in (paths["xml"].parent / "meshes").glob("*.ply"))
    expected = (
        ["object_000.ply", "object_001.ply", "object_002.ply"] if reference != "true-surface" else ["object_001.ply"]
    )
    assert meshes == expected  # true surface: only the cube stays a mesh


@pytest.mark.parametrize("reference", ["same-mesh", "true-surface", "exact-shadows"])
def test_the_exported_dict_is_the_crosscheck_reference(mitsuba, tmp_path, reference):
    """One converter: the plugins export renders exactly what the crosscheck compares against."""
    from crosscheck import to_mitsuba as tm
    from scanline.scene import load_scene

    scene_path = _scene(tmp_path, lights=SPOTS)
    _, export = _export(tmp_path, scene_path, reference=reference, technique="gouraud")
    reference_image = tm.render(tm.mitsuba_scene(load_scene(scene_path), reference=reference, shading="gouraud"))
    np.testing.assert_array_equal(_render_dict(mitsuba, export.scene_dict), reference_image)


def test_builtin_file_has_only_builtin_plugins_and_says_each_deviation(mitsuba, tmp_path):
    paths, export = _export(tmp_path, _scene(tmp_path, lights=SPOTS), plugin_set="builtin")
    xml = paths["xml"].read_text()
    assert "thesis_" not in xml.replace("thesis_direct ->", "")  # only in the comment naming it
    types = set(re.findall(r'type="([a-z_]+)"', xml))
    assert types >= {"direct", "perspective", "point", "spot", "directional", "blendbsdf", "diffuse", "roughconductor",
                     "twosided", "area", "ply"}  # fmt: skip
    comments = re.findall(r"<!-- (.*?) -->", xml)
    for needle in ("attenuation 1/(0.2 + 0.5 d + 0 d^2)", "flaps", "spot cos^4 inside a Warn cone of 35 deg",
                   "Beckmann roughconductor", "background", "twosided", "irradiance times pi", "shadow rays"):  # fmt: skip
        assert any(needle in c for c in comments), needle
    assert set(export.deviations) <= set(c for c in comments)
    plugins_xml = _export(tmp_path / "p", _scene(tmp_path), plugin_set="plugins")[0]["xml"].read_text()
    assert "thesis_direct" in plugins_xml and "crosscheck render-xml" in plugins_xml


def test_builtin_equivalents_are_exact_for_diffuse_surfaces_and_inverse_square(mitsuba, tmp_path):
    """The table's exact rows: ``diffuse`` with the light times pi, inverse square, ambient as emission.

    One convex object, so that the shadow rays of the built-in ``direct`` (the thesis reference
    casts none) find nothing in the way where ``N.L > 0``.
    """
    text = camera(eye=[0.5, 1.5, 5.0], look_at=[0.0, 0.0, 0.0], fov=30.0, width=40, height=32)
    text += scene_object(name="ball", primitive="sphere", slices=16, stacks=8, material=MATTE)
    text += light("ambient", intensity=0.5)
    text += light("point", position=[2.0, 3.0, 3.0], intensity=9.0, attenuation=[0.0, 0.0, 1.0])
    scene_path = write_scene(tmp_path, text)
    _, thesis = _export(tmp_path, scene_path, technique="phong")
    _, builtin = _export(tmp_path / "b", scene_path, technique="phong", plugin_set="builtin")
    a, b = _render_dict(mitsuba, thesis.scene_dict), _render_dict(mitsuba, builtin.scene_dict)
    assert a.max() > 0.05 and (a == 0).all(axis=2).mean() > 0.2  # lit, with background around
    np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-5)  # float32 rounding only


def test_mitsuba_executable_renders_the_builtin_file_as_is(mitsuba, tmp_path):
    from scanline.image_io import read_image

    executable = shutil.which("mitsuba", path=str(Path(sys.executable).parent)) or shutil.which("mitsuba")
    if executable is None:
        unavailable("Mitsuba's mitsuba executable is not installed (pip install mitsuba puts it beside python)")
    paths, export = _export(tmp_path, _scene(tmp_path), plugin_set="builtin")
    image = tmp_path / "mitsuba.exr"
    result = subprocess.run(
        [executable, "-m", "llvm_ad_rgb", "-o", str(image), str(paths["xml"])],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    pixels, _ = read_image(image)
    np.testing.assert_allclose(pixels[..., :3], _render_dict(mitsuba, export.scene_dict), atol=MESH_TOLERANCE)


def test_render_xml_command_writes_the_reference_image(mitsuba, tmp_path):
    from scanline.image_io import read_image

    scene_path = _scene(tmp_path, lights=SPOTS)
    out = tmp_path / "xml"
    result = _cli("export", scene_path, "-o", out, "--technique", "flat")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str((out / "scene.xml").resolve())
    image = tmp_path / "render.exr"
    result = _cli("render-xml", out / "scene.xml", "-o", image)
    assert result.returncode == 0, result.stderr
    _, export = _export(tmp_path, scene_path, technique="flat")
    pixels, _ = read_image(image)
    np.testing.assert_allclose(pixels[..., :3], _render_dict(mitsuba, export.scene_dict), atol=MESH_TOLERANCE)


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "crosscheck.cli", *map(str, args)],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("make_args", "needle"),
    [
        (lambda d, s: ["export", d / "missing.toml", "-o", d / "out"], "missing.toml: scene file not found"),
        (lambda d, s: ["export", s, "-o", d / "no" / "out"], "expected an existing folder"),
        (lambda d, s: ["export", s, "-o", s], "expected a folder, got a file"),
        (lambda d, s: ["export", s, "-o", d / "out", "--technique", "wire"], "--technique: invalid choice"),
        (lambda d, s: ["export", s, "-o", d / "out", "--plugins", "--builtin"], "not allowed with argument"),
        (lambda d, s: ["export", d / "mesh.toml", "-o", d / "out", "--reference", "true-surface"],
         "--reference: expected primitives only for true-surface"),
        (lambda d, s: ["export", d / "bad.toml", "-o", d / "out"], "bad.toml"),
        (lambda d, s: ["render-xml", d / "broken.xml", "-o", d / "out.exr"], "broken.xml: expected a Mitsuba 3 scene"),
        (lambda d, s: ["render-xml", d / "missing.xml", "-o", d / "out.exr"], "missing.xml: scene file not found"),
        (lambda d, s: ["render-xml", d / "broken.xml", "-o", d / "out.jpg"], "expected a path ending in .exr or .png"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_exit_2_and_writes_nothing(mitsuba, tmp_path, make_args, needle):
    scene = _scene(tmp_path)
    (tmp_path / "mesh.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    write_scene(tmp_path, camera(eye=[0, 0, 3], look_at=[0, 0, 0], width=8, height=8)
                + scene_object(name="tri", mesh="mesh.obj"), "mesh.toml")  # fmt: skip
    write_scene(tmp_path, "[camera]\neye = [0, 0, 3]\nfov = -4\n", "bad.toml")
    (tmp_path / "broken.xml").write_text('<scene version="3.0.0"><shape type="nonesuch"/></scene>')
    before = sorted(p.name for p in tmp_path.iterdir())
    result = _cli(*make_args(tmp_path, scene))
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and re.match(r"crosscheck( export)?: error: ", lines[0]), result.stderr
    assert needle in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_export_replaces_files_atomically_and_leaves_no_temporaries(mitsuba, tmp_path):
    scene = _scene(tmp_path)
    paths, _ = _export(tmp_path, scene)
    first = paths["object_000"].read_bytes()
    paths, _ = _export(tmp_path, scene, technique="flat")
    assert paths["object_000"].read_bytes() != first  # the sphere's flat normals, in the same file
    names = sorted(p.name for p in (tmp_path / "export").rglob("*"))
    assert names == ["meshes", "object_000.ply", "object_001.ply", "object_002.ply", "scene.xml"]


def test_round_trip_export_then_import_renders_as_the_original(mitsuba, tmp_path):
    """A scene exported (``--builtin``) and read back by ``scanline.load_scene`` renders as the original.

    Flat-faced objects under Phong shading (the cube, the floor: one normal a face, so the
    triangles the export writes shade as the polygons they split), a matte material and an
    inverse-square point light: the elements whose built-in equivalents are exact and that
    the importer maps back exactly (Mitsuba's ``diffuse`` and ``point``, the factor pi). No
    ambient light: the export's ambient is an ``area`` emitter on each shape, which the importer
    reads as point lights on the emitter, not as ``ka * Ia``.
    """
    import scanline

    text = camera(eye=[0.5, 1.5, 5.0], look_at=[0.0, 0.0, 0.0], fov=40.0, width=40, height=32)
    text += scene_object(name="box", primitive="cube", scale=0.8, rotate={"y": 25.0}, shading="phong", material=MATTE)
    text += scene_object(name="floor", primitive="plane", scale=[4.0, 1.0, 3.0], translate=[0.0, -0.6, 0.0],
                         shading="phong", material=MATTE)  # fmt: skip
    text += light("point", position=[2.0, 3.0, 3.0], intensity=9.0, attenuation=[0.0, 0.0, 1.0])
    scene_path = write_scene(tmp_path, text)
    paths, _ = _export(tmp_path, scene_path, plugin_set="builtin")
    imported = scanline.load_scene(paths["xml"])
    original = scanline.render(scanline.load_scene(scene_path)).rgb
    again = scanline.render(imported).rgb
    assert original.max() > 0.05 and (original == 0).all(axis=2).any()  # lit, with background
    np.testing.assert_allclose(again, original, atol=1e-5)  # float32 rounding of the PLY's positions
