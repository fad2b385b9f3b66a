"""The shadows suite of ``make bench`` (issue 9): what each shadow technique costs.

    python -m benchmarks.run_all --only shadows [--quick]     (into results/latest.{json,md})
    python -m benchmarks.shadows [--quick] [-o FILE.json]     (this suite alone; prints the table)

Every scanline figure is the renderer's own wall-clock total (``Frame.timings_ms["total"]``, all
cores), median over interleaved rounds (one render of every case per round, so drift of a
shared machine hits every case alike), prepared geometry and output buffers reused; a shadow
technique's figure is a ratio to the same scene rendered with ``shadows = "none"`` in the same
rounds. The map technique builds its maps in every render: that is the ``shadows`` lap of
``timings_ms``, reported as the build share of the total.

1. ``cylinder``: ``scenes/thesis/cylinder-spots-shadows.toml`` (two spots, 900 x 900), per
   shading technique: none, volumes, map at 256, 1024, 2048 texels; issue 9's target, volumes
   at most :data:`VOLUMES_TARGET` times the unshadowed render.
2. ``unused``: no cost for unused features: the same scene with ``shadows = "none"``, again
   (the noise floor), with ``"volumes"`` but every light ``shadows = false``, with ``"volumes"``
   but no object casting, and the file without its ``[render] shadows`` key: per-round ratios to
   the first, their median and interquartile range.
3. ``big caster``: ``benchmarks/scenes/shadow-sphere-100k.toml`` (a 100 000-face sphere over a
   floor, one point light, 800 x 600): none, volumes, map at 1024 and 2048, with the shadow
   stage's own time and the shadow polygon count
   (:attr:`scanline.pipeline.Geometry.shadow_polygons`).
4. ``peer``: the map technique against two-pass OpenGL shadow maps on Mesa's llvmpipe
   (:mod:`benchmarks.peers.llvmpipe_shadows`: the same map faces and resolution, Phong, the
   same image size), its median frame (both passes) and pass 1 alone, in a process of its own;
   the PSNR of its image against ours. Where the peer cannot run, the reason is recorded.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

import scanline
from scanline.pipeline import build_geometry
from scanline.prepare import prepare_scene
from scanline.scene import parse_scene

ROOT = Path(__file__).resolve().parent.parent
CYLINDER = ROOT / "scenes" / "thesis" / "cylinder-spots-shadows.toml"
CYLINDER_FALLBACK = Path("/tmp/helperA/scenes/thesis/cylinder-spots-shadows.toml")  # until it lands
BIG_CASTER = ROOT / "benchmarks" / "scenes" / "shadow-sphere-100k.toml"
RESOLUTIONS = (256, 1024, 2048)
TECHNIQUES = ("flat", "gouraud", "phong")
#: Issue 9's target: shadow volumes at most this many times the unshadowed render.
VOLUMES_TARGET = 2.0


def cylinder_path() -> Path:
    return CYLINDER if CYLINDER.exists() or not CYLINDER_FALLBACK.exists() else CYLINDER_FALLBACK


def _cases(resolutions) -> dict[str, dict]:
    """Case name -> RenderOptions keywords: none, volumes, map at each resolution."""
    cases = {"none": {"shadows": "none"}, "volumes": {"shadows": "volumes"}}
    cases.update({f"map {r}": {"shadows": "map", "shadow_map_resolution": r} for r in resolutions})
    return cases


def _timer(scene, options):
    """A callable: one render (prepared geometry and buffers reused), its ``timings_ms``."""
    prepared = prepare_scene(scene, shading=options.shading)
    frame = scanline.render(scene, options, prepared=prepared)

    def timer() -> dict:
        nonlocal frame
        frame = scanline.render(scene, options, prepared=prepared, out=frame)
        return frame.timings_ms

    timer.first = frame  # the image, for comparisons
    return timer


def _interleaved(timers: dict, *, rounds: int, warmup: int = 1) -> dict[str, list[dict]]:
    """Every timer's ``timings_ms`` over ``rounds`` round-robin passes, after ``warmup`` passes."""
    for _ in range(warmup):
        for timer in timers.values():
            timer()
    laps: dict[str, list[dict]] = {k: [] for k in timers}
    for _ in range(rounds):
        for k, timer in timers.items():
            laps[k].append(timer())
    return laps


def _ratio_stats(laps: list[dict], base: list[dict]) -> dict:
    """Per-round ratios of the totals to the base's: median and interquartile range."""
    ratios = np.array([a["total"] / b["total"] for a, b in zip(laps, base, strict=True)])
    p25, p75 = np.percentile(ratios, [25, 75])
    return {"median": float(np.median(ratios)), "p25": float(p25), "p75": float(p75)}


def _summary(laps: list[dict], base: list[dict]) -> dict:
    total = statistics.median(t["total"] for t in laps)
    shadows = statistics.median(t.get("shadows", 0.0) for t in laps)
    return {
        "total_ms": total,
        "min_ms": min(t["total"] for t in laps),
        "shadows_lap_ms": shadows,
        "build_share": statistics.median(t.get("shadows", 0.0) / t["total"] for t in laps),
        "ratio_to_none": total / statistics.median(t["total"] for t in base),
        "per_round_ratio": _ratio_stats(laps, base),
    }


def _measure_cases(scene, cases: dict, *, shading: str, rounds: int, width=None, height=None):
    timers = {
        name: _timer(scene, scanline.RenderOptions(width_px=width, height_px=height, shading=shading, **keywords))
        for name, keywords in cases.items()
    }
    laps = _interleaved(timers, rounds=rounds)
    summary = {name: _summary(laps[name], laps["none"]) for name in cases}
    return summary, {name: t.first for name, t in timers.items()}


def cylinder(*, rounds: int, techniques=TECHNIQUES, resolutions=RESOLUTIONS) -> dict:
    """Part 1: none, volumes and maps per shading technique on the cylinder scene."""
    path = cylinder_path()
    scene = scanline.load_scene(path)
    out = {"scene": str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path), "rounds": rounds,
           "size": [scene.camera.width_px, scene.camera.height_px], "techniques": {}, "targets": {}}  # fmt: skip
    frames = {}
    for technique in techniques:
        summary, images = _measure_cases(scene, _cases(resolutions), shading=technique, rounds=rounds)
        out["techniques"][technique] = summary
        frames[technique] = images
        ratio = summary["volumes"]["ratio_to_none"]
        out["targets"][f"volumes / none, {technique}"] = {
            "measured": ratio, "target": f"<= {VOLUMES_TARGET:g}", "met": ratio <= VOLUMES_TARGET}  # fmt: skip
    return out, frames


def _without_shadow_key(path: Path):
    text = re.sub(r'(?m)^shadows\s*=\s*"[a-z]+"\s*\n', "", path.read_text())
    text = re.sub(r"(?m)^\[render\]\s*\n(?=\s*(\[|$))", "", text)  # an emptied [render] table
    if re.search(r"(?m)^\s*(shadows\s*=|\[render\]\s*$)", text):
        raise AssertionError(f"{path}: the [render] shadows key is still there")
    return parse_scene(text, source=path)


def unused(*, rounds: int) -> dict:
    """Part 2: shadows present but unused against ``shadows = "none"`` (Phong)."""
    path = cylinder_path()
    scene = scanline.load_scene(path)
    no_lights = dataclasses.replace(scene, shadows="volumes", lights=tuple(
        light if light.kind == "ambient" else dataclasses.replace(light, shadows=False) for light in scene.lights))  # fmt: skip
    no_casters = dataclasses.replace(scene, shadows="volumes", objects=tuple(
        dataclasses.replace(obj, casts_shadows=False) for obj in scene.objects))  # fmt: skip
    plain = _without_shadow_key(path)
    cases = {
        "none": (scene, "none"),
        "none, again (noise floor)": (scene, "none"),
        "volumes, every light shadows = false": (no_lights, None),
        "volumes, no object casts": (no_casters, None),
        "map, every light shadows = false": (dataclasses.replace(no_lights, shadows="map"), None),
        "the file without a shadows key": (plain, None),
    }
    timers = {name: _timer(s, scanline.RenderOptions(shading="phong", shadows=shadows))
              for name, (s, shadows) in cases.items()}  # fmt: skip
    laps = _interleaved(timers, rounds=rounds, warmup=3)
    out = {"scene": str(path.name), "rounds": rounds, "cases": {}}
    floor = _ratio_stats(laps["none, again (noise floor)"], laps["none"])
    for name, timer in timers.items():
        stats = _ratio_stats(laps[name], laps["none"])
        out["cases"][name] = {
            "total_ms": statistics.median(t["total"] for t in laps[name]),
            "per_round_ratio": stats,
            "plan_shadows": timer.first.plan.shadows,
            "shadow_stage_ran": "shadows" in timer.first.timings_ms,
            "within_noise": stats["p25"] <= 1.0 <= stats["p75"]
            or abs(stats["median"] - 1.0) <= max(floor["p75"] - floor["p25"], abs(floor["median"] - 1.0)),
        }  # fmt: skip
    out["note"] = (
        "per-round ratios of the total to 'none' (interleaved); within noise: the interquartile range holds 1, "
        "or the median is within the noise floor's interquartile width of 1"
    )
    return out


def big_caster(*, rounds: int, resolutions=(1024, 2048)) -> dict:
    """Part 3: the 100k-face sphere over a floor under a point light, Phong."""
    scene = scanline.load_scene(BIG_CASTER)
    summary, _ = _measure_cases(scene, _cases(resolutions), shading="phong", rounds=rounds)
    polygons = build_geometry(scene, scanline.RenderOptions(shading="phong", shadows="volumes")).shadow_polygons
    return {"scene": str(BIG_CASTER.relative_to(ROOT)), "faces": scene.face_count, "rounds": rounds,
            "size": [scene.camera.width_px, scene.camera.height_px], "cases": summary,
            "volumes_shadow_polygons": int(polygons)}  # fmt: skip


def peer(images: dict, *, path: Path, repeats: int, resolutions=RESOLUTIONS, ours: dict) -> dict:
    """Part 4: llvmpipe's two-pass shadow maps beside our map technique (Phong)."""
    from benchmarks.peers import PeerFailed, run_peer
    from benchmarks.suites import psnr

    out = {"scene": path.name, "repeats": repeats, "rows": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in resolutions:
            mine = ours[f"map {r}"]
            row = {"resolution": r, "scanline_ms": mine["total_ms"], "scanline_build_ms": mine["shadows_lap_ms"]}
            image = Path(tmp) / f"peer-{r}.npy"
            try:
                record = run_peer("llvmpipe_shadows", str(path), "--resolution", str(r), "--repeats", str(repeats),
                                  "--image", str(image))  # fmt: skip
            except PeerFailed as error:
                row["llvmpipe"] = f"unavailable: {error}"
                out["rows"].append(row)
                continue
            row["llvmpipe_ms"] = 1e3 * record["frame"]["median_s"]
            row["llvmpipe_pass1_ms"] = 1e3 * record["maps"]["median_s"]
            row["ratio_scanline_over_llvmpipe"] = row["scanline_ms"] / row["llvmpipe_ms"]
            if f"map {r}" in images:
                row["psnr_db_vs_llvmpipe"] = psnr(images[f"map {r}"].rgb, np.load(image))
            out["gl_renderer"], out["lp_num_threads"] = record["gl_renderer"], record["lp_num_threads"]
            out["rows"].append(row)
    return out


def measure(*, quick: bool) -> dict:
    """Every part of the suite; the JSON-ready record ``run_all`` stores under ``shadows``."""
    part1, frames = cylinder(rounds=3 if quick else 15)
    path = cylinder_path()
    result = {"cylinder": part1, "unused": unused(rounds=10 if quick else 60)}
    result["big_caster"] = big_caster(rounds=2 if quick else 7)
    result["peer"] = peer(frames["phong"], path=path, repeats=5 if quick else 30, ours=part1["techniques"]["phong"])
    result["note"] = (
        "wall-clock Frame.timings_ms['total'] (all cores), median of interleaved rounds, prepared geometry and "
        "buffers reused; the map technique's maps are built in every render (the 'shadows' lap); llvmpipe: "
        "median frame (both passes) in a process of its own, every core"
    )
    return result


def markdown(t: dict) -> str:
    """The suite's section of ``latest.md``."""
    c = t["cylinder"]
    out = [f"## Shadows: cost of each technique (issue 9; {c['scene']}, {c['size'][0]} x {c['size'][1]})", ""]
    names = list(next(iter(c["techniques"].values())))
    out += ["| case | " + " | ".join(f"{s} ms (x none)" for s in c["techniques"]) + " | build share (phong) |",
            "|---|" + "---|" * (len(c["techniques"]) + 1)]  # fmt: skip
    for name in names:
        cells = [f"{r[name]['total_ms']:.1f} ({r[name]['ratio_to_none']:.2f})" for r in c["techniques"].values()]
        share = c["techniques"].get("phong", {}).get(name, {}).get("build_share", 0.0)
        out.append(f"| {name} | " + " | ".join(cells) + f" | {100 * share:.0f}% |")
    out += ["", "| issue 9 target | measured | target | |", "|---|---|---|---|"]
    out += [f"| {k} | {v['measured']:.2f} | {v['target']} | {'met' if v['met'] else 'NOT MET'} |"
            for k, v in c["targets"].items()]  # fmt: skip
    u = t["unused"]
    out += ["", f"No cost for unused features ({u['scene']}, Phong, {u['rounds']} interleaved rounds):", "",
            "| case | ms | ratio to none (median, IQR) | shadow stage runs | within noise |", "|---|---|---|---|---|"]  # fmt: skip
    for name, r in u["cases"].items():
        q = r["per_round_ratio"]
        out.append(f"| {name} | {r['total_ms']:.2f} | {q['median']:.3f} ({q['p25']:.3f}..{q['p75']:.3f}) | "
                   f"{'yes' if r['shadow_stage_ran'] else 'no'} | {'yes' if r['within_noise'] else 'NO'} |")  # fmt: skip
    b = t["big_caster"]
    out += ["", f"A {b['faces']}-face caster ({b['scene']}, {b['size'][0]} x {b['size'][1]}, Phong; volumes: "
            f"{b['volumes_shadow_polygons']} shadow polygons):", "",
            "| case | ms | x none | shadow stage (ms) |", "|---|---|---|---|"]  # fmt: skip
    out += [f"| {k} | {r['total_ms']:.1f} | {r['ratio_to_none']:.2f} | {r['shadows_lap_ms']:.1f} |"
            for k, r in b["cases"].items()]  # fmt: skip
    p = t["peer"]
    out += ["", f"Map technique against two-pass shadow maps on llvmpipe ({p['scene']}, Phong, same map faces):", "",
            "| resolution | scanline ms (build) | llvmpipe ms (pass 1) | ratio | PSNR vs llvmpipe (dB) |",
            "|---|---|---|---|---|"]  # fmt: skip
    for r in p["rows"]:
        if "llvmpipe_ms" in r:
            out.append(f"| {r['resolution']} | {r['scanline_ms']:.1f} ({r['scanline_build_ms']:.1f}) | "
                       f"{r['llvmpipe_ms']:.1f} ({r['llvmpipe_pass1_ms']:.1f}) | {r['ratio_scanline_over_llvmpipe']:.2f} | "
                       f"{r.get('psnr_db_vs_llvmpipe', float('nan')):.1f} |")  # fmt: skip
        else:
            out.append(f"| {r['resolution']} | {r['scanline_ms']:.1f} ({r['scanline_build_ms']:.1f}) | "
                       f"{r['llvmpipe']} | | |")  # fmt: skip
    out += ["", t["note"] + "."]
    return "\n".join(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.shadows", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rounds")
    parser.add_argument("-o", "--output", type=Path, help="also write the record to this JSON file")
    args = parser.parse_args(argv)
    result = measure(quick=args.quick)
    if args.output:
        args.output.write_text(json.dumps(result, indent=2, default=str) + "\n")
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
