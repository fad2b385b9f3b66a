"""Report sections built from measurements on disk: stability (issue 5) and benchmarks (issue 4).

The crosscheck report renders scenes itself; the long measurements are made elsewhere and
saved as JSON in the checkout's ``benchmarks/results/`` (found from the package, not the
working directory: :func:`crosscheck.locations.results_folder`): ``stability.json`` by ``benchmarks/stability.py``,
``fuzz.json`` by ``make stress``, ``latest.json`` and its plots by ``make bench``. This module
reads whichever exist and turns them into :class:`~crosscheck.tables.Section` records (title,
paragraphs, tables as column specs and rows, figures), which the Markdown writer and the HTML
template both render, each stating the command that produced it and when. A missing file
gives a one-line section saying which command makes it: nothing is invented.
"""

from __future__ import annotations

import json
from pathlib import Path

from . import locations
from .tables import Column, Figure, Heading, Section, Table, parse_markdown, section_markdown

RESULTS = Path("benchmarks") / "results"


def load_measured(root: Path | None = None) -> dict:
    """Read the result files that exist under ``root/benchmarks/results``.

    ``root`` is the checkout the package lives in by default. Outside a checkout there is no
    folder to read: ``folder`` is None and every section says so.
    """
    folder = locations.results_folder() if root is None else Path(root) / RESULTS
    out: dict = {"folder": None if folder is None else str(folder)}
    if folder is None:
        out["plots"] = {}
        return out
    for name in ("stability", "fuzz", "latest"):
        path = folder / f"{name}.json"
        if path.is_file():
            try:
                out[name] = json.loads(path.read_text())
            except (OSError, ValueError):
                out[name] = None  # unreadable: reported as missing below
    out["plots"] = {p.stem: p for p in (folder / "scaling.png", folder / "pareto.png") if p.is_file()}
    return out


#: What a section says when the package is installed outside a checkout of the project.
OUTSIDE_CHECKOUT = (
    "No measurements to read: the crosscheck package is not in a checkout of the project, so "
    "there is no `benchmarks/results/` (run the report from a checkout, after `make bench` and `make stress`)."
)


def claim_7(measured: dict) -> dict | None:
    """The thesis' claim 7 (incremental calculation accumulates error), from the drift study:
    ``{"measured", "verdict"}`` (the statement is :data:`crosscheck.claims.CLAIMS`' entry).

    Confirmed when, without re-seeding, float32 stepping misses the targets at some height
    (the risk is real) — and the report says how the design bounds it (the kernel's figures).
    None when no drift study is on disk.
    """
    stability = measured.get("stability")
    if not stability or not stability.get("drift"):
        return None
    rows = stability["drift"]
    targets = stability["targets"]
    one_band = [r for r in rows if r["band_mode"] == "one-band"]
    banded = [r for r in rows if r["band_mode"] != "one-band"]
    if not one_band or not banded:
        return None
    f32_x = max(r["f32_x_px"] for r in one_band)
    f32_depth = max(r["f32_depth_rel"] for r in one_band)
    tallest = max(r["height"] for r in one_band)
    banded_f32_x = max(r["f32_x_px"] for r in banded)
    kernel_depth = max(r["kernel_depth_rel"] for r in rows)
    f64_x = max(r["f64_x_px"] for r in one_band)
    risk = f32_x > targets["x_px"] or f32_depth > targets["relative"]
    measured_text = (
        f"Edges stepped incrementally over up to {tallest} scanlines, compared with their exact "
        f"values at every line: single precision without re-seeding drifts to {f32_x:.2g} px in x "
        f"and {f32_depth:.2g} relative in depth (targets {targets['x_px']:g} px, "
        f"{targets['relative']:g}); re-seeded every 64 lines it stays at {banded_f32_x:.2g} px. The "
        f"renderer steps in double precision ({f64_x:.2g} px at worst without bands) and re-seeds "
        f"per band, and its output depth is within {kernel_depth:.2g} of the exact ray-plane depth "
        f"(float32 output rounding). Source: {stability.get('created', '?')}, benchmarks/stability.py."
    )
    return {"measured": measured_text, "verdict": "confirmed" if risk else "refuted"}


def _g(value, digits=2) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def _col(title: str, key: str, show=str) -> Column:
    return Column(title, lambda r: show(r[key]))


DRIFT_COLUMNS = (
    _col("height", "height"),
    _col("bands", "band_mode"),
    _col("shading", "shading"),
    _col("kernel depth (rel)", "kernel_depth_rel", _g),
    _col("kernel colour (rel)", "kernel_colour_rel", _g),
    _col("kernel normal (abs)", "kernel_normal_abs", _g),
    _col("coverage mismatches", "kernel_coverage_mismatch"),
    _col("float64 replica x (px)", "f64_x_px", _g),
    _col("float32 replica x (px)", "f32_x_px", _g),
    _col("float32 replica depth (rel)", "f32_depth_rel", _g),
)
DEGENERATE_COLUMNS = (
    _col("case", "case"),
    _col("result", "what"),
    _col("why", "why"),
    _col("passed", "passed", lambda passed: "yes" if passed else "NO"),
)
FUZZ_COLUMNS = (
    _col("inputs", "kind"),
    _col("tried", "tried"),
    _col("loaded and rendered", "rendered"),
    _col("rejected with one line", "rejected"),
    _col("crashes", "crashes"),
)


def stability_section(measured: dict) -> Section:
    """Issue 5's figures: incremental drift, degenerate geometry, determinism, fuzzing."""
    stability, fuzz = measured.get("stability"), measured.get("fuzz")
    blocks: list = []
    if measured.get("folder") is None:
        blocks.append(OUTSIDE_CHECKOUT)
    elif not stability:
        blocks.append("No stability figures on disk: run `make stress` (or `python -m benchmarks.stability`).")
    else:
        same = sum(1 for r in stability.get("determinism", []) if r["identical"])
        blocks += [
            f"From `benchmarks/stability.py`, {stability.get('created', '?')}. Targets: x within "
            f"{stability['targets']['x_px']:g} px, depth and colour within "
            f"{stability['targets']['relative']:g} relative.",
            Heading("Incremental drift: maximum error against height"),
            Table(DRIFT_COLUMNS, stability["drift"]),
            Heading("Degenerate geometry"),
            Table(DEGENERATE_COLUMNS, stability["degenerate"]),
            f"Crashes (an exception, NaN or infinity in any output): **{stability.get('crashes', '?')}**.",
            f"Determinism: {same} of {len(stability.get('determinism', []))} comparisons bit-identical.",
        ]
    blocks.append(Heading("Hostile input (fuzzing the scene and mesh loaders)"))
    if measured.get("folder") is None:
        pass  # said once above
    elif not fuzz:
        blocks.append("No fuzz figures on disk: run `make stress`.")
    else:
        kinds = [{"kind": kind, **r} for kind, r in fuzz["kinds"].items()]
        total = {"kind": "**total**", **fuzz["total"]}
        total["crashes"] = f"**{total['crashes']}**"
        blocks += [Table(FUZZ_COLUMNS, kinds + [total]), f"Command: `{fuzz.get('command', 'make stress')}`."]
    return Section("Stability (issue 5)", blocks)


def benchmarks_section(measured: dict) -> Section:
    """Issue 4's figures: ``latest.md`` of ``make bench`` as blocks, and its plots."""
    latest = measured.get("latest")
    if measured.get("folder") is None:
        return Section("Performance (issue 4)", [OUTSIDE_CHECKOUT])
    if not latest:
        return Section("Performance (issue 4)", ["No benchmark results on disk: run `make bench`."])
    md = Path(measured["folder"]) / "latest.md"
    body = md.read_text().split("\n", 1)[1] if md.is_file() else ""
    blocks: list = [
        f"From `make bench` (`benchmarks/run_all.py`), {latest.get('date', '?')}"
        f"{' (quick run)' if latest.get('quick') else ''}."
    ]
    blocks += parse_markdown(body)
    blocks += [Figure(name, Path(path)) for name, path in measured["plots"].items()]
    return Section("Performance (issue 4)", blocks)


def measured_sections(measured: dict) -> list[Section]:
    """The report's sections measured elsewhere, in the order shown."""
    return [stability_section(measured), benchmarks_section(measured)]


def stability_markdown(measured: dict) -> str:
    return section_markdown(stability_section(measured))


def benchmarks_markdown(measured: dict) -> str:
    return section_markdown(benchmarks_section(measured))
