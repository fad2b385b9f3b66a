"""Numba's kernel cache, keyed by the source of every kernel module, not of one.

Numba checks a cached kernel against the source file of the function it was compiled from
(its size, time and contents) and nothing else: a kernel of ``scan.py`` that calls
``illumination.illuminate`` stays valid when only ``illumination.py`` changes, and the old
model keeps running from the cache (seen here: a deliberate error in ``illumination.py`` passed
the image tests until the cache was emptied). Kernels inline and link their callees, so a
kernel's true source is every kernel module. This module gives the scanline kernels a cache
locator whose source stamp is a digest of all of them (the package's modules that define Numba
functions): any change to any of them invalidates every scanline kernel, and a fresh process
compiles them anew (``make setup``'s warm-up does it once, see ``scanline/warmup.py``).

Every kernel module imports this before its first ``@nb.njit`` (the locator is chosen when a
function is decorated); ``tests/test_kernel_cache.py`` checks that they all do. Functions
outside the package keep Numba's own locators. If Numba's internals differ (a Numba without
``numba.core.caching.CacheImpl`` and its locators), nothing is registered and Numba's own
behaviour stays (``REGISTERED`` False).

Loading a cached scanline kernel also skips what Numba's loader does first: a full refresh of
the compiler's contexts, which imports every lowering module Numba has (SciPy's BLAS, NumPy's
f2py and testing among them) and installs their registries, some 300 ms of a fresh process's
start-up here, for nothing that a compiled kernel needs. A cached kernel needs the runtime's
symbols (``rtsys.initialize``: the reference counts and allocator the code calls) and, for a
parallel kernel, the thread pool, which its own reload hook starts. Compiling still refreshes
everything: Numba's compiler does it itself, at every compile (``LIGHT_LOAD`` False: Numba's
own loader).
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
KERNEL_MARKERS = (b"nb.njit", b"@overload(")  # what a kernel module's text contains


def kernel_sources(folder: Path = PACKAGE) -> list[Path]:
    """The package's modules that define Numba functions, in name order."""
    return [path for path in sorted(folder.glob("*.py")) if any(m in path.read_bytes() for m in KERNEL_MARKERS)]


def source_digest(paths: list[Path]) -> bytes:
    """SHA-256 over the files' names and contents, in the given order."""
    digest = hashlib.sha256()
    for path in paths:
        data = path.read_bytes()
        digest.update(f"{path.name}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.digest()


@functools.cache
def package_stamp() -> bytes:
    """The source stamp of every scanline kernel: the digest of :func:`kernel_sources`, computed
    once per process (Numba asks for it once per kernel, when the kernel is decorated)."""
    return source_digest(kernel_sources())


@functools.cache
def _in_package(py_file: str) -> bool:
    """Whether a kernel's file is one of the package's modules (asked twice per kernel, once
    per locator class: resolved once per file)."""
    try:
        return Path(py_file).resolve().parent == PACKAGE
    except OSError:
        return False


def _register() -> bool:
    try:
        from numba.core import caching

        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # (named so before Numba 0.6x)
        bases = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator)
    except (ImportError, AttributeError):
        return False
    if any(getattr(cls, "_scanline_package", False) for cls in impl._locator_classes):
        return True

    def locator(base):
        class PackageLocator(base):
            _scanline_package = True

            def get_source_stamp(self):
                return package_stamp()

            @classmethod
            def from_function(cls, py_func, py_file):
                return super().from_function(py_func, py_file) if _in_package(py_file) else None

        PackageLocator.__name__ = PackageLocator.__qualname__ = f"Scanline{base.__name__}"
        return PackageLocator

    # a user-set NUMBA_CACHE_DIR first, then beside the sources, as Numba orders its own
    impl._locator_classes[:0] = [locator(base) for base in bases]
    return True


def _light_load() -> bool:
    """Load cached scanline kernels without refreshing the compiler's contexts (module docstring)."""
    try:
        from numba.core import caching
        from numba.core.runtime import rtsys

        cache_class = caching.Cache
        numba_load = cache_class.load_overload
    except (ImportError, AttributeError):
        return False
    if getattr(numba_load, "_scanline_light", False):
        return True

    def load_overload(self, sig, target_context):
        if not getattr(getattr(self, "_impl", None) and self._impl.locator, "_scanline_package", False):
            return numba_load(self, sig, target_context)
        rtsys.initialize(target_context)  # (a no-op once done)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)

    load_overload._scanline_light = True
    load_overload.__doc__ = numba_load.__doc__
    cache_class.load_overload = load_overload
    return True


REGISTERED = _register()
LIGHT_LOAD = REGISTERED and _light_load()
