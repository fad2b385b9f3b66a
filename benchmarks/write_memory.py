"""Peak memory of rendering and writing the largest legal image (issue 16 item 9).

    python -m benchmarks.write_memory [--side 8192] [--scene scenes/thesis/spheres.toml]

(from the repository root). Each case runs ``scanline render`` in a fresh process, as a user
would, at ``side x side`` pixels (8192 x 8192 is the documented 2^26-pixel limit): a PNG
(RGB only) and an EXR with every AOV. The child's peak resident set (``VmHWM`` of its own
``/proc/self/status``, read as it exits: Linux carries ``ru_maxrss`` over ``fork`` and
``exec``, so a child of a process that once held 2 GB reports 2 GB) is set against the size of the frame's own arrays (RGB and the AOVs, in bytes
per pixel from a tiny render of the same scene): the target is a ratio of at most 2.
A render in a child process at 16 x 16 comes first so that compiling kernels into an empty
Numba cache is not counted.

:func:`measure` returns the figures as a dict (for ``benchmarks.run_all``); :func:`main`
prints them.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "thesis" / "spheres.toml"
SIDE = 8192  # 8192 x 8192 = 2^26 pixels, scanline.scene.limits.MAX_PIXELS
ALL_AOVS = ("depth", "normal", "object", "face", "coverage")
TARGET_RATIO = 2.0
CASES = (("png", ()), ("exr", ALL_AOVS))  # (format, AOVs)


def frame_bytes_per_pixel(scene_path: Path, aovs: tuple[str, ...]) -> int:
    """Bytes per pixel of a frame's own arrays (RGB and the AOVs asked for)."""
    import scanline

    frame = scanline.render(scanline.load_scene(scene_path), scanline.RenderOptions(width_px=4, height_px=4, aovs=aovs))
    arrays = [frame.rgb, *frame.aovs.values()]
    return sum(a.nbytes for a in arrays) // 16


#: ``python -m scanline ARGS`` that writes its own peak resident set (KiB) to the file named first
PEAK_WRAPPER = """
import atexit, runpy, sys
report = sys.argv.pop(1)

def write_peak():
    with open("/proc/self/status") as status, open(report, "w") as out:
        out.write(next(line.split()[1] for line in status if line.startswith("VmHWM")))

atexit.register(write_peak)
sys.argv[0] = "scanline"
runpy.run_module("scanline", run_name="__main__")
"""


def _run(arguments: list[str]) -> tuple[int, float, int]:
    """Run ``python -m scanline ARGUMENTS``; return (status, wall seconds, peak RSS bytes)."""
    start = time.perf_counter()
    with tempfile.NamedTemporaryFile("r", suffix=".peak") as report:
        child = subprocess.run(
            [sys.executable, "-c", PEAK_WRAPPER, report.name, *arguments], cwd=ROOT, stdout=subprocess.DEVNULL
        )
        peak = int(report.read() or 0) * 1024
    return child.returncode, time.perf_counter() - start, peak


def measure(*, side: int = SIDE, scene: Path = SCENE) -> dict:
    """Peak RSS and wall time of a fresh ``scanline render`` writing a PNG and an all-AOV EXR."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="write-memory-") as folder:
        warm = ["render", str(scene), "-o", f"{folder}/warm.exr", "--width", "16", "--height", "16", "-q"]
        _run(warm + ["--aov", ",".join(ALL_AOVS)])  # fill the Numba cache outside the measurement
        for suffix, aovs in CASES:
            output = Path(folder) / f"frame.{suffix}"
            arguments = ["render", str(scene), "-o", str(output), "--width", str(side), "--height", str(side), "-q"]
            status, wall_s, peak = _run(arguments + (["--aov", ",".join(aovs)] if aovs else []))
            frame = frame_bytes_per_pixel(scene, aovs) * side * side
            rows.append({
                "format": suffix, "aovs": list(aovs), "width": side, "height": side, "status": status,
                "wall_s": wall_s, "peak_rss_mib": peak / 2**20, "frame_mib": frame / 2**20,
                "ratio": peak / frame, "file_mib": output.stat().st_size / 2**20 if output.exists() else None,
            })  # fmt: skip
    return {"scene": str(Path(scene).relative_to(ROOT) if Path(scene).is_relative_to(ROOT) else scene),
            "target_ratio": TARGET_RATIO, "rows": rows}  # fmt: skip


def markdown(result: dict) -> str:
    """The figures as a Markdown table."""
    out = [f"## Peak memory of render + write ({result['scene']}, fresh process)", "",
           "| format | AOVs | size | wall (s) | peak RSS (MiB) | frame arrays (MiB) | ratio |",
           "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in result["rows"]:
        aovs = ",".join(r["aovs"]) or "-"
        out.append(
            f"| {r['format']} | {aovs} | {r['width']}x{r['height']} | {r['wall_s']:.1f} | {r['peak_rss_mib']:.0f} "
            f"| {r['frame_mib']:.0f} | {r['ratio']:.2f}{'' if r['status'] == 0 else ' (failed)'} |"
        )
    out += ["", f"Target: peak RSS at most {result['target_ratio']:g}x the frame arrays.", ""]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.write_memory", description=__doc__.split("\n")[0])
    parser.add_argument("--side", type=int, default=SIDE, help="image side in pixels (default 8192)")
    parser.add_argument("--scene", type=Path, default=SCENE, help="scene file")
    args = parser.parse_args(argv)
    result = measure(side=args.side, scene=args.scene.resolve())
    print(markdown(result))
    failed = [r for r in result["rows"] if r["status"] != 0]
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
