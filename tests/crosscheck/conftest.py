"""Fixtures of the crosscheck tests: a working Mitsuba, or a loud failure under CI.

Every test here needs Mitsuba 3's ``llvm_ad_rgb`` variant (Debian's libLLVM 19). Where it
cannot run, a developer's machine skips these tests with the reason; under ``CI=true`` they
**fail**, so that a CI machine without Mitsuba can never pass the crosscheck silently.
"""

from __future__ import annotations

import importlib
import os
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
THRESHOLDS = HERE / "thresholds.toml"
#: Warnings of third-party code that the crosscheck tests tolerate (``filterwarnings = error``).
TOLERATED_WARNINGS = (
    # numba cannot cache the scan kernel (it closes over a global); a notice, not a fault
    "ignore:Cannot cache compiled function:numba.core.errors.NumbaWarning",
)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if HERE in Path(str(item.fspath)).resolve().parents:
            for spec in TOLERATED_WARNINGS:
                item.add_marker(pytest.mark.filterwarnings(spec))


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


def require_mitsuba(importer=importlib.import_module):
    """Import the crosscheck plugins (which set the ``llvm_ad_rgb`` variant) or give up.

    Gives up with ``pytest.fail`` under ``CI=true`` and ``pytest.skip`` elsewhere, naming the
    cause. Returns the ``crosscheck.plugins`` module.
    """
    try:
        plugins = importer("crosscheck.plugins")
        plugins.register()
        return plugins
    except Exception as error:  # an ImportError, or Mitsuba refusing the variant
        reason = (
            f"Mitsuba 3 (llvm_ad_rgb) cannot run here: {type(error).__name__}: {error}. "
            "Install Debian's libllvm19 (scripts/setup-system.sh does it)."
        )
        if in_ci():
            pytest.fail(reason, pytrace=False)
        pytest.skip(reason)


@pytest.fixture(scope="session")
def mitsuba():
    """The ``mitsuba`` module, variant ``llvm_ad_rgb``, with the thesis plugins registered."""
    return require_mitsuba().mi


@pytest.fixture(scope="session")
def ref_cache(tmp_path_factory):
    """A fresh reference cache for the session (tests never read a developer's cache)."""
    return tmp_path_factory.mktemp("crosscheck-refs")


@pytest.fixture(scope="session")
def thresholds() -> list[dict]:
    return tomllib.loads(THRESHOLDS.read_text())["threshold"]
