"""The report's writers (crosscheck/report.py, tables.py, measured.py, the template): field values
are escaped in index.html, measured sections are real HTML, and the Markdown and HTML tables
come from one column spec."""

from __future__ import annotations

import re

from crosscheck_testing import ROOT

from crosscheck import tables
from crosscheck.evaluate import Evaluation, Row
from scanline.scene import load_scene

SCRIPT = "<script>alert(1)</script>"


def _row(scene, technique="phong", reference="same-mesh"):
    return Row(
        scene=scene, technique=technique, reference=reference, width=8, height=8, psnr_db=40.0,
        ssim=0.99, flip_ldr=0.01, max_abs=0.1, frac_over_1_255=0.1, scanline_ms=1.0, mitsuba_ms=2.0,
        variant=SCRIPT,
    )  # fmt: skip


def _page(mitsuba, measured=()):
    from crosscheck import report

    sid = f"thesis/{SCRIPT}"
    ev = Evaluation(
        [_row(sid)], {sid: load_scene(ROOT / "scenes/thesis/spheres.toml")}, True, notes=[f"note {SCRIPT}"]
    )
    claims = [{"id": 1, "statement": f"claim {SCRIPT}", "measured": f"measured {SCRIPT}", "verdict": "confirmed"}]
    env = {"cpu": SCRIPT}
    links = {0: {"scanline": f"images/{SCRIPT}.png"}}
    return report.index_html(ev, claims, env, links, list(measured)), report.summary_markdown(
        ev, claims, env, list(measured)
    )


def test_field_values_are_escaped_in_index_html(mitsuba):
    page, _ = _page(mitsuba)
    assert "<script>" not in page
    # scene id (results, image heading, anchor), claim, measured, note, variant, environment, link
    assert page.count("&lt;script&gt;alert(1)&lt;/script&gt;") >= 8


def test_measured_sections_are_html_headings_and_tables(mitsuba):
    section = tables.Section(
        "Stability (issue 5)",
        [
            "From `benchmarks/stability.py`: **0** crashes " + SCRIPT,
            tables.Heading("Degenerate geometry"),
            tables.simple_table(["case", "passed"], [["sliver", "yes"], [SCRIPT, "NO"]]),
        ],
    )
    page, markdown = _page(mitsuba, [section])
    assert "<pre>" not in page
    assert "<h2>Stability (issue 5)</h2>" in page and "<h3>Degenerate geometry</h3>" in page
    assert "<th>case</th><th>passed</th>" in page and "<td>sliver</td><td>yes</td>" in page
    assert "<code>benchmarks/stability.py</code>" in page and "<b>0</b>" in page
    assert "<script>" not in page
    assert "## Stability (issue 5)" in markdown and "### Degenerate geometry" in markdown
    assert "| case | passed |" in markdown and "| sliver | yes |" in markdown


def test_markdown_and_html_tables_share_one_column_spec(mitsuba):
    page, markdown = _page(mitsuba)
    md_header = next(line for line in markdown.splitlines() if line.startswith("| scene |"))
    assert [c.strip() for c in md_header.strip("|").split("|")] == [c.title for c in tables.RESULT_COLUMNS]
    results = page.split("<h2>Results</h2>", 1)[1].split("</table>", 1)[0]
    html_header = re.findall(r"<th>(.*?)</th>", results)
    assert html_header == [c.title.replace(">", "&gt;") for c in tables.RESULT_COLUMNS]


def test_parse_markdown_reads_what_the_benchmarks_write():
    blocks = tables.parse_markdown(
        "## Peers\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\nline one\nline two\n\n- x\n- y\n\n![scaling](p.png)\n"
    )
    kinds = [type(b).__name__ for b in blocks]
    assert kinds == ["Heading", "Table", "str", "Bullets", "Figure"]
    assert blocks[1].header == ["a", "b"] and [[c.text for c in r] for r in blocks[1].cells()] == [["1", "2"]]
