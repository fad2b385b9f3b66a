"""Fixtures of the crosscheck tests: a working Mitsuba, or a loud failure under CI.

Every test here needs Mitsuba 3's ``llvm_ad_rgb`` variant (Debian's libLLVM 19). Where it
cannot run, a developer's machine skips these tests with the reason; under ``CI=true`` they
**fail**, so that a CI machine without Mitsuba can never pass the crosscheck silently
(:func:`crosscheck_testing.require_mitsuba`).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from crosscheck_testing import HERE, require_mitsuba

#: Warnings of third-party code that the crosscheck tests tolerate (``filterwarnings = error``).
TOLERATED_WARNINGS: tuple[str, ...] = ()  # none at present: the scan kernel caches now


def pytest_collection_modifyitems(config, items):
    for item in items:
        if HERE in Path(str(item.fspath)).resolve().parents:
            for spec in TOLERATED_WARNINGS:
                item.add_marker(pytest.mark.filterwarnings(spec))


@pytest.fixture(scope="session")
def mitsuba():
    """The ``mitsuba`` module, variant ``llvm_ad_rgb``, with the thesis plugins registered."""
    return require_mitsuba().mi


@pytest.fixture(scope="session")
def ref_cache(tmp_path_factory):
    """A fresh reference cache for the session (tests never read a developer's cache)."""
    return tmp_path_factory.mktemp("crosscheck-refs")
