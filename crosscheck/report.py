"""The crosscheck report: writes what :mod:`crosscheck.evaluate` measured and
:mod:`crosscheck.claims` concluded.

:func:`write_report` writes ``index.html`` (self-contained, images embedded; from the Jinja2
template ``templates/index.html.j2``, autoescaped), ``summary.md``, ``metrics.json`` (the
schema below, read by other tools) and the full-size images beside them. Both the HTML and
the Markdown tables come from the column specs of :mod:`crosscheck.tables`; the sections
measured elsewhere (stability, fuzzing, benchmarks) from :mod:`crosscheck.measured`.

``index.html`` is also an image viewer (``docs/report.md``): per row the scanline and
reference PNGs and two buffers (:func:`encode_buffer`, 12 bits: the scanline image's linear
RGB and the row's difference), read by the inlined ``templates/viewer.js.j2`` for the linear
difference at any exposure and a hovered pixel's values. Rows larger than
:data:`VIEWER_MAX_PIXELS` keep the triptych image instead. The page fetches nothing.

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
import math
import zlib
from pathlib import Path

import numpy as np
from markupsafe import Markup, escape

from scanline.files import write_atomic

from . import antialias, figures, interpolation, shadows, tables
from . import to_mitsuba as tm
from .claims import settle_claims
from .environment import crosscheck_environment
from .evaluate import Evaluation
from .measured import load_measured, measured_sections

#: The reference kinds the report describes, in its order.
REFERENCE_KINDS = ("same-mesh", "true-surface", "exact-shadows", "physical", "area-coverage")
#: Rows whose images have at most this many pixels get the interactive viewer (every quick
#: report's: 128 px on the longer side); larger ones, the triptych image, so that a
#: full-resolution report stays a size a browser opens quickly.
VIEWER_MAX_PIXELS = 256 * 256
#: Longest side, in CSS pixels, of a viewer at zoom 1 (an integer multiple of the image's pixels).
VIEWER_SIDE = 384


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
    images, viewer_data = _image_rows(ev.rows, image_links)
    return _template().render(
        quick=ev.quick,
        reference_kinds={kind: tm.REFERENCE_DESCRIPTIONS[kind] for kind in REFERENCE_KINDS},
        claims=tables.Table(tables.CLAIM_COLUMNS, claims),
        results=tables.Table(tables.RESULT_COLUMNS, ev.rows),
        notes=ev.notes,
        images=images,
        viewers=bool(viewer_data["rows"]),
        viewer_data=viewer_data,
        psnr_plot=psnr_svg(ev.rows),
        technique_colours=TECHNIQUE_COLOURS,
        psnr_top=f"{PSNR_PLOT_TOP_DB:g}",
        measured=list(measured),
        environment=tables.Table(tables.ENVIRONMENT_COLUMNS, list(env.items())),
    )


def _image_rows(rows, image_links: dict) -> tuple[list[dict], dict]:
    """The template's image sections and the viewer's data (``#viewer-data``).

    A row with images of at most :data:`VIEWER_MAX_PIXELS` gets a viewer: the scanline and
    reference PNGs (sRGB, what is shown) and two buffers (:func:`encode_buffer`), the
    scanline image's linear RGB (shared by the rows of one render) and the row's difference
    ``scanline - reference``; the reference's values are their difference. Larger rows (a
    full-resolution report) show the triptych image.
    """
    buffers: dict[str, str] = {}
    scanline_keys: dict[int, str] = {}
    viewer_rows: list[dict] = []
    images = []
    for i, r in enumerate(rows):
        entry = {
            "anchor": tables.row_anchor(r), "scene": r.scene, "technique": r.technique,
            "reference": r.reference, "psnr": tables.fmt(r.psnr_db), "ssim": tables.fmt(r.ssim, 4),
            "flip": tables.fmt(r.flip_ldr, 4), "links": image_links.get(i, {}), "viewer": None,
            "diff_max": "n/a", "triptych_png": base64.b64encode(r.triptych_png).decode() if r.triptych_png else "",
        }  # fmt: skip
        test, ref = r.images.get("scanline"), r.images.get("mitsuba")
        if test is not None and ref is not None:
            test = np.asarray(test, np.float32)[..., :3]
            diff = test - np.asarray(ref, np.float32)[..., :3]
            entry["diff_max"] = f"{float(np.abs(diff).max()):.4g}"
            h, w = test.shape[:2]
            if h * w <= VIEWER_MAX_PIXELS:
                if id(r.images["scanline"]) not in scanline_keys:  # one buffer per scanline render
                    scanline_keys[id(r.images["scanline"])] = key = f"s{len(scanline_keys)}"
                    buffers[key] = encode_buffer(test)
                buffers[f"d{i}"] = encode_buffer(diff)
                scale = max(1, VIEWER_SIDE // max(w, h))
                entry.update(
                    viewer=len(viewer_rows), width=w, height=h, view_width=w * scale, view_height=h * scale,
                    scanline_png=base64.b64encode(figures.to_png(test)).decode(),
                    reference_png=base64.b64encode(figures.to_png(ref)).decode(),
                )  # fmt: skip
                viewer_rows.append({"width": w, "height": h, "scanline": scanline_keys[id(r.images["scanline"])],
                                    "difference": f"d{i}"})  # fmt: skip
        images.append(entry)
    return images, {"rows": viewer_rows, "buffers": buffers, "magma": _magma_b64()}


#: Bits of the viewer's buffers: each value is kept to 1/4095 of its buffer's largest.
BUFFER_BITS = 12


def encode_buffer(rgb: np.ndarray, *, bits: int = BUFFER_BITS) -> dict:
    """An (H, W, 3) linear image as the viewer reads it (``viewer.js.j2``'s ``decode``).

    Each value becomes a whole multiple of ``scale`` (the largest magnitude over
    ``2**bits - 1``: 12 bits keep every value to 1/8190 of the largest, signed or not); each
    channel's plane of codes, row after row, becomes the differences of successive codes
    (smooth shading gives small numbers), as little-endian int16 with all high bytes before
    all low bytes, zlib-deflated, base64: on the quick report about 60 % of the bytes of float16.

    Returns
    -------
    dict
        ``{"scale": float, "data": str}``.
    """
    rgb = np.asarray(rgb, np.float64)[..., :3]
    top = float(np.abs(rgb).max()) if rgb.size else 0.0
    scale = top / (2**bits - 1) if top > 0.0 else 1.0
    codes = np.rint(rgb / scale).astype(np.int32).reshape(-1, 3).T  # (3, H*W) planes
    steps = np.diff(codes, axis=1, prepend=0).astype("<i2").ravel()
    pairs = steps.view(np.uint8).reshape(-1, 2)
    packed = np.concatenate([pairs[:, 1], pairs[:, 0]]).tobytes()
    return {"scale": scale, "data": base64.b64encode(zlib.compress(packed, 9)).decode()}


def decode_buffer(buffer: dict, *, height: int, width: int) -> np.ndarray:
    """The inverse of :func:`encode_buffer` (what the page computes): (H, W, 3) float64."""
    packed = np.frombuffer(zlib.decompress(base64.b64decode(buffer["data"])), np.uint8)
    n = packed.size // 2
    steps = ((packed[:n].astype(np.uint16) << 8) | packed[n:]).view(np.int16).astype(np.int64)
    codes = np.cumsum(steps.reshape(3, -1), axis=1)
    return (codes.T * buffer["scale"]).reshape(height, width, 3)


#: Colours of the techniques in the PSNR plot (matplotlib's tab10).
TECHNIQUE_COLOURS = {"flat": "#1f77b4", "gouraud": "#ff7f0e", "phong": "#2ca02c"}
#: Top of the PSNR plot's axis: higher (and infinite) PSNRs are drawn on it, as triangles.
PSNR_PLOT_TOP_DB = 100.0


def psnr_svg(rows) -> Markup:
    """An inline SVG plot of every row's LDR PSNR: one column per scene, one mark per row.

    Colour is the technique (:data:`TECHNIQUE_COLOURS`), a filled disc ``same-mesh`` (or
    ``exact-shadows``, which replaces it on a scene rendered with shadows), a ring
    ``true-surface`` (other kinds a square); a PSNR above :data:`PSNR_PLOT_TOP_DB` (or
    infinite) is a triangle on the top line. Each mark links to its row's images and has the
    row and its value as its tooltip.
    """
    scenes = list(dict.fromkeys(r.scene for r in rows))
    if not scenes:
        return Markup("")
    column, left, top, height, bottom = 40, 44, 12, 200, 150
    width = left + column * len(scenes) + 120  # room for the last slanted scene name
    y_of = lambda db: top + height * (1.0 - min(db, PSNR_PLOT_TOP_DB) / PSNR_PLOT_TOP_DB)  # noqa: E731
    out = [f'<svg id="psnr-plot" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{top + height + bottom}" '
           f'font-size="11" font-family="sans-serif" role="img" aria-label="LDR PSNR of every row">']  # fmt: skip
    for db in range(0, int(PSNR_PLOT_TOP_DB) + 1, 20):
        y = y_of(db)
        out.append(f'<line x1="{left}" x2="{width - 120}" y1="{y:.1f}" y2="{y:.1f}" stroke="#ddd"/>'
                   f'<text x="{left - 4}" y="{y + 4:.1f}" text-anchor="end">{db}</text>')  # fmt: skip
    out.append(f'<text x="10" y="{top + height / 2:.0f}" transform="rotate(-90 10 {top + height / 2:.0f})" '
               'text-anchor="middle">PSNR dB (LDR)</text>')  # fmt: skip
    offsets = {t: (k - 1) * 8 for k, t in enumerate(TECHNIQUE_COLOURS)}
    for k, scene in enumerate(scenes):
        x0 = left + column * (k + 0.5)
        out.append(f'<text x="{x0:.1f}" y="{top + height + 14}" transform="rotate(40 {x0:.1f} {top + height + 14})">'
                   f"{escape(scene)}</text>")  # fmt: skip
    for r in rows:
        if not isinstance(r.psnr_db, float) or math.isnan(r.psnr_db):
            continue
        x = left + column * (scenes.index(r.scene) + 0.5) + offsets.get(r.technique, 0)
        y = y_of(r.psnr_db)
        colour = TECHNIQUE_COLOURS.get(r.technique, "#777")
        if r.psnr_db > PSNR_PLOT_TOP_DB:
            mark = f'<path d="M{x:.1f} {y - 5:.1f} l4 7 h-8 z" fill="{colour}"/>'
        elif r.reference in tm.SAME_MESH_KINDS:
            mark = f'<circle cx="{x:.1f}" cy="{y:.1f}" r="3.5" fill="{colour}"/>'
        elif r.reference == "true-surface":
            mark = f'<circle cx="{x:.1f}" cy="{y:.1f}" r="3.5" fill="white" stroke="{colour}" stroke-width="1.6"/>'
        else:
            mark = f'<rect x="{x - 3:.1f}" y="{y - 3:.1f}" width="6" height="6" fill="{colour}"/>'
        label = escape(f"{r.scene} {r.technique} vs {r.reference}: {tables.fmt(r.psnr_db)} dB")
        out.append(f'<a class="mark" href="#{escape(tables.row_anchor(r))}"><title>{label}</title>{mark}</a>')
    out.append("</svg>")
    return Markup("".join(out))


def _magma_b64() -> str:
    """matplotlib's ``magma`` as 256 RGB byte triples, base64: the difference's colour map."""
    from matplotlib import colormaps

    lut = colormaps["magma"](np.linspace(0.0, 1.0, 256))[:, :3]
    return base64.b64encode((lut * 255.0 + 0.5).astype(np.uint8).tobytes()).decode()


def transparency_section(ev: Evaluation) -> tables.Section | None:
    """The Transparency section: claim 5's physical-reference comparison and claim 4's overhead.

    Per kind of glass (hollow, solid) the fitted parameters and, per scene, the LDR PSNR of the
    linear and of the Kay-Greenberg render against the physical reference and which is closer
    (:mod:`crosscheck.physical`); then the timing sphere's transparent over opaque times.
    None when neither study ran.
    """
    study, timing = ev.transparency, ev.timing.get("transparency")
    if not study and not timing:
        return None
    blocks: list = []
    if study:
        blocks.append(
            "The physical reference renders each closed transparent object of a scene as an index-matched shell of "
            f"absorbing, glowing medium (sigma {_rgb(study['sigma'])} per world unit, linear RGB; Beer-Lambert along "
            "the ray's path through it, no refraction, on the scanline renderer's own polygons), with the glass "
            "lit by ambient light only so that both models differ from it only by their transmittance law. The "
            f"linear kt and the Kay-Greenberg kt_min, kt_max and p are fitted on `{study['fit_scene']}` "
            "(least squares, grid search) and tested unchanged on the other scenes. Hollow glass is a vessel whose "
            f"inner surface is the object scaled by {1 - study['wall_fraction']:g} about its centre (the thesis' "
            "drinking glass: claim 5's verdict); solid glass is filled (thickest through the centre: shown for "
            "contrast)."
        )
        for wall, st in study["walls"].items():
            f = st["fitted"]
            blocks.append(tables.Heading(f"{wall.capitalize()} glass"))
            blocks.append(
                f"Fitted: linear kt {_rgb(f['linear_kt'])}; Kay-Greenberg kt_min {_rgb(f['kt_min'])}, "
                f"kt_max {_rgb(f['kt_max'])}, p {f['kt_power']:g}."
            )
            rows = [
                (sid, v["role"], "yes" if v["curved"] else "no", f"{v['width']}x{v['height']}",
                 tables.fmt(v["linear_psnr_db"]), tables.fmt(v["kay_greenberg_psnr_db"]),
                 tables.fmt(v["kay_greenberg_psnr_db"] - v["linear_psnr_db"]), v["closer"])
                for sid, v in st["scenes"].items()
            ]  # fmt: skip
            header = ("scene", "role", "curved", "size", "linear PSNR dB", "Kay-Greenberg PSNR dB",
                      "difference dB", "closer")  # fmt: skip
            blocks.append(tables.simple_table(header, rows))
    if timing:
        blocks.append(tables.Heading("Cost (claim 4)"))
        rows = [(t, tables.fmt(v["opaque_ms"]), tables.fmt(v["transparent_ms"]), f"x{v['ratio']:.2f}")
                for t, v in timing.items() if isinstance(v, dict)]  # fmt: skip
        blocks.append(
            f"`{timing['scene']}` opaque against the same sphere with linear kt = 0.5, one thread, CPU time, "
            "best of interleaved renders (the thesis: x1.71 flat, x1.63 Gouraud, x1.79 Phong)."
        )
        blocks.append(tables.simple_table(("technique", "opaque ms", "transparent ms", "ratio"), rows))
    return tables.Section("Transparency", blocks)


def _rgb(values) -> str:
    return "(" + ", ".join(f"{float(v):.2f}" for v in values) + ")"


def write_report(ev: Evaluation, out_dir: Path) -> dict[str, Path]:
    """Write ``index.html``, ``summary.md``, ``metrics.json`` and ``images/``; return paths."""
    out_dir = Path(out_dir)
    images = out_dir / "images"
    images.mkdir(parents=True, exist_ok=True)
    env = crosscheck_environment()
    measured = load_measured()
    claims = settle_claims(ev, measured=measured)
    sections = measured_sections(measured)
    if (transparency := transparency_section(ev)) is not None:
        sections = [transparency, *sections]
    if (inside_polygons := interpolation.section(ev.interpolation)) is not None:
        sections = [*sections, inside_polygons]
    if (subpixels := antialias.section(ev.antialias, images=images)) is not None:
        sections = [*sections, subpixels]
    if (shadowed := shadows.section(ev.shadows, images=images)) is not None:
        sections = [*sections, shadowed]
    links: dict[int, dict[str, str]] = {}
    written: set[str] = set()
    for i, r in enumerate(ev.rows):
        slug = r.scene.replace("/", "-")
        by_technique = f"-{r.technique}" if r.reference in tm.SAME_MESH_KINDS else ""
        names = {
            "scanline": f"{slug}-{r.technique}-scanline.png",
            "Mitsuba": f"{slug}-{r.reference}{by_technique}.png",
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
    """``index.html.j2`` in crosscheck's template environment, with the report's filters."""
    env = tables.template_environment()
    env.filters["base64_file"] = lambda path: base64.b64encode(Path(path).read_bytes()).decode()
    env.tests.update(
        heading=lambda b: isinstance(b, tables.Heading),
        table=lambda b: isinstance(b, tables.Table),
        bullets=lambda b: isinstance(b, tables.Bullets),
        figure=lambda b: isinstance(b, tables.Figure),
    )
    return env.get_template("index.html.j2")
