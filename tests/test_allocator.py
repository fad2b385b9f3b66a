"""scanline/allocator.py: glibc keeps a frame's freed buffers for the next, unless told not to."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

CHECK = "from scanline import allocator; print(allocator.keep_freed_buffers(), allocator.keep_freed_buffers())"


def _run(**env) -> str:
    done = subprocess.run(
        [sys.executable, "-c", CHECK], env=dict(os.environ, **env), capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="the thresholds are glibc's")
def test_the_thresholds_are_set_once_per_process():
    assert _run(SCANLINE_KEEP_FREED_MEMORY="1") == "True True"


def test_the_environment_switch_leaves_the_allocator_alone():
    assert _run(SCANLINE_KEEP_FREED_MEMORY="0") == "False False"


def test_the_render_pipeline_sets_them():
    done = subprocess.run(
        [sys.executable, "-c", "import scanline.pipeline; from scanline import allocator; print(allocator._done)"],
        env=dict(os.environ, SCANLINE_KEEP_FREED_MEMORY="1"), capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(platform.libc_ver()[0] == "glibc")
