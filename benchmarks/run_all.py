"""``make bench``: every benchmark suite, written to benchmarks/results/latest.{json,md} and plots.

    python -m benchmarks.run_all [--quick] [--only SUITE,...] [--keep-others]   (SUITES below)

``--keep-others`` (with ``--only``) replaces the chosen suites in latest.json/latest.md and
keeps the other suites of the last run as they were; every suite records when it ran
(latest.json's ``measured_at``), and the report's header lists the runs it holds.

(from the repository root, where ``benchmarks`` is importable).

The machine must be otherwise idle: the figures are medians of repeated runs, and on two
cores any other load distorts the parallel kernels most. The machine, versions and thread
counts are recorded with the results.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from benchmarks import kernel_rules, shadows, suites, thesis_timing, write_memory
from crosscheck.environment import machine_info

ROOT = Path(__file__).resolve().parent.parent

RESULTS = ROOT / "benchmarks" / "results"
SUITES = (
    "thesis", "peers", "error", "scaling", "cold", "features", "memory", "kernels", "transparency", "interpolation",
    "antialias", "write", "shadows", "api",
)  # fmt: skip


def thesis(*, quick: bool) -> dict:
    scene = thesis_timing.scanline.load_scene(thesis_timing.SCENE)
    rows = []
    for shading, transparent, kind, thesis_s in thesis_timing.THESIS_ROWS:
        row = {"shading": shading, "transparency": transparent, "light": kind, "thesis_s": thesis_s}
        row.update(thesis_timing.row_times(scene, shading, transparent, kind, 15 if quick else 60))
        row["speedup_vs_thesis"] = thesis_s * 1e3 / row["median_ms"]
        rows.append(row)
    return {"rows": rows}


def markdown(result: dict) -> str:
    out = [f"# Benchmarks ({result['date']})", "", f"Machine: {result['machine']}", ""]
    measured_at = result.get("measured_at", {})
    if len(set(measured_at.values())) > 1:
        by_date = {d: [k for k, v in measured_at.items() if v == d] for d in sorted(set(measured_at.values()))}
        out += ["Suites from more than one run (`--keep-others`): "
                + "; ".join(f"{d}: {', '.join(names)}" for d, names in by_date.items()), ""]  # fmt: skip
    if "thesis" in result:
        out += ["## The thesis' timing table (400 x 400, 760 faces)", "",
                "| shading | transparency | light | thesis (s) | ours (ms) | speed-up |", "|---|---|---|---|---|---|"]  # fmt: skip
        for r in result["thesis"]["rows"]:
            ours = f"{r['median_ms']:.2f}" if "median_ms" in r else r.get("status", "-")
            speed = f"{r['speedup_vs_thesis']:.0f}x" if "speedup_vs_thesis" in r else "-"
            out.append(
                f"| {r['shading']} | {'yes' if r['transparency'] else 'no'} | {r['light']} | {r['thesis_s']:.0f} | {ours} | {speed} |"
            )
        out.append("")
    if "peers" in result:
        p = result["peers"]
        out += ["## Peers: scanline vs Mesa llvmpipe (same scene, camera and model)", "",
                "Each cell: interleaved rounds (a scanline frame loop, then llvmpipe in its own process, the "
                "same number of frames); the times are the medians over the rounds, the ratio the median of "
                "the rounds' ratios with its min-max.", "",
                "| scene | faces | size | shading | scanline (ms) | scanline, fresh buffers (ms) | llvmpipe (ms) "
                "| ratio (min-max, rounds) | PSNR vs llvmpipe (dB) |",
                "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for r in p["rows"]:
            llvm = f"{r['llvmpipe_ms']:.2f}" if "llvmpipe_ms" in r else "n/a"
            ratio = "n/a"
            if "ratio_scanline_over_llvmpipe" in r:
                ratio = f"{r['ratio_scanline_over_llvmpipe']:.2f}"
                if "ratio_min" in r:
                    ratio += f" ({r['ratio_min']:.2f}-{r['ratio_max']:.2f}, {r['rounds']})"
            ps = f"{r['psnr_db_vs_llvmpipe']:.1f}" if "psnr_db_vs_llvmpipe" in r else "n/a"
            out.append(
                f"| {r['scene']} | {r['faces']} | {r['width']}x{r['height']} | {r['shading']} | {r['scanline_ms']:.2f} | {r.get('scanline_fresh_buffers_ms', float('nan')):.2f} | {llvm} | {ratio} | {ps} |"
            )
        if p.get("largest"):
            big = p["largest"]
            out += ["", f"Where the time goes in the largest case ({big['scene']}, {big['faces']} faces, "
                    f"{big['width']}x{big['height']}, {big['shading']}; `frame.timings_ms` of its last frame):", "",
                    "| stage | ms |", "|---|---|"]  # fmt: skip
            out += [f"| {stage} | {ms:.2f} |" for stage, ms in big["stages_ms"].items()]
        out += ["", f"llvmpipe 4x MSAA: {p['msaa']}", f"Mitsuba (ms by spp): {p['mitsuba_ms_by_spp']}",
                f"pyrender: {p['pyrender']}", ""]  # fmt: skip
    if "error" in result and "points" in result["error"]:
        e = result["error"]
        out += [f"## Run time against error ({e['scene']}, {e['size']}^2, reference: {e['reference']})", "",
                "| renderer | setting | time (ms) | PSNR (dB) |", "|---|---|---|---|"]  # fmt: skip
        out += [f"| {q['renderer']} | {q['setting']} | {q['time_ms']:.1f} | {q['psnr_db']:.2f} |" for q in e["points"]]
        out.append("")
    if "scaling" in result:
        s = result["scaling"]
        out += ["## Scaling", "", "| mesh | faces | ms | covered px |", "|---|---|---|---|"]
        out += [f"| {r['mesh']} | {r['faces']} | {r['ms']:.2f} | {r['covered_px']} |" for r in s["faces"]]
        out += ["", "| size | ms | covered px |", "|---|---|---|"]
        out += [f"| {r['width']}x{r['height']} | {r['ms']:.2f} | {r['covered_px']} |" for r in s["resolution"]]
        out += ["", f"log-log slopes: time vs faces (sphere) {s['slope_time_vs_faces_sphere']:.2f}, "
                f"time vs pixels {s['slope_time_vs_pixels']:.2f}, time vs covered pixels "
                f"{s['slope_time_vs_covered_pixels']:.2f}", ""]  # fmt: skip
    if "cold" in result:
        c = result["cold"]
        out += ["## Cold start (fresh process to the first 400 x 400 image)", "",
                f"- empty JIT cache: {c['empty_cache']['process_ms']:.0f} ms",
                f"- warm JIT cache: {c['warm_cache_median_process_ms']:.0f} ms (import to image {c['warm_cache_median_import_to_image_ms']:.0f} ms)",
                f"- the package's own cache: {c['package_cache_median_process_ms']:.0f} ms"]  # fmt: skip
        if "warmup_s" in c:
            out += [f"- `python -m scanline.warmup` into an empty cache (what `make setup` runs once on a new machine): "
                    f"{c['warmup_s']:.1f} s; the first image after it: {c['first_image_after_warmup_process_ms']:.0f} ms",
                    f"- `scanline render` timing sphere to a 400 x 400 PNG, fresh process, warm cache: median "
                    f"{c['cli_png_400_warm_median_ms']:.0f} ms (target 500 ms; runs "
                    f"{', '.join(f'{v:.0f}' for v in c['cli_png_400_warm_ms'])})"]  # fmt: skip
        out.append("")
    if "features" in result:
        out += [
            "## Feature cost (present but unused vs absent)",
            "",
            "| feature | without (ms) | with (ms) | cost |",
            "|---|---|---|---|",
        ]
        for name, r in result["features"].items():
            if isinstance(r, dict):
                out.append(f"| {name} | {r['without_ms']:.3f} | {r['with_ms']:.3f} | {r['cost_percent']:+.1f}% |")
        out.append("")
    if "memory" in result:
        m = result["memory"]
        out += [
            "## Memory",
            "",
            f"{m['width']} x {m['height']} {m['scene']}: peak RSS {m['peak_rss_mib']:.0f} MiB ({m['note']})",
            "",
        ]
    if "transparency" in result:
        t = result["transparency"]
        out += ["## Transparency: the layers kernel's cost (400 x 400, one thread)", "",
                "| timing sphere | opaque (ms) | transparent, kt 0.5 (ms) | overhead |", "|---|---|---|---|"]  # fmt: skip
        for shading, r in t["timing_sphere_400"].items():
            out.append(f"| {shading} | {r['opaque_ms']:.2f} | {r['transparent_ms']:.2f} | {100 * (r['ratio'] - 1):+.0f}% |")
        st = t["stack"]
        times = ", ".join(f"{n}: {ms:.1f}" for n, ms in zip(st["layers"], st["ms"], strict=True))
        out += ["", f"A stack of n transparent quads over half of a {st['size_px']}^2 image, ms by n: {times}; "
                f"{st['ms_per_layer']:.2f} ms per layer, log-log slope {st['slope_log_log']:.2f} (n >= 4).", ""]  # fmt: skip
    if "interpolation" in result:
        t = result["interpolation"]
        out += [f"## Interpolation inside polygons: cost of each mode ({t['size_px']} x {t['size_px']}, one thread)", "",
                "| case | faces | scanline (ms) | perspective (ms) | mean-value (ms) |", "|---|---|---|---|---|"]  # fmt: skip
        for case, r in t["cases"].items():
            ms, ratio = r["ms"], r["ratio"]
            out.append(f"| {case} | {r['faces']} | {ms['scanline']:.2f} | {ms['perspective']:.2f} "
                       f"({100 * (ratio['perspective'] - 1):+.0f}%) | {ms['mean-value']:.2f} "
                       f"({100 * (ratio['mean-value'] - 1):+.0f}%) |")  # fmt: skip
        out += ["", t["note"] + ".", ""]
    if "antialias" in result:
        out += [antialias_markdown(result["antialias"]), ""]
    if "memory" in result and "transparency_peak_rss_mib" in result["memory"]:
        m = result["memory"]
        out += [f"{m['width']} x {m['height']} {m['transparency_scene']}: peak RSS {m['transparency_peak_rss_mib']:.0f} MiB.", ""]
    if "write" in result:
        out += [write_memory.markdown(result["write"]), ""]
    if "shadows" in result:
        out += [shadows.markdown(result["shadows"]), ""]
    if "api" in result:
        a = result["api"]
        out += [f"## The plain API call against the frame loop ({a['scene']}, 400 x 400; target {a['target']})", "",
                "`scanline.render(scene, options)` (prepare and plan from their caches, new output arrays) against "
                f"the frame loop (`prepared=`, `out=`); medians of {a['rounds']} interleaved rounds.", "",
                "| case | frame loop (ms) | plain call (ms) | ratio | |", "|---|---|---|---|---|"]  # fmt: skip
        out += [f"| {k} | {c['frame_loop_ms']:.2f} | {c['plain_call_ms']:.2f} | {c['ratio']:.2f} | "
                f"{'met' if c['met'] else 'not met'} |" for k, c in a["cases"].items()]  # fmt: skip
        out.append("")
    if "kernels" in result:
        k = result["kernels"]
        out += ["## Kernel rules: scan-stage time ratios, pinned (benchmarks/kernel_rules.py)", "",
                "| ratio | measured | pinned range | |", "|---|---|---|---|"]  # fmt: skip
        for name, check in k["ratios"].items():
            lo, hi = check["range"]
            out.append(f"| {name} | {check['ratio']:.2f} | {lo:g}..{hi:g} | {'ok' if check['ok'] else 'OUT OF RANGE'} |")
        times = ", ".join(f"{t} {ms:.3f} ms" for t, ms in k["scan_ms"].items())
        out += ["", f"Median scan-stage times, {k['size_px']} x {k['size_px']} {k['scene']}: {times}.", ""]
        if "vectorised" in k:
            v = k["vectorised"]
            out += [f"The Phong run kernel (illuminate_run) compiled afresh: packed double-precision instructions "
                    f"{v['packed']}: {'vectorised' if v['ok'] else 'NOT VECTORISED'}.", ""]  # fmt: skip
    return "\n".join(out)


def antialias_markdown(t: dict) -> str:
    """The antialias suite's section: times and ratios per size, llvmpipe, the 400 x 400 errors."""
    title = f"## Antialiasing: adaptive m x n, supersampling and MSAA ({t['scene']}, {t['shading']}, one thread)"
    out = [title, ""]
    for size, case in t["cases"].items():
        out += [f"{size}:", "", "| case | ms | x no antialiasing |", "|---|---|---|"]
        out += [f"| {k} | {v:.2f} | {case['ratio_to_aliased'][k]:.2f} |" for k, v in case["ms"].items()]
        for samples in (0, 4):
            label = f"llvmpipe {samples}x MSAA" if samples else "llvmpipe no MSAA"
            ms = case.get(f"llvmpipe_msaa{samples}_ms")
            out.append(f"| {label} | {ms:.2f} | |" if ms is not None else f"| {label} | n/a | |")
        extra = [case[k] for k in ("llvmpipe_msaa0", "llvmpipe_msaa4") if k in case]
        if "adaptive_vs_supersample_4x4_max_abs" in case:
            extra.append(f"4x4 adaptive vs supersample: max abs {case['adaptive_vs_supersample_4x4_max_abs']:.2g}")
        if case["not_timed"]:
            extra.append("not timed: " + ", ".join(case["not_timed"]))
        out += ["", "; ".join(extra) + ("." if extra else ""), ""]
    e = t["error_400"]
    scores = "; ".join(
        f"{k} {v['edge_psnr_db']:.1f} / {v['psnr_db']:.1f} dB" for k, v in e.items() if isinstance(v, dict)
    )
    out.append(
        f"Against the area-coverage reference at 400 x 400 ({e['grid']}x{e['grid']} rays per pixel, "
        f"{e['edge_pixels']} edge pixels), LDR PSNR edge / whole: {scores}. Peak RSS of an 8x8 render at "
        f"7680 x 4320: {t['peak_rss_8x8_7680x4320_mib']} MiB. {t['note']}."
    )
    out += ["", "| issue 10 target | measured | target | |", "|---|---|---|---|"]
    out += [f"| {k} | {v['measured']:.2f} | {v['target']} | {'met' if v['met'] else 'NOT MET'} |"
            for k, v in t.get("targets", {}).items()]  # fmt: skip
    return "\n".join(out)


def plots(result: dict) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    if "scaling" in result:
        s = result["scaling"]
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for mesh in ("sphere", "terrain"):
            rows = [r for r in s["faces"] if r["mesh"] == mesh]
            axes[0].loglog([r["faces"] for r in rows], [r["ms"] for r in rows], "o-", label=mesh)
        axes[0].set(xlabel="faces", ylabel="ms per frame (400 x 400, phong)", title="time vs faces")
        axes[0].legend()
        rows = s["resolution"]
        axes[1].loglog([r["width"] * r["height"] for r in rows], [r["ms"] for r in rows], "o-")
        axes[1].set(
            xlabel="pixels", ylabel="ms per frame", title=f"time vs pixels (slope {s['slope_time_vs_pixels']:.2f})"
        )
        fig.tight_layout()
        path = RESULTS / "scaling.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    if "error" in result and "points" in result["error"]:
        fig, ax = plt.subplots(figsize=(6, 4))
        for renderer in sorted({p["renderer"] for p in result["error"]["points"]}):
            pts = [p for p in result["error"]["points"] if p["renderer"] == renderer]
            ax.semilogx([p["time_ms"] for p in pts], [p["psnr_db"] for p in pts], "o-", label=renderer)
            for p in pts:
                ax.annotate(p["setting"], (p["time_ms"], p["psnr_db"]), fontsize=8)
        ax.set(xlabel="ms per frame", ylabel="PSNR vs reference (dB)", title="run time against error")
        ax.legend()
        fig.tight_layout()
        path = RESULTS / "pareto.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.run_all", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, smaller cases")
    parser.add_argument("--only", default=",".join(SUITES))
    parser.add_argument("--keep-others", action="store_true", help="keep the last run's other suites")
    args = parser.parse_args(argv)
    chosen = [s for s in args.only.split(",") if s]
    unknown = set(chosen) - set(SUITES)
    if unknown:
        parser.error(f"unknown suites {sorted(unknown)}; expected some of {', '.join(SUITES)}")
    runners = {
        "thesis": thesis, "peers": suites.peers, "error": suites.time_vs_error, "scaling": suites.scaling,
        "cold": suites.cold_start, "features": suites.feature_cost, "memory": suites.memory,
        "kernels": kernel_rules.kernel_ratios, "transparency": suites.transparency,
        "interpolation": suites.interpolation,
        "antialias": suites.antialias,
        "write": lambda *, quick: write_memory.measure(side=2048 if quick else 8192),
        "shadows": shadows.measure, "api": suites.api_call,
    }  # fmt: skip
    import numba

    result = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "machine": {**machine_info(), "numba_threads": numba.config.NUMBA_NUM_THREADS},
        "quick": args.quick,
        "measured_at": {},
    }
    if args.keep_others and (RESULTS / "latest.json").exists():
        last = json.loads((RESULTS / "latest.json").read_text())
        for name in SUITES:
            if name in last and name not in chosen:
                result[name] = last[name]
                result["measured_at"][name] = last.get("measured_at", {}).get(name, last["date"])
    for name in chosen:
        start = time.perf_counter()
        print(f"[bench] {name} ...", flush=True)
        result[name] = runners[name](quick=args.quick)
        result["measured_at"][name] = result["date"]
        print(f"[bench] {name} done in {time.perf_counter() - start:.0f} s", flush=True)
    suites.main_json(result, RESULTS / "latest.json")
    (RESULTS / "latest.md").write_text(markdown(result))
    for path in plots(result):
        print(f"[bench] wrote {path}")
    print(markdown(result))
    print(f"[bench] wrote {RESULTS / 'latest.json'} and {RESULTS / 'latest.md'}")
    broken = [name for name, check in result.get("kernels", {}).get("ratios", {}).items() if not check["ok"]]
    if not result.get("kernels", {}).get("vectorised", {}).get("ok", True):
        broken.append("the Phong run kernel is not vectorised")
    if broken:
        print(f"[bench] kernel rules broken: {', '.join(broken)} (docs/design.md)")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
