"""A sweep's report: ``summary.md``, ``index.html`` and the figures, from its rows.

Per scene and reference kind, one figure: error against time (log), PSNR above and FLIP below,
one panel per image size; every scanline setting a marker (colour: technique), Mitsuba's spp
curve a line (one per reference image: a ``same-mesh`` reference has the normals of a
technique), the Pareto front of the panel (no other point both faster and closer) ringed.

The time ratio at equal error (thesis claim 6 for every setting): for each scanline row, the
time Mitsuba needs on the same reference to reach the same PSNR (or FLIP), read off its spp
curve by interpolating log time linearly in the error between the two spp that bracket it,
over the scanline time. Where the scanline error is beyond the curve's ends the ratio is a
bound: ``<`` when Mitsuba's fewest spp already does better, ``>`` when its most spp does not.

How many tasks shared a machine when each time was taken (:func:`shared_counts`): the most
task intervals (start to end, on the same host) that overlap at any instant of the row's own
task, from the start and end times every task records.
"""

from __future__ import annotations

import base64
import io
import math
from collections import defaultdict
from pathlib import Path

from scanline.files import write_atomic

from .. import tables
from .. import to_mitsuba as tm
from ..tables import Column, Table, fmt
from .spec import Sweep

METRICS = (("psnr_db", "PSNR (dB)", True), ("flip_ldr", "FLIP", False))  # name, label, higher is better
COLOURS = {"flat": "tab:blue", "gouraud": "tab:green", "phong": "tab:red"}


# --- analysis ------------------------------------------------------------------------------------


def shared_counts(rows: list[dict], references: list[dict]) -> dict[str, int]:
    """Row id -> the most tasks that ran at once on its host during its task (itself included)."""
    intervals = {}
    for r in [*rows, *references]:  # a scanline task's rows share one interval
        intervals[(r["host"], r["pid"], r["started_at"])] = (r["host"], r["started_at"], r["finished_at"])
    by_host = defaultdict(list)
    for host, start, end in intervals.values():
        by_host[host].append((start, end))
    out = {}
    for r in rows:
        mine = (r["started_at"], r["finished_at"])
        overlapping = [(max(s, mine[0]), min(e, mine[1])) for s, e in by_host[r["host"]] if s < mine[1] and e > mine[0]]
        events = sorted(
            [(s, 1) for s, _ in overlapping] + [(e, -1) for _, e in overlapping], key=lambda x: (x[0], x[1])
        )
        running = most = 0
        for _, step in events:
            running += step
            most = max(most, running)
        out[r["id"]] = max(most, 1)
    return out


def pareto_front(points: list[tuple[float, float]], *, higher_is_better: bool) -> list[int]:
    """Indices of the points (time, error) that no other point beats on both (ties kept)."""
    sign = 1.0 if higher_is_better else -1.0
    front = []
    for i, (t, e) in enumerate(points):
        if not (math.isfinite(t) and math.isfinite(e)):
            continue
        dominated = any(
            t2 <= t and sign * e2 >= sign * e and (t2 < t or sign * e2 > sign * e)
            for j, (t2, e2) in enumerate(points) if j != i and math.isfinite(t2) and math.isfinite(e2)
        )  # fmt: skip
        if not dominated:
            front.append(i)
    return front


def equal_error_time(curve: list[tuple[int, float, float]], target: float, *, higher_is_better: bool):
    """Mitsuba's time (ms) to reach ``target`` on a curve of (spp, time_ms, error), and ``"="``,
    ``"<"`` (its fewest spp already does better) or ``">"`` (its most spp does not reach it)."""
    sign = 1.0 if higher_is_better else -1.0
    curve = sorted(curve)
    if not curve or not math.isfinite(target):
        return math.nan, "="
    for i, (_, t, e) in enumerate(curve):
        if sign * e >= sign * target:
            if i == 0:
                return t, "<"
            _, t0, e0 = curve[i - 1]
            f = (target - e0) / (e - e0)
            return math.exp(math.log(t0) + f * (math.log(t) - math.log(t0))), "="
    return curve[-1][1], ">"


def setting_label(row: dict) -> str:
    """A row's setting beyond its size, as the tables show it."""
    extra = [f"{k}={v}" for k, v in row["settings"].items() if k != "scale"]
    if row["renderer"] == "mitsuba":
        return f"mitsuba {row['spp']} spp" + (f" ({row['technique']} normals)" if row["technique"] else "")
    return " ".join([row["technique"], *extra])


def ratio_rows(rows: list[dict]) -> list[dict]:
    """The time-ratio-at-equal-error table: one entry per scanline row."""
    curves = defaultdict(list)
    for r in rows:
        if r["renderer"] == "mitsuba":
            curves[r["reference_key"]].append(r)
    out = []
    for r in rows:
        if r["renderer"] != "scanline":
            continue
        entry = {"row": r}
        for metric, _, higher in METRICS:
            curve = [(m["spp"], m["time_ms"], m[metric]) for m in curves[r["reference_key"]]]
            t, how = equal_error_time(curve, r[metric], higher_is_better=higher)
            entry[metric] = (t, how, t / r["time_ms"] if r["time_ms"] > 0 else math.nan)
        out.append(entry)
    return out


def panels(rows: list[dict]) -> dict:
    """(scene, reference kind) -> {(width, height): [rows]}, in the rows' order."""
    out: dict = defaultdict(lambda: defaultdict(list))
    for r in rows:
        out[(r["scene"], r["reference"])][(r["width"], r["height"])].append(r)
    return out


def front_labels(rows: list[dict]) -> list[dict]:
    """Per scene, reference kind, size and metric: the settings on the Pareto front, fastest first."""
    out = []
    for (scene, kind), sizes in panels(rows).items():
        for (w, h), group in sizes.items():
            for metric, label, higher in METRICS:
                front = pareto_front([(r["time_ms"], r[metric]) for r in group], higher_is_better=higher)
                chosen = sorted((group[i] for i in front), key=lambda r: r["time_ms"])
                out.append({"scene": scene, "reference": kind, "size": f"{w}x{h}", "metric": label,
                            "front": "; ".join(f"{setting_label(r)} ({fmt(r['time_ms'], 1)} ms, "
                                               f"{fmt(r[metric], 2 if higher else 4)})" for r in chosen)})  # fmt: skip
    return out


# --- figures -------------------------------------------------------------------------------------


def figure_png(scene: str, kind: str, sizes: dict) -> bytes:
    """The error-against-time figure of one scene and reference kind (see the module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    columns = sorted(sizes)
    fig, axes = plt.subplots(len(METRICS), len(columns), figsize=(4.2 * len(columns), 6.4), squeeze=False)
    for c, size in enumerate(columns):
        group = sizes[size]
        for m, (metric, label, higher) in enumerate(METRICS):
            ax = axes[m][c]
            curves = defaultdict(list)
            for r in group:
                if r["renderer"] == "mitsuba":
                    curves[r["technique"]].append(r)
            for technique, curve in curves.items():
                curve.sort(key=lambda r: r["spp"])
                name = "Mitsuba spp" + (f" ({technique} normals)" if technique else "")
                ax.plot([r["time_ms"] for r in curve], [r[metric] for r in curve], "-", color="0.45",
                        marker=".", lw=1, label=name, alpha=0.8 if technique in (None, "phong") else 0.4)  # fmt: skip
                for r in curve:
                    ax.annotate(str(r["spp"]), (r["time_ms"], r[metric]), fontsize=6, color="0.35",
                                xytext=(2, 2), textcoords="offset points")  # fmt: skip
            for r in group:
                if r["renderer"] == "scanline":
                    ax.plot([r["time_ms"]], [r[metric]], "o", ms=6, color=COLOURS.get(r["technique"], "k"))
            front = pareto_front([(r["time_ms"], r[metric]) for r in group], higher_is_better=higher)
            ax.plot([group[i]["time_ms"] for i in front], [group[i][metric] for i in front], "o", ms=11,
                    mfc="none", mec="k", label="Pareto front")  # fmt: skip
            ax.set_xscale("log")
            ax.grid(True, which="both", lw=0.3)
            ax.set_xlabel("time (ms, log)")
            ax.set_ylabel(label)
            ax.set_title(f"{size[0]}x{size[1]}", fontsize=9)
    techniques = {r["technique"] for group in sizes.values() for r in group if r["renderer"] == "scanline"}
    legend = {f"scanline {t}": plt.Line2D([], [], ls="", marker="o", color=c) for t, c in COLOURS.items()
              if t in techniques}  # fmt: skip
    for row in axes:
        for ax in row:
            ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
                legend.setdefault(label, handle)
    fig.legend(list(legend.values()), list(legend), loc="upper center", ncol=4, fontsize=7, frameon=False,
               bbox_to_anchor=(0.5, 0.965))  # fmt: skip
    fig.suptitle(f"{scene} against {kind} (LDR)", y=0.995, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


# --- tables --------------------------------------------------------------------------------------


def _ratio_text(entry, metric: str) -> str:
    t, how, ratio = entry[metric]
    prefix = "" if how == "=" else how + " "
    return f"{prefix}{fmt(t, 1)}"


def _ratio(entry, metric: str) -> str:
    t, how, ratio = entry[metric]
    prefix = "" if how == "=" else how + " "
    return f"{prefix}{fmt(ratio, 2)}"


RATIO_COLUMNS = (
    Column("scene", lambda e: e["row"]["scene"]),
    Column("reference", lambda e: e["row"]["reference"]),
    Column("size", lambda e: f"{e['row']['width']}x{e['row']['height']}"),
    Column("setting", lambda e: setting_label(e["row"])),
    Column("scanline ms", lambda e: fmt(e["row"]["time_ms"], 2)),
    Column("PSNR dB", lambda e: fmt(e["row"]["psnr_db"])),
    Column("Mitsuba ms at equal PSNR", lambda e: _ratio_text(e, "psnr_db")),
    Column("ratio (PSNR)", lambda e: _ratio(e, "psnr_db"), strong=True),
    Column("FLIP", lambda e: fmt(e["row"]["flip_ldr"], 4)),
    Column("Mitsuba ms at equal FLIP", lambda e: _ratio_text(e, "flip_ldr")),
    Column("ratio (FLIP)", lambda e: _ratio(e, "flip_ldr"), strong=True),
)
FRONT_COLUMNS = tuple(Column(t, lambda e, k=k: e[k]) for t, k in (
    ("scene", "scene"), ("reference", "reference"), ("size", "size"), ("metric", "metric"),
    ("Pareto front (fastest first: time, error)", "front"),
))  # fmt: skip
ROW_COLUMNS = (
    Column("scene", lambda r: r["scene"]),
    Column("reference", lambda r: r["reference"]),
    Column("size", lambda r: f"{r['width']}x{r['height']}"),
    Column("setting", setting_label),
    Column("PSNR dB", lambda r: fmt(r["psnr_db"])),
    Column("SSIM", lambda r: fmt(r["ssim"], 4)),
    Column("FLIP", lambda r: fmt(r["flip_ldr"], 4)),
    Column("time ms", lambda r: fmt(r["time_ms"], 2)),
    Column("tasks on host", lambda r: str(r["shared"])),
    Column("host CPUs", lambda r: str(r["cpus_usable"] or r["cpu_count"])),
    Column("load (1 min)", lambda r: fmt(r["load_1m"], 2) if r["load_1m"] is not None else "n/a"),
)


def timing_note(rows: list[dict]) -> str:
    """How honest the times are: how many rows were timed with at most one task per core."""
    if not rows:
        return "No rows yet."
    per_core = [r for r in rows if r["shared"] * r["threads"] <= (r["cpus_usable"] or r["cpu_count"] or 1)]
    most = max(rows, key=lambda r: r["shared"])
    hosts = sorted({r["host"] for r in rows})
    return (
        f"{len(per_core)} of {len(rows)} rows were timed with at most one task per core (tasks running on the "
        f"host at once x {rows[0]['threads']} thread(s) per task <= the host's usable CPUs); the most tasks "
        f"sharing a host was {most['shared']} on {most['cpus_usable'] or most['cpu_count']} CPUs. "
        f"Hosts: {', '.join(hosts)}. {_load_text(rows)} Claims should read timings from a pass with one task "
        "per core on an otherwise idle machine."
    )


def _load_text(rows: list[dict]) -> str:
    """The busiest load average any task saw at its start, against its host's CPUs."""
    loaded = [r for r in rows if r["load_1m"] is not None]
    if not loaded:
        return "No load average was recorded."
    top = max(loaded, key=lambda r: r["load_1m"] / (r["cpus_usable"] or r["cpu_count"] or 1))
    cpus = top["cpus_usable"] or top["cpu_count"]
    busy = " (more than its CPUs: other processes competed with the tasks)" if top["load_1m"] > cpus else ""
    return f"The highest 1-minute load average a task saw at its start was {top['load_1m']:.2f} on {cpus} CPUs{busy}."


#: Worker counts of the simulated wall time in the summary (:func:`scaling_note`).
SIMULATED_WORKERS = (1, 4, 16, 64)


def run_span(rows: list[dict], references: list[dict]) -> tuple[int, float, float, int]:
    """(tasks, task seconds, wall seconds while any task ran, most tasks at once) of a run's
    records: a scanline task gave one row per reference kind (one task per process and start);
    the pause between a run and its ``--resume`` is left out of the wall time."""
    timed = [r for r in [*rows, *references] if r.get("started_at") is not None and r.get("finished_at") is not None]
    tasks = {(r["pid"], r["started_at"]): r for r in timed}
    task_s = sum(r["task_ms"] for r in tasks.values()) / 1e3
    wall_s, end, running, peak = 0.0, -math.inf, 0, 0
    for start, finish in sorted((r["started_at"], r["finished_at"]) for r in tasks.values()):
        wall_s += max(0.0, finish - max(start, end))
        end = max(end, finish)
    events = sorted([(r["started_at"], 1) for r in tasks.values()] + [(r["finished_at"], -1) for r in tasks.values()])
    for _, step in events:
        running += step
        peak = max(peak, running)
    return len(tasks), task_s, wall_s, peak


def scaling_note(rows: list[dict], references: list[dict]) -> str:
    """This run's own wall time and task time, and a simulation of its recorded task graph on
    :data:`SIMULATED_WORKERS` workers (:mod:`.simulate`; a lower bound: transfers, the client's
    work and the scheduler are left out)."""
    from .simulate import makespan, sweep_graph

    tasks, task_s, wall_s, workers = run_span(rows, references)
    if not tasks:
        return ""
    durations, deps, order = sweep_graph(rows, references)
    simulated = ", ".join(
        f"{w} worker{'s' if w > 1 else ''} {makespan(durations, deps, order, workers=w) / 1e3:,.0f} s"
        for w in SIMULATED_WORKERS
    )
    return (
        f"This run: {tasks} tasks, {task_s:,.0f} s of task time in {wall_s:,.0f} s of wall time (while any "
        f"task ran), at most {workers} task{'s' if workers > 1 else ''} at once. The same task graph "
        f"simulated (list scheduling of this run's recorded task durations, largest work first as the runner "
        f"prioritises them; transfers, the client and the scheduler left out: a simulation, not a measurement): "
        f"{simulated}."
    )


def _timed_span(rows: list[dict]) -> str:
    """How many renders the rows' best times were taken from (rows of older runs lack it)."""
    counts = [r["timed_renders"] for r in rows if r.get("timed_renders") is not None]
    if not counts:
        return "the count was not recorded"
    low, high = min(counts), max(counts)
    return f"{low} render{'s' if low > 1 else ''} per row" if low == high else f"{low} to {high} renders per row"


# --- writing -------------------------------------------------------------------------------------


def write_outputs(out: Path, sweep: Sweep, rows: list[dict], references: list[dict], *, mode: str,
                  notes: tuple[str, ...] = (), total: int | None = None) -> dict:  # fmt: skip
    """Write ``summary.md``, ``index.html`` and ``figures/*.png`` into ``out``; return their paths."""
    shared = shared_counts(rows, references)
    rows = [{**r, "shared": shared[r["id"]]} for r in rows]
    ratios = ratio_rows(rows)
    fronts = front_labels(rows)
    figures_dir = out / "figures"
    figures_dir.mkdir(exist_ok=True)
    figures = []
    for (scene, kind), sizes in panels(rows).items():
        png = figure_png(scene, kind, sizes)
        name = f"{scene.replace('/', '-')}-{kind}.png"
        write_atomic(figures_dir / name, png)
        figures.append({"scene": scene, "reference": kind, "file": f"figures/{name}",
                        "png_base64": base64.b64encode(png).decode()})  # fmt: skip
    intro = (
        f"Sweep `{sweep.source.name}`{' (--quick: small images)' if sweep.quick else ''}, run {mode}. "
        f"{len(rows)} rows{f' of {total}' if total is not None and total != len(rows) else ''}: scanline renders "
        f"of {len(sweep.scenes)} scene(s) x {len(sweep.techniques)} technique(s) x {len(sweep.settings)} "
        f"setting(s), and Mitsuba at {', '.join(map(str, sweep.spp))} spp, every one scored against Mitsuba at "
        f"{sweep.reference_spp} spp (a {int(math.isqrt(sweep.reference_spp))}x{int(math.isqrt(sweep.reference_spp))} "
        "grid of centred samples per pixel, box filter: the pixel's mean) of the same size. Metrics are LDR "
        "(sRGB-encoded, clipped); times are warm wall-clock milliseconds, the best of "
        f"{sweep.repeats} renders (fewer once the timed renders took {sweep.budget_s:g} s together, at least one: "
        f"{_timed_span(rows)}), {sweep.threads} thread(s) per task. Ratio: Mitsuba's time at equal error over "
        "the scanline time (above 1: the scanline renderer is faster); `<`/`>`: a bound, the error lies beyond "
        "Mitsuba's curve."
    )
    # the geometry of each kind, as the report describes it; a sweep renders it at reference_spp
    used = {r["reference"] for r in rows} | {r["reference"] for r in references}
    kinds = {
        k: f"{tm.REFERENCE_DESCRIPTIONS[k]} (Here rendered with {sweep.reference_spp} samples per pixel, not one.)"
        for k in tm.REFERENCE_KINDS
        if k in sweep.references or k in used
    }
    honesty = f"{timing_note(rows)} {scaling_note(rows, references)}".rstrip()
    md = ["# Sweep: run time against error", "", intro, "", "## Reference kinds", ""]
    md += [f"- `{k}`: {v}" for k, v in kinds.items()]
    md += ["", "## Timings", "", honesty, "", "## Pareto front", ""] + tables.table_markdown(
        Table(FRONT_COLUMNS, fronts)
    )
    md += ["", "## Time ratio at equal error", ""] + tables.table_markdown(Table(RATIO_COLUMNS, ratios))
    if notes:
        md += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    md += ["", "## Figures", ""] + [f"- [{f['scene']} against {f['reference']}]({f['file']})" for f in figures]
    md += ["", "## Rows", ""] + tables.table_markdown(Table(ROW_COLUMNS, rows))
    summary = write_atomic(out / "summary.md", ("\n".join(md) + "\n").encode())
    html = _template().render(
        intro=intro, reference_kinds=kinds, honesty=honesty, fronts=Table(FRONT_COLUMNS, fronts),
        ratios=Table(RATIO_COLUMNS, ratios), notes=list(notes), figures=figures, rows=Table(ROW_COLUMNS, rows),
    )  # fmt: skip
    index = write_atomic(out / "index.html", html.encode())
    return {"summary": summary, "html": index, "figures": [out / f["file"] for f in figures]}


def _template():
    return tables.template_environment().get_template("sweep.html.j2")
