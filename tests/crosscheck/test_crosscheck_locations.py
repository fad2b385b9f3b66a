"""Where the crosscheck looks (crosscheck/locations.py): the checkout's scenes and measured results
whatever the working directory, and the reference cache in the user's cache directory."""

from __future__ import annotations

from pathlib import Path

import pytest
from crosscheck_testing import ROOT

from crosscheck import locations, measured, references
from crosscheck.cli import scene_paths
from scanline.errors import InputError


def test_the_checkout_is_found_from_the_package():
    assert locations.checkout() == ROOT
    assert locations.scenes_folder() == ROOT / "scenes"
    assert locations.results_folder() == ROOT / "benchmarks" / "results"


@pytest.mark.parametrize("pyproject", [None, '[project]\nname = "someone-else"\n', "not toml ["])
def test_a_package_outside_a_checkout_has_none(tmp_path, pyproject):
    (tmp_path / "crosscheck").mkdir()
    if pyproject is not None:
        (tmp_path / "pyproject.toml").write_text(pyproject)
    assert locations.checkout(tmp_path / "crosscheck") is None


def test_measured_results_are_read_from_any_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    found = measured.load_measured()
    assert found["folder"] == str(ROOT / "benchmarks" / "results")
    assert "stability" in found and "latest" in found  # both are committed
    assert "No stability figures" not in measured.stability_markdown(found)
    assert "No benchmark results" not in measured.benchmarks_markdown(found)


def test_outside_a_checkout_the_sections_say_why_they_are_empty(tmp_path, monkeypatch):
    monkeypatch.setattr(locations, "PACKAGE", tmp_path / "site-packages" / "crosscheck")
    found = measured.load_measured()
    assert found["folder"] is None
    for text in (measured.stability_markdown(found), measured.benchmarks_markdown(found)):
        assert "not in a checkout" in text


def test_default_scenes_come_from_the_checkout_from_any_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    paths = scene_paths([])
    assert paths and all(ROOT / "scenes" in p.parents for p in paths)


def test_outside_a_checkout_no_scene_given_says_what_is_expected(tmp_path, monkeypatch):
    monkeypatch.setattr(locations, "PACKAGE", tmp_path / "crosscheck")
    with pytest.raises(InputError, match="expected scene files or folders.*not in a checkout"):
        scene_paths([])


@pytest.mark.parametrize(
    ("environ", "expected"),
    [
        ({"CROSSCHECK_CACHE": "/c/refs", "XDG_CACHE_HOME": "/x"}, "/c/refs"),
        ({"XDG_CACHE_HOME": "/x", "HOME": "/h"}, "/x/scanline-prosim/references"),
        ({"XDG_CACHE_HOME": "relative", "HOME": "/h"}, "/h/.cache/scanline-prosim/references"),
        ({"XDG_CACHE_HOME": "", "CROSSCHECK_CACHE": "", "HOME": "/h"}, "/h/.cache/scanline-prosim/references"),
        ({"HOME": "/h"}, "/h/.cache/scanline-prosim/references"),
    ],
)
def test_reference_cache_is_the_variable_or_the_users_cache_directory(environ, expected):
    assert locations.reference_cache(environ) == Path(expected)


def test_reference_cache_does_not_depend_on_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.delenv("CROSSCHECK_CACHE", raising=False)
    monkeypatch.chdir(tmp_path)
    assert references.cache_dir().is_absolute()
    monkeypatch.setenv("CROSSCHECK_CACHE", str(tmp_path / "mine"))
    assert references.cache_dir() == tmp_path / "mine"
