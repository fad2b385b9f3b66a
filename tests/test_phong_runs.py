"""The Phong scan's fast lane (scan.shade_phong_line, illumination.illuminate_run) and the plan
cache (pipeline.planned_for).

The opaque Phong pixels are shaded by runs of one span, in structure-of-arrays chunks that LLVM
vectorises; the promise is the per-pixel path's values bit for bit. Each case renders a scene
twice: as it runs, and with every object's ``LightTable.object_run`` cleared, which sends every
pixel down the per-pixel path (``illuminate``), and the images and AOVs must be equal.
"""

from __future__ import annotations

import dataclasses
import gc
import math

import numpy as np
import pytest

import scanline
from scanline import illumination, pipeline
from scanline.illumination import power, power_bits, run_applies, whole_exponent
from tests.scene_text import light, scene_object, scene_text

ROOT = pipeline.__file__.rsplit("/scanline/", 1)[0]
AOVS = ("depth", "normal", "object", "face")


def _render_both(monkeypatch, scene, options):
    """(by runs, pixel by pixel) frames of one render."""
    monkeypatch.setattr(pipeline, "_PLANS", [])
    runs = scanline.render(scene, options)
    real = pipeline.build_light_table

    def no_runs(*args, **kwargs):
        table = real(*args, **kwargs)
        return table._replace(object_run=np.zeros_like(table.object_run))

    monkeypatch.setattr(pipeline, "build_light_table", no_runs)
    monkeypatch.setattr(pipeline, "_PLANS", [])
    pixels = scanline.render(scene, options)
    return runs, pixels


def _assert_same(runs, pixels):
    np.testing.assert_array_equal(runs.rgb, pixels.rgb)
    assert runs.aovs.keys() == pixels.aovs.keys()
    for name in runs.aovs:
        np.testing.assert_array_equal(runs.aovs[name], pixels.aovs[name], err_msg=name)


CASES = [
    ("scenes/thesis/timing-sphere.toml", {}),  # a point light, perspective
    ("scenes/thesis/cylinder-spots.toml", {}),  # spots: Warn's cone, exponent, flaps
    ("scenes/thesis/cylinder-directional.toml", {"specular": "blinn"}),  # the sun, half-way vector
    ("scenes/thesis/transparency.toml", {}),  # the layers kernel: runs where no layer is in front
    ("scenes/thesis/spheres.toml", {"antialias": (4, 4)}),  # antialiasing's samples shade through it too
    ("scenes/thesis/spheres.toml", {"antialias": (2, 3), "antialias_shading": "per-sample"}),
    ("scenes/technique/open-plane-warn.toml", {}),
    ("scenes/technique/sphere-highlight.toml", {"threads": 1}),
]


@pytest.mark.parametrize(("path", "extra"), CASES, ids=[f"{p.split('/')[-1]}-{sorted(e)}" for p, e in CASES])
def test_runs_equal_the_per_pixel_path_bit_for_bit(monkeypatch, path, extra):
    scene = scanline.load_scene(f"{ROOT}/{path}")
    options = scanline.RenderOptions(width_px=160, height_px=120, shading="phong", aovs=AOVS, **extra)
    runs, pixels = _render_both(monkeypatch, scene, options)
    assert runs.plan.layout.edge_column("normal") >= 0  # the scene went through the run pass
    _assert_same(runs, pixels)


def _one_sphere(*, n=25.0, lights=None, camera="", width=48, height=40):
    lights = lights or light("point", position=[1.0, 2.0, 3.0], intensity=3.0, attenuation=[0.0, 1.0, 0.0])
    material = {"ka": [0.2, 0.2, 0.2], "kd": [0.6, 0.5, 0.3], "ks": [0.5, 0.5, 0.5], "n": n}
    obj = scene_object(primitive="sphere", slices=24, stacks=12, shading="phong", material=material)
    text = scene_text(obj + lights + light("ambient", intensity=0.2), camera=camera, width=width, height=height)
    return scanline.parse_scene(text)


def test_a_parallel_camera_and_long_spans(monkeypatch):
    # spans longer than a chunk (RUN_CHUNK pixels) go in several chunks
    camera = 'projection = "parallel"\nview_height = 2.4\neye = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]'
    scene = _one_sphere(camera=camera, width=400, height=300)
    options = scanline.RenderOptions(shading="phong", aovs=AOVS)
    runs, pixels = _render_both(monkeypatch, scene, options)
    _assert_same(runs, pixels)


def test_a_spot_whose_exponent_is_not_whole_goes_pixel_by_pixel(monkeypatch):
    spot = light("spot", position=[0.0, 0.0, 4.0], direction=[0.0, 0.0, -1.0], exponent=2.5, cutoff=40.0,
                 intensity=3.0)  # fmt: skip
    scene = _one_sphere(lights=spot)
    options = scanline.RenderOptions(width_px=96, height_px=96, shading="phong")
    lights = pipeline.planned_for(scene, pipeline.prepared_for(scene, shading="phong"), options)[0]
    assert not lights.object_run.any()
    runs, pixels = _render_both(monkeypatch, scene, options)
    _assert_same(runs, pixels)


@pytest.mark.parametrize("n", [25.0, 0.0, 1.0, 1024.0, 1025.0, 7.5])
def test_which_objects_go_by_runs(n):
    scene = _one_sphere(n=n)
    prepared = pipeline.prepared_for(scene, shading="phong")
    lights = illumination.build_light_table(scene, prepared, specular="phong")
    expected = n == int(n) and n <= 1024
    assert bool(lights.object_run[0]) is expected
    assert run_applies(0, lights.rows, lights.materials, lights.object_light_start, lights.object_light) is expected


def test_power_bits_is_power_bit_for_bit():
    rng = np.random.default_rng(7)
    bases = np.concatenate([rng.random(200), [0.0, 1.0, 0.5, 1e-300, 0.999999, 1.0 - 2**-52]])
    for exponent in [0, 1, 2, 3, 5, 25, 64, 100, 127, 500, 1023, 1024]:
        assert whole_exponent(float(exponent)) == exponent
        for base in bases:
            a, b = power(float(base), float(exponent)), power_bits(float(base), exponent)
            assert a == b or (math.isnan(a) and math.isnan(b)), (base, exponent)
    assert whole_exponent(2.5) == -1 and whole_exponent(1025.0) == -1 and whole_exponent(-2.0) == -1


# --- the plan cache -------------------------------------------------------------------------


def test_a_frame_loop_plans_once(monkeypatch):
    monkeypatch.setattr(pipeline, "_PLANS", [])
    calls = []
    real = pipeline.make_plan
    monkeypatch.setattr(pipeline, "make_plan", lambda *a: calls.append(1) or real(*a))
    scene = _one_sphere()
    options = scanline.RenderOptions(width_px=64, height_px=48)
    first = scanline.render(scene, options)
    again = scanline.render(scene, options, out=first)
    assert len(calls) == 1 and again.plan is first.plan
    # options equal by value share the entry; other options are planned anew
    scanline.render(scene, scanline.RenderOptions(width_px=64, height_px=48))
    assert len(calls) == 1
    bigger = scanline.render(scene, scanline.RenderOptions(width_px=80, height_px=48))
    assert len(calls) == 2 and bigger.rgb.shape == (48, 80, 3)


def test_a_changed_scene_is_planned_anew(monkeypatch):
    monkeypatch.setattr(pipeline, "_PLANS", [])
    scene = _one_sphere()
    options = scanline.RenderOptions(width_px=64, height_px=48)
    first = scanline.render(scene, options)
    dimmer = dataclasses.replace(scene, lights=tuple(dataclasses.replace(x, intensity=x.intensity * 0.5)
                                                     for x in scene.lights))  # fmt: skip
    second = scanline.render(dimmer, options)
    assert second.plan is not first.plan
    assert float(second.rgb.sum()) < float(first.rgb.sum())
    # the frozen arrays cannot be edited in place under the cache
    with pytest.raises(ValueError):
        scene.objects[0].world_from_model[0, 0] = 2.0


def test_the_cache_lets_its_scenes_go(monkeypatch):
    monkeypatch.setattr(pipeline, "_PLANS", [])
    for _ in range(pipeline.KEEP_PLANS + 3):
        scanline.render(_one_sphere(), scanline.RenderOptions(width_px=16, height_px=16))
    assert len(pipeline._PLANS) <= pipeline.KEEP_PLANS
    gc.collect()
    scanline.render(_one_sphere(), scanline.RenderOptions(width_px=16, height_px=16))
    assert sum(entry[0]() is not None for entry in pipeline._PLANS) <= 2
