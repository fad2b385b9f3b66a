"""scene_warnings (issue 16 item 12) and RenderOptions' checks of its own values (item 15)."""

from __future__ import annotations

import pytest

from scanline.errors import InputError
from scanline.pipeline import RenderOptions
from scanline.scene import parse_scene
from scanline.scene_warnings import scene_warnings

CAMERA = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nwidth = 24\nheight = 16\n"
CUBE = '[[objects]]\nname = "box"\nprimitive = "cube"\n'
POINT = '[[lights]]\ntype = "point"\nposition = [0, 0, 4]\n'
AMBIENT = '[[lights]]\ntype = "ambient"\nintensity = 0.3\n'
NO_DIRECT = "no direct light: only ambient light reaches the objects"


@pytest.mark.parametrize(
    "text, expected",
    [
        (CAMERA, ()),  # nothing to light
        (CAMERA + CUBE + POINT, ()),
        (CAMERA + CUBE, (NO_DIRECT,)),
        (CAMERA + CUBE + AMBIENT, (NO_DIRECT,)),
        (CAMERA + CUBE + '[[lights]]\ntype = "directional"\ndirection = [0, 0, -1]\n', ()),
    ],
)
def test_scene_warnings(text, expected):
    assert scene_warnings(parse_scene(text)) == expected


def test_aovs_take_a_string_or_a_comma_list():
    assert RenderOptions(aovs="depth").aovs == ("depth",)
    assert RenderOptions(aovs="depth, normal").aovs == ("depth", "normal")
    assert RenderOptions(aovs=["face"]).aovs == ("face",)
    with pytest.raises(InputError, match="got 'dpth'"):
        RenderOptions(aovs="dpth")


@pytest.mark.parametrize("key", ["width_px", "height_px", "threads", "band_height"])
@pytest.mark.parametrize("value", [True, 2.5, "64"])
def test_sizes_and_counts_must_be_integers(key, value):
    with pytest.raises(InputError) as caught:
        RenderOptions(**{key: value})
    assert str(caught.value) == f"<options>: {key}: expected an integer, got {value!r}"
