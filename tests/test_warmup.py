"""``python -m scanline.warmup`` (run by ``make setup``) fills Numba's kernel cache, so that the
README's first command does not wait for the compiler.

In the cache the set-up filled, as a user has it after ``make setup``: a fresh process making the
renders of ``make demo`` (every thesis scene at its own size, with the demo's AOVs), of
``scanline render`` (with and without AOVs, antialiasing, shadow maps) and of the crosscheck
report (every scene with each technique override) compiles no kernel signature: Numba's own
per-dispatcher counters (``stats.cache_misses``) stay at zero.

That test runs before every other test of the session (``tests/conftest.py`` puts it first), so
the cache holds what the set-up's warm-up wrote and nothing a test compiled. On a fresh clone
(CI's ``make test``) that is a warm-up into an empty cache; the suite does not run the warm-up a
second time (some 24 min on this project's 2-core machine).
"""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import ROOT, unavailable

#: The stamp ``make setup`` touches after its warm-up (the Makefile's ``KERNELS``).
WARM_UP_STAMP = ROOT / ".venv" / ".kernels"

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


def set_up_warm_up_is_current() -> None:
    """Give up (:func:`unavailable`) unless the set-up's warm-up ran after the last source change."""
    if not WARM_UP_STAMP.exists():
        unavailable(f"{WARM_UP_STAMP} is missing: the set-up's warm-up has not run here (make setup)")
    stamp = WARM_UP_STAMP.stat().st_mtime
    newer = [p for p in (ROOT / "scanline").rglob("*.py") if p.stat().st_mtime > stamp]
    if newer:
        unavailable(f"{newer[0].relative_to(ROOT)} changed after the set-up's warm-up: run make setup")


def test_after_the_set_up_the_commands_compile_nothing(tmp_path):
    set_up_warm_up_is_current()
    probe = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path)], cwd=ROOT, capture_output=True,
                           text=True, timeout=600)  # fmt: skip
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip().splitlines()[-1] == "compiled 0", probe.stdout + probe.stderr
    assert "compiling the renderer's kernels" not in probe.stderr


def test_the_warm_up_without_scenes_compiles_nothing_and_says_so(tmp_path):
    result = subprocess.run([sys.executable, "-m", "scanline.warmup", "--root", str(tmp_path)], cwd=ROOT,
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert result.returncode == 0 and "nothing to compile" in result.stderr, result.stderr
