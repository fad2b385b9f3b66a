"""The crosscheck report: writes what :mod:`crosscheck.evaluate` measured and
:mod:`crosscheck.claims` concluded.

:func:`write_report` writes ``index.html`` (self-contained, images embedded; from the Jinja2
template ``templates/index.html.j2``, autoescaped), ``summary.md``, ``metrics.json`` (the
schema below, read by other tools) and the full-size images beside them. Both the HTML and
the Markdown tables come from the column specs of :mod:`crosscheck.tables`; the sections
measured elsewhere (stability, fuzzing, benchmarks) from :mod:`crosscheck.measured`.

``metrics.json``::

    {"environment": {...},
     "results": [{"scene", "technique", "reference", "width", "height", "psnr_db", "ssim",
                  "flip_ldr", "max_abs", "frac_over_1_255", "scanline_ms", "mitsuba_ms"}, ...],
     "claims": [{"id", "statement", "measured", "verdict"}, ...]}

``psnr_db``, ``ssim``, ``flip_ldr``, ``max_abs`` and ``frac_over_1_255`` are LDR metrics
(sRGB-encoded, clipped); an infinite PSNR is written as the JSON string ``"inf"``. Times are
milliseconds of wall clock on the machine in ``environment``
(:func:`crosscheck.environment.crosscheck_environment`): ``scanline_ms`` the best of several
warm renders (Numba kernels compiled), ``mitsuba_ms`` Mitsuba's scene load plus its best warm
render.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

from scanline.files import write_atomic

from . import figures, tables
from . import to_mitsuba as tm
from .claims import settle_claims
from .environment import crosscheck_environment
from .evaluate import Evaluation
from .measured import load_measured, measured_sections

#: The reference kinds the report describes, in its order.
REFERENCE_KINDS = ("same-mesh", "true-surface", "area-coverage")


def metrics_json(ev: Evaluation, claims: list[dict], env: dict) -> dict:
    """The ``metrics.json`` document (see the module docstring)."""
    return {"environment": env, "results": [r.as_json() for r in ev.rows], "claims": claims}


def summary_markdown(ev: Evaluation, claims: list[dict], env: dict, measured: list[tables.Section] = ()) -> str:
    """``summary.md``: the same tables and sections as ``index.html``, without the images."""
    lines = ["# Crosscheck: scanline renderer against Mitsuba 3", ""]
    lines.append(
        f"{'Quick report (small images).' if ev.quick else 'Full-resolution report.'} "
        "LDR metrics on sRGB-encoded clipped images; times in ms (warm)."
    )
    lines += ["", "## Reference kinds", ""]
    lines += [f"- `{kind}`: {tm.REFERENCE_DESCRIPTIONS[kind]}" for kind in REFERENCE_KINDS]
    lines += ["", "## The thesis' claims", ""] + tables.table_markdown(tables.Table(tables.CLAIM_COLUMNS, claims))
    lines += ["", "## Results", ""] + tables.table_markdown(tables.Table(tables.RESULT_COLUMNS, ev.rows))
    if ev.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in ev.notes]
    for section in measured:
        lines += ["", tables.section_markdown(section).rstrip()]
    environment = tables.Table(tables.ENVIRONMENT_COLUMNS, list(env.items()))
    lines += ["", "## Environment", ""] + tables.table_markdown(environment)
    return "\n".join(lines) + "\n"


def index_html(
    ev: Evaluation, claims: list[dict], env: dict, image_links: dict, measured: list[tables.Section] = ()
) -> str:
    """``index.html`` from the template; ``image_links[i]`` names the full-size files of row ``i``."""
    images = [
        {
            "anchor": tables.row_anchor(r), "scene": r.scene, "technique": r.technique,
            "reference": r.reference, "heat_max": r.heat_max, "psnr": tables.fmt(r.psnr_db),
            "ssim": tables.fmt(r.ssim, 4), "flip": tables.fmt(r.flip_ldr, 4),
            "links": image_links.get(i, {}), "png_base64": base64.b64encode(r.triptych_png).decode(),
        }  # fmt: skip
        for i, r in enumerate(ev.rows)
    ]
    return _template().render(
        quick=ev.quick,
        reference_kinds={kind: tm.REFERENCE_DESCRIPTIONS[kind] for kind in REFERENCE_KINDS},
        claims=tables.Table(tables.CLAIM_COLUMNS, claims),
        results=tables.Table(tables.RESULT_COLUMNS, ev.rows),
        notes=ev.notes,
        images=images,
        measured=list(measured),
        environment=tables.Table(tables.ENVIRONMENT_COLUMNS, list(env.items())),
    )


def write_report(ev: Evaluation, out_dir: Path) -> dict[str, Path]:
    """Write ``index.html``, ``summary.md``, ``metrics.json`` and ``images/``; return paths."""
    out_dir = Path(out_dir)
    images = out_dir / "images"
    images.mkdir(parents=True, exist_ok=True)
    env = crosscheck_environment()
    measured = load_measured()
    claims = settle_claims(ev, measured=measured)
    sections = measured_sections(measured)
    links: dict[int, dict[str, str]] = {}
    written: set[str] = set()
    for i, r in enumerate(ev.rows):
        slug = r.scene.replace("/", "-")
        names = {
            "scanline": f"{slug}-{r.technique}-scanline.png",
            "Mitsuba": f"{slug}-{r.reference}" + (f"-{r.technique}" if r.reference == "same-mesh" else "") + ".png",
        }
        for label, key in (("scanline", "scanline"), ("Mitsuba", "mitsuba")):
            if names[label] not in written:
                write_atomic(images / names[label], figures.to_png(r.images[key]))
                written.add(names[label])
        links[i] = {k: f"images/{v}" for k, v in names.items()}
    paths = {
        "html": out_dir / "index.html",
        "markdown": out_dir / "summary.md",
        "json": out_dir / "metrics.json",
    }
    write_atomic(paths["json"], json.dumps(metrics_json(ev, claims, env), indent=1).encode())
    write_atomic(paths["markdown"], summary_markdown(ev, claims, env, sections).encode())
    write_atomic(paths["html"], index_html(ev, claims, env, links, sections).encode())
    return paths


def _template():
    """The autoescaping Jinja2 environment's ``index.html.j2``, with the report's filters."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("crosscheck", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
    )
    env.filters["inline"] = tables.inline_html
    env.filters["base64_file"] = lambda path: base64.b64encode(Path(path).read_bytes()).decode()
    env.tests.update(
        heading=lambda b: isinstance(b, tables.Heading),
        table=lambda b: isinstance(b, tables.Table),
        bullets=lambda b: isinstance(b, tables.Bullets),
        figure=lambda b: isinstance(b, tables.Figure),
    )
    return env.get_template("index.html.j2")
