"""Output safety (issue 5, part 6): an interrupted render never leaves a broken image behind.

``scanline render`` is started on a scene big enough that rendering and writing take a while,
and killed (SIGKILL, which nothing can catch, or SIGINT) when a trigger fires: while it renders
(once the process has used some CPU time), or mid-write (as soon as the temporary file that
``write_image`` writes beside the output appears). Whatever the trigger and whenever the
signal actually lands, the output path must hold either nothing, or the previous file intact,
or a complete, readable image of the right size. Triggers only choose *when* to kill; no
assertion depends on timing (a render that finishes first must simply be complete).

What a kill leaves beside the output: SIGINT removes the temporary file (``write_image``'s
``finally``) and exits with status 130 (or, if it lands while Python is still importing the
package, before ``main`` runs, Python's own traceback and death by SIGINT); SIGKILL cannot
clean up, so a hidden ``.NAME.XXXX.exr`` may stay in the folder. It is never at the output
path.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import scanline

ROOT = Path(__file__).resolve().parents[2]
FULL = os.environ.get("STRESS_FULL") == "1"
SCENE = ROOT / "scenes" / "thesis" / "spheres.toml"
WIDTH, HEIGHT = 1536, 1536
AOV = "depth,normal,object,face"
CHANNELS = 3 + 1 + 3 + 1 + 1
GIVE_UP_S = 300  # a safety net against a hung child, not a measurement


def _cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return float("inf")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _temp_files(output: Path) -> list[Path]:
    return sorted(output.parent.glob(f".{output.name}.*"))


def _default_sigint() -> None:
    """In the child, before exec: SIGINT as a terminal delivers it. A shell starting the tests
    in the background ignores SIGINT, children inherit that, and Python then never raises
    KeyboardInterrupt: the SIGINT cases would test nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _run_and_kill(output: Path, sig: int, trigger: str):
    """Start a render, send ``sig`` when ``trigger`` fires; return (status, fired)."""
    command = [
        sys.executable, "-m", "scanline", "render", str(SCENE), "-o", str(output),
        "--width", str(WIDTH), "--height", str(HEIGHT), "--aov", AOV, "-q", "--mkdir",
    ]  # fmt: skip
    child = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        preexec_fn=_default_sigint,
    )  # fmt: skip
    fired = False
    deadline = time.monotonic() + GIVE_UP_S
    while child.poll() is None and time.monotonic() < deadline:
        if trigger == "writing":
            fired = bool(_temp_files(output))
        else:  # "cpu:<seconds>": while loading or rendering
            fired = _cpu_seconds(child.pid) >= float(trigger.split(":")[1])
        if fired:
            child.send_signal(sig)
            break
        time.sleep(0.0005)
    try:
        _, stderr = child.communicate(timeout=GIVE_UP_S)
    except subprocess.TimeoutExpired:
        child.kill()
        child.communicate()
        pytest.fail("the render neither finished nor died")
    return child.returncode, fired, stderr.decode(errors="replace")


def _assert_complete(output: Path) -> None:
    pixels, names = scanline.read_image(output)
    assert pixels.shape == (HEIGHT, WIDTH, CHANNELS)
    assert len(names) == CHANNELS
    assert np.isfinite(pixels).all()


# cpu:0.3 lands while Python imports the package, cpu:1.0 while it renders (on 2 cores)
TRIGGERS = ["writing", "cpu:0.3", "cpu:1.0"] + (["cpu:0.6", "cpu:1.4", "cpu:1.8"] if FULL else [])
SIGNALS = [pytest.param(signal.SIGKILL, id="SIGKILL"), pytest.param(signal.SIGINT, id="SIGINT")]


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS)
@pytest.mark.parametrize("trigger", TRIGGERS)
def test_interrupted_render_leaves_no_partial_image(tmp_path, trigger, sig):
    output = tmp_path / "out" / "frame.exr"
    status, fired, stderr = _run_and_kill(output, sig, trigger)
    if output.exists():
        _assert_complete(output)  # it finished (or was past the rename) before the signal
    if fired and sig == signal.SIGKILL:
        assert status == -signal.SIGKILL or (status == 0 and output.exists())
    if fired and sig == signal.SIGINT:
        # caught by the command (status 130, one line) or, while Python is still importing the
        # package, by Python itself (killed by SIGINT); either way no temporary file is left
        assert status in (130, 0, -signal.SIGINT), stderr
        assert _temp_files(output) == []
        if status == 130:
            # one line, beside the notice that the kernels are being compiled (a cache left
            # stale by an edited source prints it: not this test's business)
            lines = [line for line in stderr.strip().splitlines() if "compiling the renderer's kernels" not in line]
            assert lines == ["scanline: interrupted, nothing written"], stderr


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS)
def test_previous_output_survives_an_interrupted_render(tmp_path, sig):
    output = tmp_path / "frame.exr"
    previous = scanline.render(
        scanline.load_scene(SCENE),
        scanline.RenderOptions(width_px=WIDTH, height_px=HEIGHT, aovs=tuple(AOV.split(","))),
    )
    scanline.write_image(output, previous)
    before = output.read_bytes()
    status, fired, _ = _run_and_kill(output, sig, "writing")
    assert output.exists()
    _assert_complete(output)
    if fired and status != 0:
        assert output.read_bytes() == before  # killed before the rename: the old file, intact
