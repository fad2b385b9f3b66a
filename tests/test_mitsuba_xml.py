"""Mitsuba 3 XML scenes read as thesis scenes (``scanline/mitsuba_xml/``).

Mitsuba itself is the oracle wherever it can be: the same XML loaded by ``mi.load_file`` gives
the shapes' bounding boxes (transform order, each shape's canonical placement, the mesh files
it wrote or read) and the sensor's rays (field of view and its axis, the camera frame); the
serialized files written here are read back by Mitsuba before our reader is trusted with them.
The thesis-model numbers (``kd``, ``ks``, ``n``, light intensities) are checked against the
formulas of ``docs/mitsuba-xml.md``; the renders against Mitsuba are in
``crosscheck/test_crosscheck_xml_in.py``. Malformed files go through the real command line:
one line naming the file and the element, exit status 2.
"""

from __future__ import annotations

import math
import struct
import subprocess
import sys
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import scanline
from scanline.errors import InputError
from scanline.mitsuba_xml import AREA_SAMPLES, load_xml_scene, read_serialized, write_serialized
from scanline.mitsuba_xml.mapping import exponent_from_alpha, fresnel_diffuse_reflectance, fresnel_f0
from scanline.scene_warnings import scene_warnings
from tests.conftest import unavailable
from tests.mitsuba_scenes import (
    AGREEMENT_SCENES,
    dict_to_xml,
    uv_sphere,
    write_agreement_scene,
    write_obj,
    write_ply_by_mitsuba,
)

ROOT = Path(__file__).parent.parent

SENSOR = """
    <sensor type="perspective">
        <float name="fov" value="45"/>
        <transform name="to_world"><lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="32"/><integer name="height" value="24"/><rfilter type="box"/></film>
    </sensor>"""


def scene_xml(body: str, *, sensor: str = SENSOR) -> str:
    return f'<scene version="3.0.0">{sensor}\n{body}\n</scene>\n'


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def mi():
    """Mitsuba with the project's variant (``llvm_ad_rgb``, set by ``crosscheck.plugins``)."""
    try:
        import crosscheck.plugins as plugins

        plugins.register()
        return plugins.mi
    except Exception as error:  # an ImportError, or Mitsuba refusing the variant
        unavailable(f"Mitsuba 3 (llvm_ad_rgb) cannot run here: {type(error).__name__}: {error}")


def world_bounds(obj) -> tuple[np.ndarray, np.ndarray]:
    p = (obj.world_from_model[:3, :3] @ obj.mesh.points.T).T + obj.world_from_model[:3, 3]
    return p.min(axis=0), p.max(axis=0)


def mitsuba_bounds(mi, path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    scene = mi.load_file(str(path))
    out = []
    for shape in scene.shapes():
        box = shape.bbox()
        out.append((np.array(box.min, dtype=np.float64).ravel(), np.array(box.max, dtype=np.float64).ravel()))
    return out


# --- shapes and transforms against Mitsuba ------------------------------------------------------


def test_every_shape_lands_where_mitsuba_puts_it(mi, tmp_path):
    """Bounding boxes of all shape kinds and transform steps, ours against Mitsuba's own.

    Rotations are by right angles: Mitsuba bounds a placed shape by its transformed local box,
    which is tight only then.
    """
    points, triangles = uv_sphere(24, 12)
    points = points * [1.0, 0.5, 0.25] + [0.3, 0.0, 0.0]  # no symmetry a rotation could hide
    write_ply_by_mitsuba(tmp_path / "s.ply", points, triangles)
    write_obj(tmp_path / "s.obj", points, triangles)
    write_serialized(tmp_path / "s.serialized", [(points * 0.5, triangles), (points, triangles)])
    shapes = {
        "sphere": '<shape type="sphere"><point name="center" x="1" y="2" z="-1"/><float name="radius" value="0.5"/></shape>',
        "cube": '<shape type="cube"><transform name="to_world"><scale x="0.5" y="1" z="2"/><translate x="3"/></transform></shape>',
        "rectangle": '<shape type="rectangle"><transform name="to_world"><scale x="2" y="0.5"/><rotate x="1" angle="-90"/>'
        '<translate y="-1"/></transform></shape>',
        "disk": '<shape type="disk"><transform name="to_world"><rotate y="1" angle="90"/><translate z="2"/></transform></shape>',
        "cylinder": '<shape type="cylinder"><point name="p0" x="0" y="-1" z="0"/><point name="p1" x="0" y="1" z="0"/>'
        '<float name="radius" value="0.3"/></shape>',
        "ply": '<shape type="ply"><string name="filename" value="s.ply"/><transform name="to_world">'
        '<matrix value="1 0 0 0.5  0 0 -1 0  0 1 0 0  0 0 0 1"/><scale value="2"/></transform></shape>',
        "obj": '<shape type="obj"><string name="filename" value="s.obj"/><transform name="to_world">'
        '<rotate value="0, 1, 0" angle="90"/><rotate x="1" angle="-90"/><translate value="0, 0.5, 1"/></transform></shape>',
        "serialized": '<shape type="serialized"><string name="filename" value="s.serialized"/>'
        '<integer name="shape_index" value="1"/><transform name="to_world"><scale value="0.25"/></transform></shape>',
    }
    for kind, body in shapes.items():
        path = write(tmp_path, f"{kind}.xml", scene_xml(body))
        ((lo_ref, hi_ref),) = mitsuba_bounds(mi, path)
        (obj,) = load_xml_scene(path).objects
        lo, hi = world_bounds(obj)
        # the tessellated round shapes lie within the analytic ones: 64 sides reach cos(pi/64)
        tolerance = (
            2e-3 * max(1.0, float(np.abs(hi_ref - lo_ref).max())) if kind in ("sphere", "disk", "cylinder") else 1e-5
        )
        assert np.allclose(lo, lo_ref, atol=tolerance) and np.allclose(hi, hi_ref, atol=tolerance), (
            kind,
            lo,
            lo_ref,
            hi,
            hi_ref,
        )


def test_instances_of_a_shapegroup(mi, tmp_path):
    body = """
    <shape type="shapegroup" id="pair">
        <shape type="cube"><transform name="to_world"><scale value="0.2"/><translate x="-0.5"/></transform></shape>
        <shape type="sphere"><point name="center" x="0.5" y="0" z="0"/><float name="radius" value="0.25"/></shape>
    </shape>
    <shape type="instance"><ref id="pair"/><transform name="to_world"><translate y="1"/></transform></shape>
    <shape type="instance"><ref id="pair"/><transform name="to_world"><rotate z="1" angle="90"/><translate x="2"/></transform></shape>
    """
    path = write(tmp_path, "instances.xml", scene_xml(body))
    scene = load_xml_scene(path)
    assert [o.name for o in scene.objects][0].startswith("instance (line")
    assert len(scene.objects) == 4
    ours = [world_bounds(o) for o in scene.objects]
    lo = [np.minimum(ours[0][0], ours[1][0]), np.minimum(ours[2][0], ours[3][0])]
    hi = [np.maximum(ours[0][1], ours[1][1]), np.maximum(ours[2][1], ours[3][1])]
    for i, (lo_ref, hi_ref) in enumerate(mitsuba_bounds(mi, path)):
        assert np.allclose(lo[i], lo_ref, atol=2e-3) and np.allclose(hi[i], hi_ref, atol=2e-3)


@pytest.mark.parametrize(
    ("fov_axis", "width", "height"),
    [("x", 40, 30), ("y", 40, 30), ("diagonal", 40, 30), ("smaller", 30, 40), ("larger", 30, 40), (None, 50, 20)],
)
def test_camera_rays_match_mitsuba_sensor(mi, tmp_path, fov_axis, width, height):
    """The image corners' rays of our camera are those of Mitsuba's sensor."""
    axis = f'<string name="fov_axis" value="{fov_axis}"/>' if fov_axis else ""
    sensor = f"""
    <sensor type="perspective">
        <float name="fov" value="52"/>{axis}
        <transform name="to_world"><lookat origin="1, 2, 5" target="0, 0.5, 0" up="0.2, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="{width}"/><integer name="height" value="{height}"/></film>
    </sensor>"""
    path = write(tmp_path, "camera.xml", scene_xml("", sensor=sensor))
    cam = load_xml_scene(path).camera
    forward = (cam.look_at - cam.eye) / np.linalg.norm(cam.look_at - cam.eye)
    right = np.cross(forward, cam.up)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    t = math.tan(math.radians(cam.fov_deg) / 2)
    sensor_ = mi.load_file(str(path)).sensors()[0]
    for u, v in [(0.0, 0.0), (1.0, 1.0), (0.25, 0.8)]:
        ray, _ = sensor_.sample_ray(0.0, 0.5, mi.Point2f(u, v), mi.Point2f(0.5, 0.5))
        d_ref = np.array(ray.d, dtype=np.float64).ravel()
        d = forward + t * ((2 * u - 1) * width / height * right + (1 - 2 * v) * up)
        assert np.allclose(d / np.linalg.norm(d), d_ref, atol=1e-5), (u, v)
        offset = np.array(ray.o, dtype=np.float64).ravel() - cam.eye  # Mitsuba starts rays at the near plane
        assert np.linalg.norm(np.cross(offset, d_ref)) < 1e-5


def test_orthographic_view_height(tmp_path):
    sensor = """
    <sensor type="orthographic">
        <transform name="to_world"><scale x="3" y="3"/><lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="60"/><integer name="height" value="40"/><rfilter type="box"/></film>
    </sensor>"""
    cam = load_xml_scene(write(tmp_path, "o.xml", scene_xml("", sensor=sensor))).camera
    # Mitsuba's view spans [-1, 1] x [-1/aspect, 1/aspect], times the scale
    assert cam.projection == "parallel" and math.isclose(cam.view_height, 2 * 3 * 40 / 60)


# --- defaults, includes, references -------------------------------------------------------------


def test_defaults_parameters_and_escapes(tmp_path):
    body = """
    <default name="r" value="0.25"/>
    <default name="rho" value="0.1, 0.2, 0.3"/>
    <shape type="sphere" id="ball_$r"><float name="radius" value="$r"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="$rho"/></bsdf>
    </shape>"""
    path = write(tmp_path, "d.xml", scene_xml(body))
    (obj,) = load_xml_scene(path).objects
    assert obj.name == "ball_0.25" and math.isclose(obj.world_from_model[0, 0], 0.5)
    assert np.allclose(obj.material.kd, [0.1, 0.2, 0.3])
    (obj,) = load_xml_scene(path, parameters={"r": "2"}).objects  # the caller's value wins
    assert math.isclose(obj.world_from_model[0, 0], 4.0)
    escaped = write(tmp_path, "e.xml", scene_xml('<shape type="sphere" id="price\\$r"/>'))
    assert load_xml_scene(escaped).objects[0].name == "price$r"


def test_includes_and_forward_references(tmp_path):
    (tmp_path / "parts").mkdir()
    write(tmp_path / "parts", "materials.xml", '<scene version="3.0.0"><bsdf type="diffuse" id="grey">'
          '<rgb name="reflectance" value="0.4"/></bsdf><include filename="more.xml"/></scene>')  # fmt: skip
    write(tmp_path / "parts", "more.xml", '<scene version="3.0.0"><bsdf type="conductor" id="gold">'
          '<string name="material" value="Au"/></bsdf></scene>')  # fmt: skip
    body = """
    <shape type="cube"><ref id="gold"/></shape>
    <include filename="parts/materials.xml"/>
    <shape type="cube"><ref name="bsdf" id="grey"/></shape>
    <alias id="grey" as="stone"/>
    <shape type="cube"><ref id="stone"/></shape>"""
    scene = load_xml_scene(write(tmp_path, "main.xml", scene_xml(body)))
    gold, grey, stone = (o.material for o in scene.objects)
    assert np.allclose(grey.kd, 0.4) and np.allclose(stone.kd, 0.4)
    assert np.allclose(gold.kd, 0.0) and gold.ks[0] > gold.ks[2]


# --- the mapping's numbers ----------------------------------------------------------------------


def _one(tmp_path, body: str):
    scene = load_xml_scene(write(tmp_path, "one.xml", scene_xml(body)))
    return scene


def test_bsdfs_map_to_the_thesis_coefficients(tmp_path):
    def material(bsdf: str):
        return _one(tmp_path, f'<shape type="cube">{bsdf}</shape>').objects[0]

    diffuse = material('<bsdf type="diffuse"><rgb name="reflectance" value="0.3, 0.5, 0.7"/></bsdf>').material
    assert (
        np.allclose(diffuse.kd, [0.3, 0.5, 0.7]) and np.allclose(diffuse.ks, 0) and np.allclose(diffuse.ka, diffuse.kd)
    )
    rough = material('<bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0.5"/>'
                     '<float name="alpha" value="0.2"/></bsdf>').material  # fmt: skip
    eta = 1.49 / 1.000277
    f0 = fresnel_f0(eta)
    assert math.isclose(rough.n, 2 / 0.04 - 2)
    assert np.allclose(rough.ks, f0 * (rough.n + 2) / 8)
    smooth = material('<bsdf type="plastic"/>').material  # diffuse_reflectance 0.5 by default
    assert np.allclose(smooth.kd, 0.5 * (1 - f0) ** 2 / (eta**2 * (1 - fresnel_diffuse_reflectance(1 / eta))))
    assert 1.0 < smooth.kd[0] / 0.5 < 1.03  # Mitsuba's smooth plastic head-on: 1.7 % above rho
    assert rough.kd[0] < smooth.kd[0]  # a rough interface traps less light inside (head-on values: below)
    assert smooth.n == 1000.0 and np.allclose(smooth.ks, f0)
    metal = material('<bsdf type="roughconductor"><rgb name="eta" value="0.2"/><rgb name="k" value="3"/>'
                     '<float name="alpha" value="0.5"/></bsdf>').material  # fmt: skip
    f0_metal = (0.2 / 1.000277 - 1) ** 2 + (3 / 1.000277) ** 2
    f0_metal /= (0.2 / 1.000277 + 1) ** 2 + (3 / 1.000277) ** 2
    assert np.allclose(metal.kd, 0) and np.allclose(metal.ks, f0_metal * (exponent_from_alpha(0.5) + 2) / 8)
    two = material('<bsdf type="twosided"><bsdf type="diffuse"/></bsdf>')
    assert not two.closed and np.allclose(two.material.kd, 0.5)
    assert material('<bsdf type="diffuse"/>').closed
    glass = material('<bsdf type="dielectric"/>').material
    assert glass.transparent and np.allclose(glass.kt, 1 - fresnel_f0(1.5046 / 1.000277))
    mask = material('<bsdf type="mask"><float name="opacity" value="0.3"/><bsdf type="diffuse"/></bsdf>').material
    assert np.allclose(mask.kt, 0.7) and np.allclose(mask.kd, 0.5)
    srgb = material(
        '<bsdf type="diffuse"><texture type="srgb" name="reflectance"><vector name="color" x="1.5" y="0.2" z="0.1"/>'
        '<boolean name="unbounded" value="true"/></texture></bsdf>'
    ).material  # how the XML export writes a colour above 1
    assert np.allclose(srgb.kd, [1.5, 0.2, 0.1])
    default = _one(tmp_path, '<shape type="cube"/>').objects[0].material
    assert np.allclose(default.kd, 0.5)


def test_emitters_map_to_thesis_lights(tmp_path):
    body = """
    <shape type="cube"/>
    <emitter type="point"><point name="position" x="1" y="2" z="3"/><rgb name="intensity" value="10"/></emitter>
    <emitter type="spot"><transform name="to_world"><lookat origin="0, 4, 0" target="0, 0, 0" up="1, 0, 0"/></transform>
        <float name="cutoff_angle" value="30"/></emitter>
    <emitter type="directional"><vector name="direction" x="0" y="-2" z="0"/><rgb name="irradiance" value="2"/></emitter>
    <emitter type="constant"><rgb name="radiance" value="0.25"/></emitter>"""
    point, spot, sun, ambient = _one(tmp_path, body).lights
    assert point.kind == "point" and np.allclose(point.intensity, 10 / math.pi)
    assert np.allclose(point.position, [1, 2, 3]) and np.allclose(point.attenuation, [0, 0, 1])
    assert spot.kind == "spot" and np.allclose(spot.direction, [0, -1, 0]) and np.allclose(spot.position, [0, 4, 0])
    assert math.isclose(spot.cutoff_deg, (30 + 22.5) / 2) and spot.exponent == 0.0  # beam 3/4 of the cutoff
    assert (
        sun.kind == "directional" and np.allclose(sun.direction, [0, -1, 0]) and np.allclose(sun.intensity, 2 / math.pi)
    )
    assert ambient.kind == "ambient" and np.allclose(ambient.intensity, 0.25)
    assert np.allclose(_one(tmp_path, body).camera.background_linear, 0.25)  # the sky seen directly


def test_hide_emitters_hides_the_sky_and_the_glow(tmp_path):
    body = """
    <integrator type="direct"><boolean name="hide_emitters" value="{}"/></integrator>
    <shape type="sphere"><emitter type="area"><rgb name="radiance" value="3"/></emitter></shape>
    <emitter type="constant"><rgb name="radiance" value="0.5"/></emitter>"""
    shown, hidden = (_one(tmp_path, body.format(flag)) for flag in ("false", "true"))
    assert np.allclose(shown.camera.background_linear, 0.5) and np.allclose(hidden.camera.background_linear, 0)
    assert np.allclose(shown.objects[0].material.ka * shown.ambient, 0.5 * 0.5 + 3.0)
    assert np.allclose(hidden.objects[0].material.ka * hidden.ambient, 0.5 * 0.5)


def test_area_emitter_becomes_point_lights_on_its_surface(tmp_path):
    body = """
    <shape type="rectangle">
        <transform name="to_world"><scale x="0.5" y="0.25"/><rotate x="1" angle="90"/><translate y="2"/></transform>
        <emitter type="area"><rgb name="radiance" value="4"/></emitter>
    </shape>"""
    scene = _one(tmp_path, body)
    lights = [light for light in scene.lights if light.kind == "spot"]
    assert len(lights) == AREA_SAMPLES
    area = 1.0 * 0.5
    total = sum(light.intensity for light in lights)
    assert np.allclose(total, 4 * area / math.pi)  # L A / pi over the samples
    positions = np.array([light.position for light in lights])
    assert np.allclose(positions[:, 1], 2.0, atol=1e-5)
    assert np.all(np.abs(positions[:, 0]) <= 0.5) and np.all(np.abs(positions[:, 2]) <= 0.25)
    assert len(np.unique(np.round(positions, 6), axis=0)) == AREA_SAMPLES  # spread, not stacked
    for light in lights:  # rotate +90 about x takes the rectangle's +z normal to -y
        assert light.kind == "spot" and light.exponent == 1.0 and np.allclose(light.direction, [0, -1, 0])
    assert any("16 point lights" in line for line in scene.load_warnings)
    (glow,) = [light for light in scene.lights if light.kind == "ambient"]
    assert np.allclose(glow.intensity, 1.0) and np.allclose(scene.objects[0].material.ka, 4.0)


def test_an_emitter_never_sampled_only_glows(tmp_path):
    """``sampling_weight = 0`` (how the XML export writes an ambient term): no lights, the glow kept."""
    body = """
    <shape type="cube"><bsdf type="diffuse"/></shape>
    <shape type="sphere"><emitter type="area"><rgb name="radiance" value="0.05, 0.1, 0.2"/>
        <float name="sampling_weight" value="0"/></emitter></shape>
    <emitter type="constant"><rgb name="radiance" value="0.5, 0.5, 0"/></emitter>"""
    scene = _one(tmp_path, body)
    assert [light.kind for light in scene.lights] == ["ambient", "ambient"]
    assert np.allclose(scene.ambient, [0.5, 0.5, 1.0])  # a unit blue added where the sky had none
    cube, ball = (o.material for o in scene.objects)
    assert np.allclose(cube.ka * scene.ambient, [0.25, 0.25, 0.0])  # albedo 0.5 under the sky
    assert np.allclose(ball.ka * scene.ambient, [0.25 + 0.05, 0.25 + 0.1, 0.2])


def test_envmap_is_ambient_with_a_warning(tmp_path):
    import OpenImageIO as oiio

    pixels = np.full((8, 16, 3), 0.5, dtype=np.float32)
    out = oiio.ImageOutput.create(str(tmp_path / "sky.exr"))
    out.open(str(tmp_path / "sky.exr"), oiio.ImageSpec(16, 8, 3, oiio.FLOAT))
    out.write_image(pixels)
    out.close()
    scene = _one(tmp_path, '<shape type="cube"/><emitter type="envmap"><string name="filename" value="sky.exr"/>'
                           '<float name="scale" value="3"/></emitter>')  # fmt: skip
    (light,) = scene.lights
    assert light.kind == "ambient" and np.allclose(light.intensity, 1.5, atol=1e-6)
    assert any("envmap drawn as ambient light Ia = 1.5" in line for line in scene.load_warnings)


# --- what cannot be mapped: one warning each ------------------------------------------------------


def test_unmapped_elements_warn_once_each(tmp_path):
    body = """
    <integrator type="path"><integer name="max_depth" value="8"/></integrator>
    <shape type="cube"><float name="mystery" value="1"/><bsdf type="hair"/></shape>
    <shape type="bsplinecurve"><string name="filename" value="hair.txt"/></shape>
    <emitter type="projector"/>"""
    scene = _one(tmp_path, body)
    lines = scene_warnings(scene)
    expected = [
        "integrator 'path': only direct light",
        "BSDF 'hair' has no counterpart",
        "not mapped, ignored: mystery",
        "shape 'bsplinecurve' not rendered",
        "emitter 'projector' not rendered",
        "no direct light",  # scene_warnings' own line, after the loader's
    ]
    assert len(lines) == len(expected), lines
    for text, line in zip(expected, lines, strict=True):
        assert text in line, (text, lines)
    assert all(line.startswith("one.xml: line ") for line in lines[:-1])


def test_spectra(tmp_path):
    body = """
    <shape type="cube"><bsdf type="diffuse"><spectrum name="reflectance" value="400:0.2, 500:0.4, 600:0.6"/></bsdf></shape>
    <shape type="cube"><bsdf type="diffuse"><spectrum name="reflectance" value="0.25"/></bsdf></shape>
    <shape type="sphere"><emitter type="area">
        <spectrum type="blackbody" name="radiance"><float name="temperature" value="3000"/></spectrum>
    </emitter></shape>"""
    scene = _one(tmp_path, body)
    pairs, grey, _ = (o.material for o in scene.objects)
    assert np.allclose(pairs.kd, 0.4) and np.allclose(grey.kd, 0.25)
    lines = scene.load_warnings
    assert sum(x.startswith('one.xml: line 8 <spectrum name="reflectance">: wavelength:value') for x in lines) == 1
    assert sum("texture 'blackbody' not evaluated" in x for x in lines) == 1


def test_cornell_box_from_mitsubas_dictionary(mi, tmp_path):
    """``mi.cornell_box()`` written out as XML: its walls, boxes and light, read and rendered."""
    cbox = mi.cornell_box()
    path = write(tmp_path, "cbox.xml", dict_to_xml(cbox))
    scene = scanline.load_scene(path)
    names = [o.name for o in scene.objects]
    assert sorted(names) == sorted(
        ["light", "floor", "ceiling", "back", "green-wall", "red-wall", "small-box", "large-box"]
    )
    spots = [light for light in scene.lights if light.kind == "spot"]
    assert len(spots) == AREA_SAMPLES and len(scene.lights) == AREA_SAMPLES + 1
    # the lamp's glow: its radiance as its ambient term under a unit ambient light (the scene has none)
    assert np.allclose(scene.ambient, 1.0)
    lamp = scene.objects[names.index("light")].material
    assert np.allclose(lamp.ka, [18.387, 13.9873, 6.75357])
    assert np.allclose(scene.objects[names.index("floor")].material.ka, 0.0)
    red = scene.objects[names.index("red-wall")].material
    assert np.allclose(red.kd, [0.570068, 0.0430135, 0.0443706])
    assert (scene.camera.width_px, scene.camera.height_px) == (256, 256)
    assert math.isclose(scene.camera.fov_deg, 39.3077, rel_tol=1e-6)  # square image: "smaller" is either axis
    lines = scene.load_warnings
    assert any("reconstruction filter 'gaussian'" in line for line in lines)
    assert any("integrator 'path'" in line for line in lines)
    # Mitsuba agrees on where everything is (it merges the shapes that share a BSDF: the union)
    ours = np.array([world_bounds(o) for o in scene.objects])
    ref = np.array(mitsuba_bounds(mi, path))
    assert np.allclose(ours[:, 0].min(axis=0), ref[:, 0].min(axis=0), atol=1e-5)
    assert np.allclose(ours[:, 1].max(axis=0), ref[:, 1].max(axis=0), atol=1e-5)
    light = scene.objects[names.index("light")]
    assert any(np.allclose(world_bounds(light), box, atol=1e-5) for box in ref)
    out = tmp_path / "cbox.png"
    result = subprocess.run(
        [sys.executable, "-m", "scanline", "render", str(path), "-o", str(out), "--width", "64", "--height", "64"],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert out.is_file() and "scanline: warning: cbox.xml: line" in result.stderr


# --- serialized meshes --------------------------------------------------------------------------


@pytest.mark.parametrize("version", [3, 4])
def test_serialized_files_mitsuba_reads_and_we_read(mi, tmp_path, version):
    points, triangles = uv_sphere(12, 6)
    meshes = [(points, triangles), (points * [1, 2, 3] + 5, triangles[:10])]
    path = write_serialized(tmp_path / "two.serialized", meshes, version=version)
    for index, (p, t) in enumerate(meshes):
        mesh = read_serialized(path, shape_index=index)
        assert np.allclose(mesh.points, p.astype(np.float32)) and np.array_equal(mesh.face_vertices, t.ravel())
        xml = write(tmp_path, f"s{index}.xml", scene_xml(
            f'<shape type="serialized"><string name="filename" value="two.serialized"/>'
            f'<integer name="shape_index" value="{index}"/></shape>'))  # fmt: skip
        ((lo, hi),) = mitsuba_bounds(mi, xml)
        assert np.allclose(lo, p.min(axis=0), atol=1e-5) and np.allclose(hi, p.max(axis=0), atol=1e-5)


def test_serialized_normals_are_kept_unless_face_normals(mi, tmp_path):
    points, triangles = uv_sphere(12, 6)
    normals = -points  # deliberately not the faces' own: only reading them gives these
    write_serialized(tmp_path / "n.serialized", [(points, triangles, normals)])
    assert np.allclose(read_serialized(tmp_path / "n.serialized").normals, normals, atol=1e-6)
    body = '<shape type="serialized"><string name="filename" value="n.serialized"/>{}</shape>'
    kept = _one(tmp_path, body.format("")).objects[0]
    assert np.allclose(kept.mesh.normals, normals, atol=1e-6)
    flat = _one(tmp_path, body.format('<boolean name="face_normals" value="true"/>')).objects[0]
    assert flat.mesh.normals is None and flat.crease_angle_deg == 0.0
    flipped = _one(tmp_path, body.format('<boolean name="flip_normals" value="true"/>')).objects[0]
    assert np.allclose(flipped.mesh.normals, -normals, atol=1e-6)
    mi.load_file(str(write(tmp_path, "m.xml", scene_xml(body.format("")))))  # Mitsuba reads the file


def test_damaged_serialized_files(tmp_path):
    points, triangles = uv_sphere(8, 4)
    good = write_serialized(tmp_path / "good.serialized", [(points, triangles)]).read_bytes()
    cases = {
        "magic": (b"\x00\x00" + good[2:], "expected a Mitsuba serialized mesh (identifier 0x041C)"),
        "version": (good[:2] + struct.pack("<H", 5) + good[4:], "version 5 is Mitsuba's newer packed layout"),
        "index": (good, "shape_index: expected an index in 0..0, got 1"),
        "zlib": (good[:8] + b"garbage!" + good[16:], "expected zlib-compressed mesh data"),
    }
    for name, (data, message) in cases.items():
        (tmp_path / f"{name}.serialized").write_bytes(data)
        with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
            read_serialized(tmp_path / f"{name}.serialized", shape_index=1 if name == "index" else 0)
    # triangles that name a vertex beyond the file's
    body = struct.pack("<I", 0x1000) + b"m\0" + struct.pack("<QQ", 3, 1) + np.zeros(9, "<f4").tobytes()
    body += np.array([0, 1, 7], "<u4").tobytes()
    bad = struct.pack("<HH", 0x041C, 4) + zlib.compress(body) + struct.pack("<QI", 0, 1)
    (tmp_path / "index.serialized").write_bytes(bad)
    with pytest.raises(InputError, match=r"expected vertex indices in 0..2, got 7"):
        read_serialized(tmp_path / "index.serialized")


# --- malformed scenes through the command line ---------------------------------------------------

GOOD = scene_xml('<shape type="cube"/><emitter type="point"><point name="position" x="0" y="0" z="3"/></emitter>')
MALFORMED = [
    ("unknown plugin", GOOD.replace('type="cube"', 'type="teapot"'), "bad.xml: line 7 <shape type=\"teapot\">: expected a Mitsuba shape plugin"),
    ("unknown element", GOOD.replace("<shape", "<shap").replace("</shape>", "</shap>"), "bad.xml: line 7 <shap>: expected a Mitsuba scene element"),
    ("missing mesh", GOOD.replace('<shape type="cube"/>', '<shape type="ply"><string name="filename" value="gone.ply"/></shape>'), "expected an existing mesh file in filename, got 'gone.ply'"),
    ("missing include", GOOD.replace('<shape type="cube"/>', '<include filename="gone.xml"/>'), "line 7 <include>: expected an existing file in filename"),
    ("include cycle", GOOD.replace('<shape type="cube"/>', '<include filename="bad.xml"/>'), "expected includes without a cycle, got bad.xml -> bad.xml"),
    ("zero rotation axis", GOOD.replace('<shape type="cube"/>', '<shape type="cube"><transform name="to_world"><rotate angle="30"/></transform></shape>'), "line 7 <rotate>: expected a non-zero rotation axis"),
    ("short matrix", GOOD.replace('<shape type="cube"/>', '<shape type="cube"><transform name="to_world"><matrix value="1 0 0 1 0"/></transform></shape>'), "expected 16 or 9 numbers in value, got 5"),
    ("flat transform", GOOD.replace('<shape type="cube"/>', '<shape type="cube"><transform name="to_world"><scale z="0"/></transform></shape>'), "expected an invertible transform"),
    ("step outside a transform", GOOD.replace('<shape type="cube"/>', '<shape type="cube"><translate x="1"/></shape>'), "line 7 <translate>: expected <translate> only inside a <transform>"),
    ("bad number", GOOD.replace('value="45"', 'value="4.5.1"'), "bad.xml: line 3 <float name=\"fov\">: expected a number for value, got '4.5.1'"),
    ("nan", GOOD.replace('value="45"', 'value="nan"'), "expected a finite number of magnitude at most"),
    ("bad integer", GOOD.replace('value="32"', 'value="32.0"'), "line 5 <integer name=\"width\">: expected an integer (of at most 18 digits) for value, got '32.0'"),
    ("bad rgb", GOOD.replace('<shape type="cube"/>', '<shape type="cube"><bsdf type="diffuse"><rgb name="reflectance" value="1 2"/></bsdf></shape>'), "expected 1 or 3 numbers in value, got 2"),
    ("undefined parameter", GOOD.replace('value="45"', 'value="$fov"'), "line 3 <float>: expected a value for $fov"),
    ("unknown id", GOOD.replace('<shape type="cube"/>', '<shape type="cube"><ref id="nothing"/></shape>'), "<ref id=\"nothing\">: expected the id of a declared object"),
    ("duplicate id", GOOD.replace('<shape type="cube"/>', '<shape type="cube" id="a"/><shape type="cube" id="a"/>'), "expected a new id, 'a' was declared at"),
    ("no version", GOOD.replace(' version="3.0.0"', ""), "line 1 <scene>: expected the attribute version"),
    ("not xml", GOOD.replace("</scene>", ""), "bad.xml: line 9: expected well-formed XML"),
    ("doctype", '<!DOCTYPE scene [<!ENTITY a "aaaa">]>' + GOOD, "expected no <!DOCTYPE>"),
    ("no sensor", '<scene version="3.0.0"><shape type="cube"/></scene>', "bad.xml: expected a <sensor>"),
    ("mirrored camera", GOOD.replace('<lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/>', '<scale x="-1"/><lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/>'), "expected a to_world that does not mirror the image"),
    ("wrong value kind", GOOD.replace('<float name="fov" value="45"/>', '<string name="fov" value="45"/>'), "line 3 <string name=\"fov\">: expected <float> or <integer> for fov of perspective"),
]  # fmt: skip


def _run_malformed(folder: Path, text: str) -> subprocess.CompletedProcess:
    folder.mkdir()
    path = write(folder, "bad.xml", text)
    return subprocess.run(
        [sys.executable, "-m", "scanline", "render", str(path), "-o", str(folder / "out.png")],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # fmt: skip


def test_malformed_scenes_are_one_line_exit_2(tmp_path):
    with ThreadPoolExecutor(max_workers=4) as pool:
        runs = list(pool.map(lambda c: _run_malformed(tmp_path / f"case{c[0]}", c[1][1]), enumerate(MALFORMED)))
    for (case, _, message), result in zip(MALFORMED, runs, strict=True):
        lines = result.stderr.splitlines()
        assert result.returncode == 2, (case, result.stderr)
        assert len(lines) == 1 and lines[0].startswith("scanline: error: "), (case, lines)
        assert message in lines[0], (case, lines[0])
        assert "bad.xml" in lines[0], (case, lines[0])
    assert not any((tmp_path / f"case{i}" / "out.png").exists() for i in range(len(MALFORMED)))


def test_agreement_scenes_load_without_warnings(mi, tmp_path):
    """The scenes of the Mitsuba agreement check use only what maps (smooth plastic excepted)."""
    for name in AGREEMENT_SCENES:
        path = write_agreement_scene(tmp_path, name)
        scene = load_xml_scene(path)
        assert scene.objects and scene.lights
        expected = 1 if name == "constant-sphere" else 0  # the sky's "drawn as ambient light" line
        assert len(scene.load_warnings) == expected, (name, scene.load_warnings)


# --- the plastic and microfacet numbers against Mitsuba's own BSDFs -------------------------------


def test_rough_interface_albedos_match_mitsubas_quadrature(mi):
    from scanline.mitsuba_xml.microfacet import rough_reflectance

    mus = np.array([1.0, 0.7, 0.5, 0.2, 0.1, 0.02, *[0.5] * 10])  # Mitsuba takes whole packets of 16
    wi = mi.Vector3f(mi.Float(np.sqrt(1 - mus * mus)), mi.Float(np.zeros(16)), mi.Float(mus))
    for kind, mt in (("beckmann", mi.MicrofacetType.Beckmann), ("ggx", mi.MicrofacetType.GGX)):
        for alpha in (0.02, 0.15, 0.3, 0.6):
            for eta in (1.49, 1 / 1.49, 2.4):
                ref = np.array(mi.eval_reflectance(mt, alpha, alpha, wi, eta)).ravel()[:6]
                ours = rough_reflectance(mus[:6], eta, alpha, kind)
                assert np.allclose(ours, ref, atol=4e-3), (kind, alpha, eta, ours, ref)


@pytest.mark.parametrize(
    "xml",
    [
        '<bsdf type="plastic"><rgb name="diffuse_reflectance" value="0.2, 0.5, 0.8"/></bsdf>',
        '<bsdf type="plastic"><rgb name="diffuse_reflectance" value="0.6"/><boolean name="nonlinear" value="true"/></bsdf>',
        '<bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0.2, 0.5, 0.8"/></bsdf>',
        '<bsdf type="roughplastic"><string name="distribution" value="ggx"/><float name="alpha" value="0.3"/>'
        '<float name="int_ior" value="1.7"/></bsdf>',
        '<bsdf type="roughconductor"><float name="alpha" value="0.2"/><string name="material" value="none"/></bsdf>',
        '<bsdf type="diffuse"><rgb name="reflectance" value="0.3"/></bsdf>',
    ],
)
def test_head_on_values_are_mitsubas(mi, tmp_path, xml):
    """Where light, viewer and normal coincide, ``kd + ks`` (under lights carrying 1/pi) is Mitsuba's BSDF value."""
    path = write(tmp_path, "b.xml", scene_xml(f'<shape type="cube">{xml}</shape>'))
    m = load_xml_scene(path).objects[0].material
    bsdf = mi.load_file(str(path)).shapes()[0].bsdf()
    si = mi.SurfaceInteraction3f()
    si.wi = mi.Vector3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    ref = np.array(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, 1)), dtype=np.float64).ravel()[:3] * math.pi
    ours = m.kd + (m.ks if m.n != 1000.0 else 0.0)  # a smooth coat's delta lobe has no value here
    assert np.allclose(ours, ref, rtol=2e-3), (ours, ref)


def test_mutated_scenes_load_or_fail_in_one_line(mi, tmp_path):
    """Random edits of the agreement scenes (seeded): each gives a scene or one InputError line."""
    import random
    import re

    texts = [write_agreement_scene(tmp_path, name).read_text() for name in AGREEMENT_SCENES]
    tokens = ["0", "-1", "1e309", "nan", "", "x", "$", "$width", '"', "<", ">", "/>", "</shape>", '<ref id="red"/>',
              '<shape type="sphere"/>', 'type="cube"', 'value="1 2"', '<include filename="diffuse-point.xml"/>',
              '<transform name="to_world"><scale value="0"/></transform>', '<emitter type="area"/>',
              '<bsdf type="twosided"/>', '<integer name="width" value="0"/>', 'name="to_world"']  # fmt: skip
    rng = random.Random(14)
    loaded = 0
    for _ in range(300):
        text = rng.choice(texts)
        for _ in range(rng.randint(1, 3)):
            k = rng.randrange(len(text))
            if (op := rng.random()) < 0.4:
                text = text[:k] + rng.choice(tokens) + text[k:]
            elif op < 0.7:
                text = text[:k] + text[k + rng.randint(1, 20) :]
            elif values := list(re.finditer(r'value="[^"]*"', text)):
                v = rng.choice(values)
                text = text[: v.start()] + f'value="{rng.choice(tokens)}"' + text[v.end() :]
        path = write(tmp_path, "mutated.xml", text)
        try:
            load_xml_scene(path)
            loaded += 1
        except InputError as error:
            assert "\n" not in str(error) and str(error).startswith(str(path.parent)), str(error)
    assert 0 < loaded < 300  # both outcomes exercised


def test_hostile_nesting_and_sharing_stay_bounded(tmp_path):
    """Deep nesting, ref cycles, refs that share objects and instances of instances: bounded work, one line."""
    sensor = '<sensor type="perspective"><float name="fov" value="40"/></sensor>'

    def scene(body: str) -> Path:
        return write(tmp_path, "h.xml", f'<scene version="3.0.0">{sensor}{body}</scene>')

    deep = '<shape type="cube">' + '<bsdf type="twosided">' * 100 + '<bsdf type="diffuse"/>' + "</bsdf>" * 100
    with pytest.raises(InputError, match="expected elements nested at most 64 deep"):
        load_xml_scene(scene(deep + "</shape>"))
    cycle = '<bsdf type="twosided" id="x"><ref id="y"/></bsdf><bsdf type="twosided" id="y"><ref id="x"/></bsdf>'
    with pytest.raises(InputError, match="expected objects that do not contain themselves through <ref>"):
        load_xml_scene(scene(cycle + '<shape type="cube"><ref id="x"/></shape>'))
    # 40 levels of blends of the next level twice: 2^40 paths, each BSDF mapped once
    dag = "".join(
        f'<bsdf type="blendbsdf" id="b{i}"><ref id="b{i + 1}"/><ref id="b{i + 1}"/></bsdf>' for i in range(40)
    )
    shared = load_xml_scene(scene(dag + '<bsdf type="diffuse" id="b40"/><shape type="cube"><ref id="b0"/></shape>'))
    assert np.allclose(shared.objects[0].material.kd, 0.5)
    assert sum("blendbsdf" in line for line in shared.load_warnings) == 40  # once per BSDF, not per path
    groups = '<shape type="shapegroup" id="g0"><shape type="cube"/></shape>' + "".join(
        f'<shape type="shapegroup" id="g{i + 1}"><shape type="instance"><ref id="g{i}"/></shape>'
        f'<shape type="instance"><ref id="g{i}"/></shape></shape>'
        for i in range(30)
    )
    with pytest.raises(InputError, match="expected at most 4096 objects"):
        load_xml_scene(scene(groups + '<shape type="instance"><ref id="g30"/></shape>'))


_DEFINED = """<scene version="3.0.0">
    <default name="power" value="2"/>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="24"/></film>
    </sensor>
    <shape type="sphere"><bsdf type="diffuse"/></shape>
    <emitter type="point">
        <point name="position" x="1" y="1" z="3"/>
        <rgb name="intensity" value="$power"/>
    </emitter>
</scene>
"""


def test_the_command_line_gives_xml_parameters_with_D(tmp_path, capsys):
    """``scanline render scene.xml -D power=8``, as ``mitsuba -D`` does: the light four times brighter."""
    import OpenImageIO as oiio

    from scanline.cli import main

    scene = tmp_path / "lit.xml"
    scene.write_text(_DEFINED)
    assert main(["render", str(scene), "-o", str(tmp_path / "a.exr"), "-q"]) == 0
    assert main(["render", str(scene), "-o", str(tmp_path / "b.exr"), "-q", "-D", "power=8"]) == 0
    a = oiio.ImageBuf(str(tmp_path / "a.exr")).get_pixels(oiio.FLOAT)
    b = oiio.ImageBuf(str(tmp_path / "b.exr")).get_pixels(oiio.FLOAT)
    lit = a[..., 0] > 0.01
    assert lit.sum() > 20
    np.testing.assert_allclose(b[lit], 4 * a[lit], rtol=1e-5)
    # a TOML scene has no $name; a malformed -D is argparse's one line
    toml = tmp_path / "s.toml"
    toml.write_text('[camera]\neye = [0, 0, 4]\nlook_at = [0, 0, 0]\n[[objects]]\nprimitive = "sphere"\n')
    capsys.readouterr()
    assert main(["render", str(toml), "-o", str(tmp_path / "c.png"), "-D", "power=8"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "-D power" in err
    with pytest.raises(SystemExit) as caught:
        main(["render", str(scene), "-o", str(tmp_path / "d.png"), "-D", "power"])
    assert caught.value.code == 2
    assert not (tmp_path / "c.png").exists() and not (tmp_path / "d.png").exists()
