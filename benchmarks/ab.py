"""An interleaved A/B of two commits' frame times: the figures a change's commit message quotes.

    python -m benchmarks.ab BASE [CASE ...] [--head COMMIT] [--rounds N] [--seconds S] [--scene PATH]
    python -m benchmarks.ab BASE --startup [--head COMMIT] [--rounds N] [--scene PATH]

Side A is a git worktree of BASE, side B one of ``--head`` or, by default, the working tree as
it is (edits included); each side has a Numba cache of its own, under ``$TMPDIR/scanline-ab/``
(``git worktree prune`` after deleting that folder). A round runs one fresh
process per side, A then B; each process times every CASE in a frame loop (prepared geometry and
the frame reused, one thread, CPU time) for ``--seconds`` and prints the median frame. The
rounds alternate the sides so that the machine's drift falls on both; the first round of a new
worktree also compiles its kernels, which is not timed. A CASE is ``shading:width:height:aa``
(aa: the antialiasing grid's side, 1 for none), e.g. ``phong:400:400:4``.

``--startup`` times the whole of a fresh ``scanline render SCENE -o PNG`` instead (wall time,
the process started and ended, with each side's kernels in its warm cache and both sides'
bytecode written first, so that what differs is the code): issue 12's start-up figure.

The machine must be otherwise idle (two cores: any other load moves the figures).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENE = ROOT / "scenes" / "thesis" / "timing-sphere.toml"
DEFAULT_CASES = ("phong:400:400:1", "phong:1920:1080:1", "phong:400:400:4", "gouraud:400:400:1")

#: What one side's process runs: the median frame of each case, as JSON on its last line.
CASE_SCRIPT = """
import json, sys, time
import scanline
from scanline.prepare import prepare_scene
scene_path, seconds, cases = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
scene = scanline.load_scene(scene_path)
out = {}
for case in cases:
    shading, width, height, aa = case.split(":")
    options = scanline.RenderOptions(width_px=int(width), height_px=int(height), shading=shading, threads=1,
                                     antialias=(int(aa), int(aa)))
    prepared = prepare_scene(scene, shading=shading)
    frame = scanline.render(scene, options, prepared=prepared)
    times = []
    end = time.time() + seconds
    while time.time() < end or len(times) < 5:
        t0 = time.thread_time()
        frame = scanline.render(scene, options, prepared=prepared, out=frame)
        times.append((time.thread_time() - t0) * 1e3)
    times.sort()
    out[case] = times[len(times) // 2]
print(json.dumps(out))
"""


def worktree(commit: str, folder: Path) -> Path:
    """A worktree of ``commit`` in ``folder`` (made once, reused while it is at that commit)."""
    sha = subprocess.run(["git", "rev-parse", commit], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.strip()  # fmt: skip
    tree = folder / sha[:12]
    if not (tree / "scanline").is_dir():
        subprocess.run(["git", "worktree", "add", "--detach", "-f", str(tree), sha], cwd=ROOT, check=True,
                       capture_output=True)  # fmt: skip
    return tree


def side_times(tree: Path, cache: Path, scene: Path, seconds: float, cases: list[str]) -> dict[str, float]:
    """One fresh process of ``tree``: the median frame (ms) of each case."""
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(cache))
    done = subprocess.run([sys.executable, "-c", CASE_SCRIPT, str(scene), str(seconds), *cases], cwd=tree, env=env,
                          capture_output=True, text=True, check=True)  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])


def side_startup(tree: Path, cache: Path, scene: Path, png: Path) -> float:
    """One fresh ``scanline render`` process of ``tree`` (``python -m scanline``), wall ms."""
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(cache))
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "scanline", "render", str(scene), "-o", str(png), "-q"], cwd=tree, env=env,
                   capture_output=True, text=True, check=True)  # fmt: skip
    return (time.perf_counter() - start) * 1e3


def startup_rounds(sides: dict[str, Path], caches: dict[str, Path], scene: Path, rounds: int) -> int:
    """``--startup``: interleaved fresh processes, A then B; prints each side's median and B / A."""
    for tree in sides.values():
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(tree / "scanline")], capture_output=True,
                       check=True)  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        png = Path(tmp) / "startup.png"
        for name, tree in sides.items():  # compile or load once, untimed
            side_startup(tree, caches[name], scene, png)
        times: dict[str, list[float]] = {name: [] for name in sides}
        for _ in range(rounds):
            for name, tree in sides.items():
                times[name].append(side_startup(tree, caches[name], scene, png))
    a, b = sorted(times["A"]), sorted(times["B"])
    print(f"fresh `scanline render {scene.name}` wall ms, {rounds} interleaved rounds")
    print(f"A: median {statistics.median(a):.0f} (min {a[0]:.0f}, max {a[-1]:.0f})")
    print(f"B: median {statistics.median(b):.0f} (min {b[0]:.0f}, max {b[-1]:.0f})")
    print(f"B / A of the medians: {statistics.median(b) / statistics.median(a):.2f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.ab", description=__doc__.split("\n\n")[0])
    parser.add_argument("base", help="commit A")
    parser.add_argument("--head", default=None, help="commit B (default: the working tree)")
    parser.add_argument("cases", nargs="*", default=list(DEFAULT_CASES), help="shading:width:height:aa")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=2.0, help="frame-loop time per case and process")
    parser.add_argument("--scene", type=Path, default=DEFAULT_SCENE)
    parser.add_argument("--startup", action="store_true", help="time fresh `scanline render` processes instead")
    args = parser.parse_args(argv)
    folder = Path(tempfile.gettempdir()) / "scanline-ab"
    folder.mkdir(exist_ok=True)
    sides = {"A": worktree(args.base, folder), "B": worktree(args.head, folder) if args.head else ROOT}
    caches = {name: folder / f"numba-{tree.name}" for name, tree in sides.items()}
    if args.startup:
        return startup_rounds(sides, caches, args.scene.resolve(), args.rounds)
    for name in sides:  # compile first, untimed
        side_times(sides[name], caches[name], args.scene, 0.0, args.cases)
    results: dict[str, dict[str, list[float]]] = {name: {c: [] for c in args.cases} for name in sides}
    for r in range(args.rounds):
        for name, tree in sides.items():
            for case, ms in side_times(tree, caches[name], args.scene, args.seconds, args.cases).items():
                results[name][case].append(ms)
        print(f"round {r + 1} of {args.rounds}", file=sys.stderr)
    print(f"A = {args.base} ({sides['A']}), B = {args.head or 'the working tree'}; median frame ms per round")
    print("| case | A | B | B / A (per round) |")
    print("|---|---|---|---|")
    for case in args.cases:
        a, b = results["A"][case], results["B"][case]
        ratios = ", ".join(f"{y / x:.2f}" for x, y in zip(a, b, strict=True))
        print(f"| {case} | {', '.join(f'{x:.2f}' for x in a)} | {', '.join(f'{y:.2f}' for y in b)} | {ratios} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
