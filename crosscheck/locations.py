"""Where the crosscheck finds the project's folders and keeps its reference cache.

Nothing here depends on the working directory. The project's own folders (``scenes/``,
``benchmarks/results/``, ``reports/``) are those of the checkout the package was imported
from: the folder above ``crosscheck/`` when it holds this project's ``pyproject.toml``. An
installed copy (site-packages) has no checkout, and then :func:`checkout` is None: the scenes
must be named on the command line and the report has no measured sections.

The reference cache is per user, not per folder: ``$CROSSCHECK_CACHE`` when set, otherwise
``$XDG_CACHE_HOME/scanline-prosim/references`` (``~/.cache/scanline-prosim/references`` when
``XDG_CACHE_HOME`` is unset, empty or relative, as the XDG Base Directory specification says).
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

#: The distribution name in ``pyproject.toml``: how a checkout of this project is recognised.
PROJECT = "scanline-prosim"
#: The cache folder's name under the user's cache directory.
CACHE_NAME = Path(PROJECT) / "references"

PACKAGE = Path(__file__).resolve().parent


def checkout(package: Path | None = None) -> Path | None:
    """The repository root holding ``package`` (this package by default), or None when it is
    not in a checkout.

    A checkout is the parent of the package folder when its ``pyproject.toml`` names
    :data:`PROJECT`.
    """
    root = (PACKAGE if package is None else package).parent
    try:
        project = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8")).get("project", {})
    except (OSError, ValueError):
        return None
    return root if project.get("name") == PROJECT else None


def scenes_folder() -> Path | None:
    """``scenes/`` of the checkout (None outside one)."""
    root = checkout()
    return None if root is None else root / "scenes"


def results_folder() -> Path | None:
    """``benchmarks/results/`` of the checkout, where ``make bench`` and ``make stress`` write
    (None outside one)."""
    root = checkout()
    return None if root is None else root / "benchmarks" / "results"


def reports_folder() -> Path:
    """``reports/`` of the checkout; outside one, ``reports/`` under the working directory."""
    root = checkout()
    return Path("reports") if root is None else root / "reports"


def reference_cache(environ: dict | None = None) -> Path:
    """The reference cache folder: ``$CROSSCHECK_CACHE``, else the user's cache directory.

    Parameters
    ----------
    environ : dict or None
        The environment to read (``os.environ`` by default).
    """
    environ = os.environ if environ is None else environ
    if environ.get("CROSSCHECK_CACHE"):
        return Path(environ["CROSSCHECK_CACHE"])
    xdg = environ.get("XDG_CACHE_HOME", "")
    home = Path(environ["HOME"]) if environ.get("HOME") else Path.home()
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else home / ".cache"
    return base / CACHE_NAME
