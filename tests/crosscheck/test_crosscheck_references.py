"""The reference cache: keyed by everything that determines an image; stale and corrupt
entries are detected and rendered again."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from scanline.scene import parse_scene
from tests.scene_text import camera, light, scene_object

SCENE = (
    camera(eye=[0.0, 0.5, 3.0], look_at=[0.0, 0.0, 0.0], width=40, height=30)
    + scene_object(primitive="sphere", slices=12, stacks=8, material={"kd": [0.7, 0.5, 0.3], "ks": 0.4, "n": 12})
    + light("point", position=[2.0, 2.0, 2.0], intensity=4.0)
)


@pytest.fixture
def scene():
    return parse_scene(SCENE)


def _get(scene, cache, **kw):
    from crosscheck import references

    args = {"reference": "same-mesh", "technique": "phong", **kw}
    return references.get_reference(scene, cache=cache, **args)


def test_second_request_is_a_cache_hit(mitsuba, scene, tmp_path):
    first = _get(scene, tmp_path)
    second = _get(scene, tmp_path)
    assert first.meta["cached"] is False and second.meta["cached"] is True
    assert np.array_equal(first.rgb, second.rgb)
    assert second.meta["variant"] == "llvm_ad_rgb"
    assert second.meta["noise_floor"]["deterministic"] is True
    for key in ("convert_ms", "load_ms", "render_cold_ms", "render_warm_ms", "mitsuba_ms"):
        assert second.meta[key] >= 0.0


def test_corrupt_image_is_detected_and_rendered_again(mitsuba, scene, tmp_path):
    first = _get(scene, tmp_path)
    image = tmp_path / f"{first.meta['key']}.npy"
    data = bytearray(image.read_bytes())
    data[-7] ^= 0xFF  # one flipped byte in the pixels
    image.write_bytes(bytes(data))
    again = _get(scene, tmp_path)
    assert again.meta["cached"] is False and np.array_equal(again.rgb, first.rgb)
    image.write_bytes(b"not an npy file")
    assert _get(scene, tmp_path).meta["cached"] is False


def test_stale_or_unreadable_metadata_is_rendered_again(mitsuba, scene, tmp_path):
    first = _get(scene, tmp_path)
    meta_path = tmp_path / f"{first.meta['key']}.json"
    meta = json.loads(meta_path.read_text())
    meta["fields"]["mitsuba"] = "0.0.0"  # made by another Mitsuba
    meta_path.write_text(json.dumps(meta))
    assert _get(scene, tmp_path).meta["cached"] is False
    meta_path.write_text("{ truncated")
    assert _get(scene, tmp_path).meta["cached"] is False
    assert _get(scene, tmp_path).meta["cached"] is True


def test_key_follows_everything_that_determines_the_image(mitsuba, scene):
    from crosscheck import references

    def key(s=scene, **kw):
        args = {"reference": "same-mesh", "technique": "phong", "width_px": 40, "height_px": 30,
                "seed": 0, **kw}  # fmt: skip
        return references.key_of(references.reference_fields(s, **args))

    base = key()
    assert key(width_px=41) != base
    assert key(seed=1) != base
    assert key(technique="flat") != base
    assert key(reference="true-surface", technique=None) != base
    # the true surface does not depend on the technique being checked
    assert key(reference="true-surface", technique="flat") == key(reference="true-surface", technique="phong")
    # scene content counts; where the scene came from does not
    brighter = parse_scene(SCENE.replace("intensity = 4.0", "intensity = 4.5"))
    assert key(brighter) != base
    assert key(dataclasses.replace(scene, path=None)) == base
    moved = parse_scene(SCENE, source="elsewhere/scene.toml")
    assert key(moved) == base
