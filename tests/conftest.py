"""Shared fixtures and helpers for the test suite."""

from __future__ import annotations

import os
from pathlib import Path
from typing import NoReturn

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent


def pytest_addoption(parser):
    parser.addoption(
        "--regenerate-goldens", action="store_true", default=False,
        help="rewrite tests/goldens/ from the current renderer instead of comparing",
    )  # fmt: skip


@pytest.fixture
def regenerate_goldens(request) -> bool:
    return bool(request.config.getoption("--regenerate-goldens"))


def in_ci() -> bool:
    """Whether this run is CI's (``CI=true``), where a missing dependency is a failure."""
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


def unavailable(reason: str) -> NoReturn:
    """Give up on a test whose dependency is missing here: skip it, or under ``CI=true`` fail it.

    A CI machine that lacks what ``make setup`` installs must never pass by skipping.
    """
    if in_ci():
        pytest.fail(reason, pytrace=False)
    pytest.skip(reason)


def assert_finite(frame) -> None:
    """No NaN or infinity in any output channel."""
    assert np.isfinite(frame.rgb).all()
    for name, aov in frame.aovs.items():
        assert np.isfinite(aov).all(), name


os.environ.setdefault("PYTHONHASHSEED", "0")


#: Tests that read what ``make setup`` left in the kernel cache, so they run before any test can
#: compile a kernel signature into it (``tests/test_warmup.py``).
FIRST_IN_SESSION = ("tests/test_warmup.py::test_after_the_set_up_the_commands_compile_nothing",)


def pytest_collection_modifyitems(session, config, items):
    items.sort(key=lambda item: item.nodeid not in FIRST_IN_SESSION)  # (a stable sort: the rest keep their order)
