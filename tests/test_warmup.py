"""``python -m scanline.warmup`` (run by ``make setup``) fills Numba's kernel cache, so that the
README's first command does not wait for the compiler.

In an empty cache of its own: the warm-up compiles, and afterwards a fresh process making the
renders of ``make demo`` (every thesis scene at its own size, with the demo's AOVs), of
``scanline render`` (with and without AOVs, antialiasing, shadow maps) and of the crosscheck
report (every scene with each technique override) compiles no kernel signature: Numba's own
per-dispatcher counters (``stats.cache_misses``) stay at zero.
"""

from __future__ import annotations

import os
import subprocess
import sys

from tests.conftest import ROOT

PROBE = """
import sys
from pathlib import Path
import scanline
from scanline import cli
from scanline.warmup import kernel_cache_counts

out = Path(sys.argv[1])
for path in sorted(Path("scenes/thesis").glob("*.toml")):  # make demo (scanline.demo)
    scanline.render(scanline.load_scene(path), scanline.RenderOptions(aovs=("depth", "normal", "object", "face")))
for path in sorted(Path("scenes").glob("*/*.toml")):  # crosscheck report: each technique
    scene = scanline.load_scene(path)
    for technique in ("flat", "gouraud", "phong"):
        scanline.render(scene, scanline.RenderOptions(width_px=40, height_px=30, shading=technique))
for extra in ([], ["--aov", "depth,normal,object,face"], ["--aa", "4x4"], ["--shadows", "map"]):  # scanline render
    assert cli.main(["render", "scenes/thesis/cylinder-spots-shadows.toml", "-o", str(out / "a.exr"),
                     "--width", "64", "--height", "64", *extra]) == 0
print("compiled", kernel_cache_counts()[0])
"""


def test_after_the_warm_up_the_commands_compile_nothing(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    # (the warm-up compiles every kernel signature into the empty cache: 1,094 s on this
    # project's 2-core machine at the last measure; the bound leaves room for a slower one)
    warm = subprocess.run([sys.executable, "-m", "scanline.warmup"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=2700)  # fmt: skip
    assert warm.returncode == 0, warm.stderr
    summary = warm.stderr.strip().splitlines()[-1]
    assert "kernel signatures compiled" in summary and not summary.startswith("scanline warm-up: 0 "), summary
    probe = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path)], cwd=ROOT, env=env, capture_output=True,
                           text=True, timeout=600)  # fmt: skip
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip().splitlines()[-1] == "compiled 0", probe.stdout + probe.stderr
    assert "compiling the renderer's kernels" not in probe.stderr


def test_the_warm_up_without_scenes_compiles_nothing_and_says_so(tmp_path):
    result = subprocess.run([sys.executable, "-m", "scanline.warmup", "--root", str(tmp_path)], cwd=ROOT,
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert result.returncode == 0 and "nothing to compile" in result.stderr, result.stderr
