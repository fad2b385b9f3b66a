"""The ``crosscheck`` command: report, refs, compare; bad input is one line
``crosscheck: error: ...`` and exit 2 (scanline/commands.py, the rule both commands share);
a missing output folder is refused unless ``--mkdir``; scene ids are unique; a closed stdout
ends quietly; and under ``CI=true`` a machine without Mitsuba fails these tests instead of
skipping them."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from crosscheck_testing import ROOT, require_mitsuba

SCHEMA_ROW = {
    "scene", "technique", "reference", "width", "height", "psnr_db", "ssim", "flip_ldr",
    "max_abs", "frac_over_1_255", "scanline_ms", "mitsuba_ms",
}  # fmt: skip


def run(*args, env=None, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-m", "crosscheck.cli", *map(str, args)],
        capture_output=True, text=True, cwd=cwd, env=env, timeout=600,
    )  # fmt: skip


def test_report_writes_html_markdown_and_the_metrics_schema(mitsuba, tmp_path):
    out = tmp_path / "new" / "report"  # --mkdir creates the missing parent
    scene = ROOT / "scenes/technique/cube-point.toml"
    result = run("report", scene, "--quick", "-q", "-o", out, "--mkdir")
    assert result.returncode == 0, result.stderr
    assert str(out / "index.html") in result.stdout
    data = json.loads((out / "metrics.json").read_text())
    assert set(data) == {"environment", "results", "claims"}
    assert {"python", "numpy", "numba", "mitsuba", "drjit", "variant", "cpu", "date"} <= set(data["environment"])
    assert len(data["results"]) == 6  # 3 techniques x 2 reference kinds
    for row in data["results"]:
        assert set(row) == SCHEMA_ROW
        assert row["width"] == 128 and row["height"] == 128
    assert [c["id"] for c in data["claims"]] == list(range(1, 11))
    for claim in data["claims"]:
        assert set(claim) == {"id", "statement", "measured", "verdict"}
        assert claim["verdict"] in ("confirmed", "refuted", "not yet testable")
    html = (out / "index.html").read_text()
    assert "data:image/png;base64," in html and "<table>" in html
    assert (out / "summary.md").read_text().startswith("# Crosscheck")
    assert sorted(p.name for p in out.iterdir()) == ["images", "index.html", "metrics.json",
                                                    "summary.md"]  # fmt: skip


def test_compare_two_exr_files(mitsuba, tmp_path):
    import scanline

    a = np.full((8, 8, 3), 0.25, np.float32)
    b = a.copy()
    b[0, 0] = 0.5
    scanline.write_image(tmp_path / "a.exr", a)
    scanline.write_image(tmp_path / "b.exr", b)
    result = run("compare", tmp_path / "a.exr", tmp_path / "b.exr", "--json")
    assert result.returncode == 0, result.stderr
    m = json.loads(result.stdout)
    assert m["frac_over_1_255"] == pytest.approx(1 / 64)
    same = json.loads(run("compare", tmp_path / "a.exr", tmp_path / "a.exr", "--json").stdout)
    assert same["psnr_db"] == "inf"


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["compare", "missing.exr", "missing.exr"], "missing.exr: image file not found"),
        (["report", "no/such/scene.toml"], "no/such/scene.toml: scene file not found"),
        (["report", "--bogus"], "unrecognized arguments"),
        (["refs", "scenes/technique/cube-point.toml", "--quick", "--width", "3"], "unrecognized"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, needle, tmp_path):
    result = run(*args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], result.stderr
    assert lines[0].startswith("crosscheck: error: ")
    assert "Traceback" not in result.stderr


def test_a_missing_output_folder_is_refused_without_mkdir(tmp_path):
    out = tmp_path / "missing" / "report"
    result = run("report", ROOT / "scenes/technique/cube-point.toml", "--quick", "-o", out)
    assert result.returncode == 2
    assert result.stderr == (
        f"crosscheck: error: {out.parent}: expected an existing folder (create it, or pass --mkdir)\n"
    )
    assert not out.parent.exists()


def test_an_output_under_a_file_is_refused_even_with_mkdir(tmp_path):
    (tmp_path / "file").write_text("x")
    result = run("report", ROOT / "scenes/technique/cube-point.toml", "-o", tmp_path / "file" / "r", "--mkdir")
    assert result.returncode == 2
    assert result.stderr == f"crosscheck: error: {tmp_path / 'file'}: expected a folder, got a file\n"


def test_two_scenes_with_one_id_are_an_error(tmp_path):
    text = (ROOT / "scenes/technique/cube-point.toml").read_text()
    first, second = tmp_path / "a" / "s" / "x.toml", tmp_path / "b" / "s" / "x.toml"
    for path in (first, second):
        path.parent.mkdir(parents=True)
        path.write_text(text)
    out = tmp_path / "report"
    for command in (["report", "--quick", "-o", out], ["refs", "--quick"]):
        result = run(*command, first, second)
        assert result.returncode == 2
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"crosscheck: error: {second}: "), result.stderr
        assert "'s/x'" in lines[0] and str(first) in lines[0]
    assert not out.exists()


def test_scene_ids_take_the_same_file_once():
    from crosscheck.evaluate import scene_ids

    spheres = ROOT / "scenes/thesis/spheres.toml"
    assert scene_ids([spheres, ROOT / "scenes/thesis/../thesis/spheres.toml"]) == {"thesis/spheres": spheres}


def test_a_closed_stdout_pipe_ends_quietly(tmp_path):
    """``crosscheck compare a.png a.png | true``: the work is done, the reader left; no
    traceback, no "internal error", the status a shell gives a tool killed by SIGPIPE."""
    import scanline

    scanline.write_image(tmp_path / "a.png", np.full((8, 8, 3), 0.25, np.float32))
    process = subprocess.Popen(
        [sys.executable, "-m", "crosscheck.cli", "compare", tmp_path / "a.png", tmp_path / "a.png"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT,
    )  # fmt: skip
    process.stdout.close()  # the reader is gone before the first line is written
    stderr = process.stderr.read().decode()
    process.stderr.close()
    assert process.wait(timeout=600) == 141, stderr
    assert stderr == ""


def test_bad_scene_key_is_named_and_nothing_is_written(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[camera]\neye = [0, 0, 3]\nlook_at = [0, 0, 0]\nfov = "wide"\n')
    out = tmp_path / "never"
    result = run("report", bad, "--quick", "-o", out)
    assert result.returncode == 2
    assert "camera.fov" in result.stderr and str(bad) in result.stderr
    assert not out.exists()


def test_compare_size_mismatch_is_an_input_error(mitsuba, tmp_path):
    import scanline

    scanline.write_image(tmp_path / "a.exr", np.zeros((4, 4, 3), np.float32))
    scanline.write_image(tmp_path / "b.exr", np.zeros((4, 5, 3), np.float32))
    result = run("compare", tmp_path / "a.exr", tmp_path / "b.exr")
    assert result.returncode == 2 and "expected the size" in result.stderr


# --- CI must not pass without Mitsuba --------------------------------------------------------


def _broken_import(name):
    raise ImportError("libLLVM.so: cannot open shared object file")


def test_without_mitsuba_ci_fails_instead_of_skipping(monkeypatch):
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="cannot run here"):
        require_mitsuba(importer=_broken_import)
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="cannot run here"):
        require_mitsuba(importer=_broken_import)


def test_ci_run_of_the_suite_fails_when_mitsuba_is_missing(tmp_path):
    """End to end: a pytest run under CI=true with an unimportable Mitsuba exits non-zero."""
    fake = tmp_path / "fake"
    (fake / "mitsuba").mkdir(parents=True)
    (fake / "mitsuba" / "__init__.py").write_text("raise ImportError('no libLLVM here')\n")
    env = {"PATH": "/usr/bin:/bin", "CI": "true", "PYTHONPATH": f"{fake}:{ROOT}"}
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
         "tests/crosscheck/test_crosscheck_references.py::test_second_request_is_a_cache_hit"],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=300,
    )  # fmt: skip
    assert result.returncode != 0, result.stdout
    assert "cannot run here" in result.stdout and "skipped" not in result.stdout.splitlines()[-1]
