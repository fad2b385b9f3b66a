"""Report sections built from measurements on disk: stability (issue 5) and benchmarks (issue 4).

The crosscheck report renders scenes itself; the long measurements are made elsewhere and
saved as JSON (``benchmarks/results/``): ``stability.json`` by ``benchmarks/stability.py``,
``fuzz.json`` by ``make stress``, ``latest.json`` and its plots by ``make bench``. This module
reads whichever exist and turns them into Markdown and HTML sections, each stating the
command that produced it and when. A missing file gives a one-line section saying which
command makes it: nothing is invented.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

RESULTS = Path("benchmarks") / "results"


def load_measured(root: Path = Path(".")) -> dict:
    """Read the result files that exist under ``root/benchmarks/results``."""
    folder = root / RESULTS
    out: dict = {"folder": str(folder)}
    for name in ("stability", "fuzz", "latest"):
        path = folder / f"{name}.json"
        if path.is_file():
            try:
                out[name] = json.loads(path.read_text())
            except (OSError, ValueError):
                out[name] = None  # unreadable: reported as missing below
    out["plots"] = {p.stem: p for p in (folder / "scaling.png", folder / "pareto.png") if p.is_file()}
    return out


def claim_7(measured: dict) -> dict | None:
    """The thesis' claim 7 (incremental calculation accumulates error), from the drift study.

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
    return {
        "id": 7,
        "statement": "Incremental (coherence-based) calculation risks accumulating error.",
        "measured": measured_text,
        "verdict": "confirmed" if risk else "refuted",
    }


def _g(value, digits=2) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def stability_markdown(measured: dict) -> str:
    stability, fuzz = measured.get("stability"), measured.get("fuzz")
    out = ["## Stability (issue 5)", ""]
    if not stability:
        out += ["No stability figures on disk: run `make stress` (or `python benchmarks/stability.py`).", ""]
    else:
        out += [
            f"From `benchmarks/stability.py`, {stability.get('created', '?')}. Targets: x within "
            f"{stability['targets']['x_px']:g} px, depth and colour within "
            f"{stability['targets']['relative']:g} relative.",
            "",
            "### Incremental drift: maximum error against height",
            "",
            "| height | bands | shading | kernel depth (rel) | kernel colour (rel) | kernel normal (abs) "
            "| coverage mismatches | float64 replica x (px) | float32 replica x (px) | float32 replica depth (rel) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in stability["drift"]:
            out.append(
                f"| {r['height']} | {r['band_mode']} | {r['shading']} | {_g(r['kernel_depth_rel'])} | "
                f"{_g(r['kernel_colour_rel'])} | {_g(r['kernel_normal_abs'])} | {r['kernel_coverage_mismatch']} | "
                f"{_g(r['f64_x_px'])} | {_g(r['f32_x_px'])} | {_g(r['f32_depth_rel'])} |"
            )
        out += ["", "### Degenerate geometry", "", "| case | result | why | passed |", "|---|---|---|---|"]
        for r in stability["degenerate"]:
            out.append(f"| {r['case']} | {r['what']} | {r['why']} | {'yes' if r['passed'] else 'NO'} |")
        out += ["", f"Crashes (an exception, NaN or infinity in any output): **{stability.get('crashes', '?')}**.", ""]
        same = sum(1 for r in stability.get("determinism", []) if r["identical"])
        out += [f"Determinism: {same} of {len(stability.get('determinism', []))} comparisons bit-identical.", ""]
    out += ["### Hostile input (fuzzing the scene and mesh loaders)", ""]
    if not fuzz:
        out += ["No fuzz figures on disk: run `make stress`.", ""]
    else:
        out += ["| inputs | tried | loaded and rendered | rejected with one line | crashes |", "|---|---|---|---|---|"]
        for kind, r in fuzz["kinds"].items():
            out.append(f"| {kind} | {r['tried']} | {r['rendered']} | {r['rejected']} | {r['crashes']} |")
        t = fuzz["total"]
        out += [f"| **total** | {t['tried']} | {t['rendered']} | {t['rejected']} | **{t['crashes']}** |", "",
                f"Command: `{fuzz.get('command', 'make stress')}`.", ""]  # fmt: skip
    return "\n".join(out)


def benchmarks_markdown(measured: dict) -> str:
    latest = measured.get("latest")
    out = ["## Performance (issue 4)", ""]
    if not latest:
        return "\n".join(out + ["No benchmark results on disk: run `make bench`.", ""])
    md = Path(measured["folder"]) / "latest.md"
    body = md.read_text().split("\n", 1)[1] if md.is_file() else ""
    out += [f"From `make bench` (`benchmarks/run_all.py`), {latest.get('date', '?')}"
            f"{' (quick run)' if latest.get('quick') else ''}.", "", body.replace("\n## ", "\n### ")]  # fmt: skip
    for name, path in measured["plots"].items():
        out.append(f"![{name}]({path})")
    return "\n".join(out) + "\n"


def measured_html(measured: dict) -> str:
    """Both sections as HTML (tables as preformatted Markdown, plots embedded)."""
    import html

    parts = []
    for section in (stability_markdown(measured), benchmarks_markdown(measured)):
        title, _, rest = section.partition("\n")
        text = "\n".join(line for line in rest.splitlines() if not line.startswith("!["))
        parts.append(f"<h2>{html.escape(title.lstrip('# '))}</h2><pre>{html.escape(text)}</pre>")
    for name, path in measured.get("plots", {}).items():
        data = base64.b64encode(Path(path).read_bytes()).decode()
        image = f'<img alt="{name}" src="data:image/png;base64,{data}">'
        parts.append(f"<figure>{image}<figcaption>{name}</figcaption></figure>")
    return "\n".join(parts)
