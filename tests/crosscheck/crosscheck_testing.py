"""Helpers shared by the crosscheck tests (imported by name: a conftest is not importable)."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from tests.conftest import in_ci

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
THRESHOLDS = HERE / "thresholds.toml"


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
