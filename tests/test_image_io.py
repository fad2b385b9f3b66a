"""Image files (issue 16 items 5 and 9): the same bytes as a whole-image write, in bounded memory,
and a failed write as one line naming the output and the operating system's reason."""

from __future__ import annotations

import os
import re
import resource
import signal
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import scanline
from scanline import image_io
from scanline.errors import InputError
from scanline.image_io import encode_srgb8, linear_to_srgb, srgb8_thresholds, write_image

ROOT = Path(__file__).resolve().parent.parent
SCENES = sorted((ROOT / "scenes").glob("*/*.toml"))
ALL_AOVS = ("depth", "normal", "object", "face", "coverage")


def _codes_float64(linear: np.ndarray) -> np.ndarray:
    """The 8-bit codes as written before issue 16: the float64 curve on the whole image."""
    return np.round(linear_to_srgb(np.asarray(linear, dtype=np.float32).astype(np.float64)) * 255.0).astype(np.uint8)


def test_srgb_codes_match_the_float64_curve_on_random_data_and_at_every_threshold():
    rng = np.random.default_rng(16)
    values = [rng.random(2_000_000, dtype=np.float32) * 1.5 - 0.25, rng.random(100_000, dtype=np.float32) * 0.004]
    bits = srgb8_thresholds().view(np.int32).astype(np.int64)
    near = (bits[:, None] + np.arange(-3, 4)[None, :]).ravel()  # every threshold and its float32 neighbours
    values += [near.astype(np.int32).view(np.float32), np.array([0.0, -0.0, 1.0, -1.0, np.inf, -np.inf], np.float32)]
    linear = np.concatenate(values)
    np.testing.assert_array_equal(encode_srgb8(linear), _codes_float64(linear))


@pytest.mark.parametrize("scene", SCENES, ids=[p.stem for p in SCENES])
def test_srgb_codes_match_the_float64_curve_on_the_scenes(scene):
    frame = scanline.render(scanline.load_scene(scene), scanline.RenderOptions(width_px=160, height_px=120))
    np.testing.assert_array_equal(encode_srgb8(frame.rgb), _codes_float64(frame.rgb))


def _whole_image_write(path: Path, pixels: np.ndarray, names: list[str], exr: bool) -> None:
    """One ``write_image`` call of the whole array, as the writer did before row blocks."""
    import OpenImageIO as oiio

    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], oiio.FLOAT if exr else oiio.UINT8)
    if exr:
        spec.channelnames = tuple(names)
        spec.attribute("compression", "zip")
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(np.ascontiguousarray(pixels)) and out.close()


def _without_date(data: bytes) -> bytes:
    return re.sub(rb"capDate\0string\0\x13\0\0\0.{19}", b"capDate", data, flags=re.DOTALL)


def test_block_writes_give_the_bytes_of_a_whole_image_write(tmp_path, monkeypatch):
    monkeypatch.setattr(image_io, "BLOCK_PIXELS", 5000)  # many blocks, and a last short one
    scene = scanline.load_scene(ROOT / "scenes" / "thesis" / "spheres.toml")
    frame = scanline.render(scene, scanline.RenderOptions(width_px=203, height_px=157, aovs=ALL_AOVS))
    write_image(tmp_path / "new.png", frame)
    _whole_image_write(tmp_path / "old.png", _codes_float64(frame.rgb), ["R", "G", "B"], exr=False)
    assert (tmp_path / "new.png").read_bytes() == (tmp_path / "old.png").read_bytes()
    planes, names = image_io._channels(frame)
    write_image(tmp_path / "new.exr", frame)
    _whole_image_write(tmp_path / "old.exr", np.stack(planes, axis=-1).astype(np.float32), names, exr=True)
    new, old = ((tmp_path / f"{n}.exr").read_bytes() for n in ("new", "old"))
    assert _without_date(new) == _without_date(old)


@pytest.mark.parametrize("suffix", [".png", ".exr"])
def test_writing_allocates_a_block_not_a_copy_of_the_frame(tmp_path, monkeypatch, suffix):
    # issue 16 item 9: float64 whole-image temporaries took 9 GB for an 8192^2 PNG
    monkeypatch.setattr(image_io, "BLOCK_PIXELS", 2**14, raising=False)
    aovs = ALL_AOVS if suffix == ".exr" else ()
    scene = scanline.load_scene(ROOT / "scenes" / "thesis" / "spheres.toml")
    frame = scanline.render(scene, scanline.RenderOptions(width_px=1024, height_px=1024, aovs=aovs))
    frame_bytes = frame.rgb.nbytes + sum(a.nbytes for a in frame.aovs.values())
    srgb8_thresholds()  # the table is made once per process
    tracemalloc.start()
    try:
        write_image(tmp_path / f"frame{suffix}", frame)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 0.1 * frame_bytes, f"writing allocated {peak / 2**20:.1f} MiB for a {frame_bytes / 2**20:.0f} MiB frame"


def _run(arguments, **kwargs) -> subprocess.CompletedProcess:
    environment = {k: v for k, v in os.environ.items() if k != "SCANLINE_DEBUG"}
    return subprocess.run(
        [sys.executable, "-m", "scanline", *map(str, arguments)], cwd=ROOT, env=environment,
        capture_output=True, text=True, timeout=300, **kwargs,
    )  # fmt: skip


def _file_size_limit(limit: int):
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.mark.parametrize("suffix", [".png", ".exr"])
def test_a_write_that_runs_out_of_room_is_one_line_naming_the_output(tmp_path, suffix):
    # issue 16 item 5: a full disk was "internal error: OSError: cannot write <temp>:" with no reason
    output = tmp_path / f"frame{suffix}"
    scene = ROOT / "scenes" / "thesis" / "spheres.toml"
    result = _run(["render", scene, "-o", output, "--width", 300, "--height", 300], preexec_fn=_file_size_limit(2000))
    assert result.returncode == 2, result.stderr
    assert result.stderr == f"scanline: error: {output}: cannot write the image (File too large)\n"
    assert list(tmp_path.iterdir()) == []  # no temporary file left, nothing at the path


def test_a_folder_that_refuses_files_is_one_line_naming_the_output():
    result = _run(["render", ROOT / "scenes" / "thesis" / "spheres.toml", "-o", "/proc/version.png"])
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("scanline: error: /proc/version.png: cannot write the image ("), lines
    assert "/proc/." not in lines[0] and not lines[0].endswith("()")  # not the temporary file; a reason


def test_no_space_left_is_named(tmp_path, monkeypatch):
    stats = os.statvfs(tmp_path)
    full = os.statvfs_result((*stats[:3], 0, 0, *stats[5:]))
    monkeypatch.setattr(image_io.os, "statvfs", lambda _: full)
    error = image_io._write_error(tmp_path / "x.png", tmp_path / ".x.png.1.abc.png", "")
    assert str(error) == f"{tmp_path / 'x.png'}: cannot write the image (No space left on device)"


def test_check_output_path_names_the_output():
    with pytest.raises(InputError) as caught:
        image_io.check_output_path("/proc/version.pdf")
    assert "expected a path ending in .exr or .png" in str(caught.value)
