"""Sweep benchmark (issue 15): a sweep in-process against ``--workers N``, and a projection.

    python -m benchmarks.sweep [--sweep sweeps/thesis.toml] [--workers 2] [--full reports/sweep-thesis]
                               [-o benchmarks/results/sweep.json]

(from the repository root). Runs the sweep at ``--quick`` size twice, each with an empty
reference cache of its own (so both render every reference): in-process, then on a
LocalCluster of ``--workers`` processes (its start-up included in its wall time), and prints
the two wall times and their ratio (the issue's target: at least 1.7 with 2 workers on a
2-core machine). The error metrics of the two runs must agree; the benchmark checks it.

Then a **simulation**, not a measurement: the projected wall time of the full-size sweep on 1,
4, 16 and 64 workers, from the task graph the in-process run recorded (one task at a time, so
each duration is uncontended) with every task's duration scaled from its quick size to its
full size by the pixel count (the scene load and kernel compilation, ``setup_ms``, kept as measured), played by
:func:`crosscheck.sweep.simulate.makespan` (list scheduling; transfers and the client's work
left out: a lower bound). When the file's ``[quick]`` table changes scenes or spp, the graph is
the quick one's, and the output says so.

With ``--full DIR`` (default ``reports/sweep-thesis`` when it holds a run), the full-size run
recorded there is read as well: its measured wall time and task time, and the same simulation
played on its own recorded durations (nothing scaled: the full-size graph as it ran).

The machine must be otherwise idle for the wall times to mean anything; the machine record
(load average included) is written with the results.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

from crosscheck.environment import machine_info

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SWEEP = ROOT / "sweeps" / "thesis.toml"
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "sweep.json"
DEFAULT_FULL = ROOT / "reports" / "sweep-thesis"
PROJECTED_WORKERS = (1, 4, 16, 64)
TARGET_SPEEDUP = 1.7
SCORES = ("psnr_db", "ssim", "flip_ldr")


def timed_run(sweep: Path, *, workers: int | None, scratch: Path) -> tuple[float, object]:
    """Wall seconds of one quick sweep into ``scratch``, with a reference cache of its own."""
    from crosscheck.sweep import run_sweep

    name = "in-process" if workers is None else f"workers-{workers}"
    t0 = time.perf_counter()
    run = run_sweep(sweep, out=scratch / name, quick=True, workers=workers, cache=scratch / f"{name}-refs",
                    progress=sys.stderr.isatty())  # fmt: skip
    return time.perf_counter() - t0, run


def same_scores(a: Path, b: Path) -> bool:
    """Whether two runs' rows hold identical error metrics (timings aside)."""
    from crosscheck.sweep.execute import read_rows

    def scores(path: Path) -> dict:
        return {r["id"]: tuple(r[k] for k in SCORES) for r in read_rows(path)}

    return scores(a) == scores(b)


def projection(sweep_path: Path, run) -> dict:
    """The full-size sweep's simulated wall time on :data:`PROJECTED_WORKERS` (module docstring)."""
    from crosscheck.sweep.execute import rows_of
    from crosscheck.sweep.simulate import makespan, sweep_graph
    from crosscheck.sweep.spec import load_sweep
    from scanline.scene import load_scene

    full = load_sweep(sweep_path, quick=False)
    quick = run.sweep
    cameras = {sid: load_scene(p).camera for sid, p in quick.scenes.items()}
    rows, references = rows_of(Path(run.written["results"]).parent, run.plan)

    def pixel_ratio(row: dict) -> float:
        cam = cameras[row["scene"]]
        w, h = full.size_of(cam.width_px, cam.height_px, row["settings"]["scale"])
        return (w * h) / (row["width"] * row["height"])

    durations, deps, order = sweep_graph(rows, references, pixel_ratio=pixel_ratio)
    same_graph = set(quick.scenes) == set(full.scenes) and quick.spp == full.spp
    return {
        "method": "simulation (list scheduling of the recorded task graph; transfers and client work left out) "
        "of the in-process quick run's task durations, each scaled to its full-size pixel count (scene load and "
        "kernel compilation unscaled): an extrapolation, not a measurement",
        "graph": "the full sweep's" if same_graph else "the quick sweep's ([quick] changes scenes or spp)",
        "tasks": len(order),
        "task_sum_s": sum(durations.values()) / 1e3,
        "wall_s": {str(w): makespan(durations, deps, order, workers=w) / 1e3 for w in PROJECTED_WORKERS},
    }


def measured_full(folder: Path) -> dict:
    """A finished full-size run's own figures (module docstring), from its JSON lines."""
    from crosscheck.sweep.output import run_span
    from crosscheck.sweep.simulate import makespan, sweep_graph

    rows = [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]
    references = [json.loads(line) for line in (folder / "references.jsonl").read_text().splitlines()]
    tasks, task_s, wall_s, peak = run_span(rows, references)
    durations, deps, order = sweep_graph(rows, references)
    return {
        "folder": str(folder.resolve().relative_to(ROOT) if folder.resolve().is_relative_to(ROOT) else folder),
        "tasks": tasks,
        "workers": peak,
        "task_sum_s": task_s,
        "wall_s": wall_s,
        "simulated_wall_s": {str(w): makespan(durations, deps, order, workers=w) / 1e3 for w in PROJECTED_WORKERS},
    }


def markdown(result: dict) -> str:
    p = result["projection"]
    lines = [
        f"# Sweep benchmark: {result['sweep']} --quick",
        "",
        f"Machine: {result['machine']['cpu']} ({result['machine']['cpu_count']} CPUs), load average at the start "
        f"{result['machine']['load_average']}.",
        "",
        "| run | wall s |",
        "|---|---|",
        f"| in-process | {result['in_process_s']:.1f} |",
        f"| --workers {result['workers']} | {result['workers_s']:.1f} |",
        "",
        f"Speed-up {result['speedup']:.2f}x (target at least {TARGET_SPEEDUP}x); error metrics identical: "
        f"{result['same_scores']}.",
        "",
        f"Projected full-size wall time ({p['method']}; {p['graph']} graph, {p['tasks']} tasks, "
        f"{p['task_sum_s']:.0f} s of task time):",
        "",
        "| workers | projected wall s |",
        "|---|---|",
    ]
    lines += [f"| {w} | {s:.0f} |" for w, s in p["wall_s"].items()]
    full = result.get("full")
    if full:
        lines += [
            "",
            f"The full-size run in `{full['folder']}` (measured): {full['tasks']} tasks, {full['task_sum_s']:.0f} s of "
            f"task time in {full['wall_s']:.0f} s of wall time (while any task ran), at most {full['workers']} tasks at once. Its own recorded task "
            "graph simulated (list scheduling, nothing scaled; a simulation, not a measurement):",
            "",
            "| workers | simulated wall s |",
            "|---|---|",
        ]
        lines += [f"| {w} | {s:.0f} |" for w, s in full["simulated_wall_s"].items()]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.sweep", description=__doc__.split("\n")[0])
    parser.add_argument("--sweep", type=Path, default=DEFAULT_SWEEP, help="sweep file (run at --quick size)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes of the parallel run")
    parser.add_argument("-o", "--output", type=Path, default=DEFAULT_OUT, help="results JSON (a .md beside it)")
    parser.add_argument("--full", type=Path, default=DEFAULT_FULL, help="a full-size run's folder to report too")
    args = parser.parse_args(argv)
    machine = machine_info()
    with tempfile.TemporaryDirectory(prefix="sweep-bench-") as scratch:
        scratch = Path(scratch)
        serial_s, serial = timed_run(args.sweep, workers=None, scratch=scratch)
        parallel_s, parallel = timed_run(args.sweep, workers=args.workers, scratch=scratch)
        result = {
            "sweep": str(args.sweep.resolve().relative_to(ROOT) if args.sweep.resolve().is_relative_to(ROOT)
                         else args.sweep),
            "machine": machine,
            "workers": args.workers,
            "in_process_s": serial_s,
            "workers_s": parallel_s,
            "speedup": serial_s / parallel_s if parallel_s > 0 else math.nan,
            "target_speedup": TARGET_SPEEDUP,
            "same_scores": same_scores(Path(serial.written["results"]), Path(parallel.written["results"])),
            "projection": projection(args.sweep, serial),
        }  # fmt: skip
    if (args.full / "results.jsonl").is_file():
        result["full"] = measured_full(args.full)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    text = markdown(result)
    args.output.with_suffix(".md").write_text(text)
    print(text, end="")
    return 0 if result["same_scores"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
