"""Coplanar overlapping faces (crosscheck/ties.py): found from the data, and said beside the row.

Two quads of different colours in the plane z = 0, overlapping on the middle half of a
parallel view that they fill: the tie covers exactly half the pixels, the scanline renderer
gives it to the earlier object (blue), and the report says that the reference is arbitrary
there. Mitsuba 3.9.1 happens to show red there, whatever the order: 14.6 dB in this order,
166 dB in the other; the test pins the note, not Mitsuba's pick.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from crosscheck_testing import ROOT

from crosscheck import ties
from scanline.scene import load_scene
from tests.scene_text import light, polygon_object, scene_text, write_scene

SIZE = 32
PARALLEL = "eye = [0.0, 0.0, 3.0]\nlook_at = [0.0, 0.0, 0.0]\nprojection = \"parallel\"\nview_height = 2.0"


def _quad(x0, x1, z=0.0):
    return [[x0, -1.0, z], [x1, -1.0, z], [x1, 1.0, z], [x0, 1.0, z]]


def _scene(tmp_path, *, blue_z=0.0, blue_kd=(0.1, 0.1, 0.8)):
    body = (
        polygon_object(_quad(-0.5, 1.0, blue_z), [[0, 1, 2, 3]], name="blue", type="open",
                       material={"kd": list(blue_kd)})
        + polygon_object(_quad(-1.0, 0.5), [[0, 1, 2, 3]], name="red", type="open", material={"kd": [0.8, 0.1, 0.1]})
        + light("directional", direction=[0.0, 0.0, -1.0], intensity=1.0)
    )  # fmt: skip
    return write_scene(tmp_path, scene_text(body, width=SIZE, height=SIZE, camera=PARALLEL))


def test_coplanar_quads_of_different_colours_tie_on_their_overlap(tmp_path):
    tied = ties.coplanar_ties(load_scene(_scene(tmp_path)), width=SIZE, height=SIZE)
    assert tied.fraction == 0.5  # x in [-0.5, 0.5) of [-1, 1): columns 8 to 23
    assert tied.mask[:, 8:24].all() and not tied.mask[:, :8].any() and not tied.mask[:, 24:].any()
    assert tied.objects == ("blue", "red")
    assert ties.worth_a_note(tied) and "`blue`, `red`" in ties.scene_note(tied)


def test_the_scanline_renderer_gives_the_tie_to_the_earlier_object(tmp_path):
    import scanline

    scene = load_scene(_scene(tmp_path))
    frame = scanline.render(scene, scanline.RenderOptions(width_px=SIZE, height_px=SIZE, aovs=("object",)))
    assert (frame.aovs["object"][:, :8] == 1).all() and (frame.aovs["object"][:, 8:] == 0).all()


@pytest.mark.parametrize(
    "change",
    [{"blue_z": -0.01}, {"blue_z": 0.01}, {"blue_kd": (0.8, 0.1, 0.1)}],  # red's kd: one material
    ids=["blue-behind", "blue-in-front", "same-material"],
)
def test_no_tie_when_apart_or_of_one_material(tmp_path, change):
    tied = ties.coplanar_ties(load_scene(_scene(tmp_path, **change)), width=SIZE, height=SIZE)
    assert not tied.mask.any() and tied.objects == () and ties.scene_note(tied) == ""


def test_the_thesis_scenes_have_no_ties():
    from crosscheck.evaluate import discover_scenes, image_size

    for path in discover_scenes(ROOT / "scenes"):
        scene = load_scene(path)
        width, height = image_size(scene, quick=True)
        assert not ties.worth_a_note(ties.coplanar_ties(scene, width=width, height=height)), path


def test_the_report_says_so_beside_each_row(mitsuba, tmp_path, ref_cache):
    from crosscheck import evaluate, report, tables

    ev = evaluate.evaluate([_scene(tmp_path)], quick=True, cache=ref_cache, progress=False, timing_study=False)
    assert ev.rows
    for row in ev.rows:
        (note,) = row.notes
        assert note.startswith("coplanar tie on 50.0% of pixels (`blue`, `red`): the reference's choice")
        elsewhere = float(re.search(r"PSNR elsewhere ([0-9.]+|inf) dB", note).group(1))
        assert elsewhere > 40.0  # off the tie the two renderers agree, whatever Mitsuba picked
    assert any("coplanar overlapping faces" in n for n in ev.notes)
    markdown = report.summary_markdown(ev, [], {})
    page = report.index_html(ev, [], {}, {})
    notes_column = [c.title for c in tables.RESULT_COLUMNS].index("notes")
    row_lines = [line for line in markdown.splitlines() if line.startswith(f"| {ev.rows[0].scene} |")]
    assert len(row_lines) == len(ev.rows)
    for line in row_lines:
        assert "coplanar tie on 50.0%" in line.strip("|").split("|")[notes_column]
    assert page.count("coplanar tie on 50.0% of pixels (<code>blue</code>, <code>red</code>)") == len(ev.rows)
    assert "coplanar overlapping faces" in page


def test_rows_without_ties_have_no_note(tmp_path):
    tied = ties.Ties(np.zeros((4, 4), bool), ())
    assert not ties.worth_a_note(tied) and tied.fraction == 0.0
