"""The report's tables and text blocks: one spec each, rendered as Markdown here and as HTML by
the template (``templates/index.html.j2``).

A :class:`Table` is a tuple of :class:`Column` specs (title, how to read a row's cell,
emphasis, a link, a CSS class) and the rows; :func:`table_markdown` writes it for
``summary.md`` and the template's ``table`` macro for ``index.html``, from the same cells, so
the two files cannot disagree on what a table holds. A :class:`Section` (title and blocks:
paragraphs, sub-headings, tables, figures, lists) is how the sections measured elsewhere
(:mod:`crosscheck.measured`) reach both renderers.

Cell and paragraph text is plain text with two inline marks, ```code``` and ``**bold**``:
kept as they are in Markdown, turned into ``<code>`` and ``<b>`` by the template after
escaping (:func:`inline_html`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from markupsafe import Markup, escape


@dataclass(frozen=True)
class Column:
    """One column of a table.

    Attributes
    ----------
    title : str
        The header.
    cell : callable
        ``cell(row) -> str``: the cell's text.
    strong : bool
        Emphasised (``**x**`` in Markdown, ``<b>`` in HTML).
    href : callable or None
        ``href(row) -> str``: the HTML cell links there (Markdown shows the text only).
    css : callable or None
        ``css(row) -> str``: the HTML cell's class.
    """

    title: str
    cell: Callable[[object], str]
    strong: bool = False
    href: Callable[[object], str] | None = None
    css: Callable[[object], str] | None = None


@dataclass(frozen=True)
class Cell:
    """A cell as both renderers see it."""

    text: str
    strong: bool = False
    href: str | None = None
    css: str | None = None


@dataclass(frozen=True)
class Table:
    """Columns and rows (any objects the columns can read)."""

    columns: Sequence[Column]
    rows: Sequence[object]

    @property
    def header(self) -> list[str]:
        return [c.title for c in self.columns]

    def cells(self) -> list[list[Cell]]:
        return [
            [
                Cell(c.cell(row), c.strong, c.href(row) if c.href else None, c.css(row) if c.css else None)
                for c in self.columns
            ]
            for row in self.rows
        ]


@dataclass(frozen=True)
class Figure:
    """An image file shown in a section (embedded in the HTML, linked from Markdown)."""

    name: str
    path: Path


@dataclass(frozen=True)
class Section:
    """A titled run of blocks: ``str`` (a paragraph), :class:`Heading`, :class:`Table`,
    :class:`Bullets` or :class:`Figure`."""

    title: str
    blocks: list = field(default_factory=list)


@dataclass(frozen=True)
class Heading:
    text: str


@dataclass(frozen=True)
class Bullets:
    items: Sequence[str]


def simple_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> Table:
    """A table of plain rows: column ``k`` shows ``str(row[k])``."""
    return Table([Column(title, lambda row, k=k: str(row[k])) for k, title in enumerate(header)], rows)


# --- number formats shared by every table ---------------------------------------------------------


def fmt(value, digits: int = 2) -> str:
    """A number as the report shows it: fixed ``digits``, ``inf``, ``n/a`` for NaN."""
    if isinstance(value, float):
        if math.isinf(value):
            return "inf"
        if math.isnan(value):
            return "n/a"
        return f"{value:.{digits}f}"
    return str(value)


# --- Markdown -------------------------------------------------------------------------------------


def table_markdown(table: Table) -> list[str]:
    """The table as Markdown lines (header, rule, rows)."""
    lines = ["| " + " | ".join(table.header) + " |", "|" + "---|" * len(table.columns)]
    for row in table.cells():
        lines.append("| " + " | ".join(f"**{c.text}**" if c.strong else c.text for c in row) + " |")
    return lines


def section_markdown(section: Section, *, level: int = 2) -> str:
    """A section as Markdown: ``##`` title, ``###`` sub-headings, blocks apart by blank lines."""
    out = ["#" * level + " " + section.title, ""]
    for block in section.blocks:
        if isinstance(block, Heading):
            out += ["#" * (level + 1) + " " + block.text, ""]
        elif isinstance(block, Table):
            out += table_markdown(block) + [""]
        elif isinstance(block, Bullets):
            out += [f"- {item}" for item in block.items] + [""]
        elif isinstance(block, Figure):
            out += [f"![{block.name}]({block.path})", ""]
        else:
            out += [str(block), ""]
    return "\n".join(out)


# --- reading Markdown written elsewhere -----------------------------------------------------------


def parse_markdown(text: str) -> list:
    """Blocks of the Markdown subset other tools of the project write (``benchmarks/``):
    ``#`` headings (as :class:`Heading`), pipe tables, ``- `` lists, images and paragraphs."""
    blocks: list = []
    for chunk in re.split(r"\n\s*\n", text.strip()):
        lines = chunk.splitlines()
        if not lines:
            continue
        if lines[0].startswith("#"):
            blocks.append(Heading(lines[0].lstrip("#").strip()))
            lines = lines[1:]
        rows = [line for line in lines if line.startswith("|")]
        if len(lines) >= 2 and len(rows) == len(lines) and set(lines[1]) <= set("|-: "):
            cells = [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines]
            blocks.append(simple_table(cells[0], cells[2:]))
        elif lines and all(line.startswith("- ") for line in lines):
            blocks.append(Bullets([line[2:] for line in lines]))
        elif len(lines) == 1 and (image := re.fullmatch(r"!\[(.*)\]\((.*)\)", lines[0])):
            blocks.append(Figure(image.group(1), Path(image.group(2))))
        elif lines:
            blocks.append("\n".join(lines))
    return blocks


# --- HTML (used by the template) ------------------------------------------------------------------


def inline_html(text: str) -> Markup:
    """``text`` escaped, then ```code```, ``**bold**`` and line breaks as ``<code>``, ``<b>``
    and ``<br>``."""
    escaped = str(escape(text))
    escaped = re.sub(r"`([^`]+)`", r"<code>\1</code>", escaped)
    escaped = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", escaped)
    return Markup(escaped.replace("\n", "<br>\n"))


# --- the report's own tables ----------------------------------------------------------------------


def floor_text(floor: dict) -> str:
    """A reference's noise floor (Mitsuba against itself at another seed) as a cell."""
    if not floor:
        return "n/a"
    if floor.get("deterministic"):
        return "deterministic"
    return f"{fmt(float(floor.get('psnr_db', 'nan')), 1)} dB"


def row_anchor(row) -> str:
    """The HTML id of a result row's images: ``thesis-spheres-phong-same-mesh``."""
    return f"{row.scene}-{row.technique}-{row.reference}".replace("/", "-")


VERDICT_CLASS = {"confirmed": "confirmed", "refuted": "refuted"}

CLAIM_COLUMNS = (
    Column("#", lambda c: str(c["id"])),
    Column("claim", lambda c: c["statement"]),
    Column("verdict", lambda c: c["verdict"], strong=True, css=lambda c: VERDICT_CLASS.get(c["verdict"], "untestable")),
    Column("measured", lambda c: c["measured"]),
)

RESULT_COLUMNS = (
    Column("scene", lambda r: r.scene, href=lambda r: "#" + row_anchor(r)),
    Column("technique", lambda r: r.technique),
    Column("reference", lambda r: r.reference),
    Column("size", lambda r: f"{r.width}x{r.height}"),
    Column("PSNR dB", lambda r: fmt(r.psnr_db)),
    Column("SSIM", lambda r: fmt(r.ssim, 4)),
    Column("FLIP", lambda r: fmt(r.flip_ldr, 4)),
    Column("max abs", lambda r: fmt(r.max_abs, 4)),
    Column(">1/255", lambda r: fmt(r.frac_over_1_255, 4)),
    Column("PSNR inside dB", lambda r: fmt(r.interior_psnr_db)),
    Column("FLIP HDR", lambda r: fmt(r.flip_hdr, 4)),
    Column("noise floor", lambda r: floor_text(r.noise_floor)),
    Column("scanline ms", lambda r: fmt(r.scanline_ms, 1)),
    Column("Mitsuba ms", lambda r: fmt(r.mitsuba_ms, 1)),
    Column("variant", lambda r: r.variant),
    Column("notes", lambda r: "; ".join(r.notes)),
)

ENVIRONMENT_COLUMNS = (
    Column("key", lambda kv: kv[0]),
    Column("value", lambda kv: str(kv[1])),
)


def template_environment():
    """The Jinja2 environment of crosscheck's HTML pages (the report, the sweep's): its
    ``templates/`` folder, autoescaping, undefined names an error, the ``inline`` filter."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("crosscheck", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
    )
    env.filters["inline"] = inline_html
    return env
