"""scanline/kernel_cache.py: every scanline kernel's cache is keyed by all the kernel modules."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from scanline import kernel_cache, pipeline, startup


def test_every_kernel_module_registers_the_locator_before_its_first_kernel():
    for path in kernel_cache.kernel_sources():
        if path.name == "kernel_cache.py":
            continue
        text = path.read_text()
        registered = text.find("from . import kernel_cache")
        first_kernel = min(m.start() for m in re.finditer(r"@nb\.njit|@overload\(", text))
        assert 0 <= registered < first_kernel, path.name


def test_the_scanline_kernels_use_the_package_locator():
    assert kernel_cache.REGISTERED
    assert pipeline.render  # every stage module and its kernels imported
    kernels = startup.scanline_kernels()
    assert len(kernels) > 20
    for kernel in kernels:
        locator = kernel._cache._impl.locator
        assert getattr(type(locator), "_scanline_package", False), kernel
        assert locator.get_source_stamp() == kernel_cache.package_stamp()


def test_the_stamp_follows_every_kernel_module_and_no_other(tmp_path: Path):
    for path in kernel_cache.kernel_sources():
        shutil.copy(path, tmp_path / path.name)
    (tmp_path / "notes.py").write_text('"""not a kernel module"""\n')
    sources = kernel_cache.kernel_sources(tmp_path)
    assert "notes.py" not in {p.name for p in sources} and "illumination.py" in {p.name for p in sources}
    before = kernel_cache.source_digest(sources)
    (tmp_path / "notes.py").write_text('"""still not one"""\n')
    assert kernel_cache.source_digest(kernel_cache.kernel_sources(tmp_path)) == before
    # a callee's module changes (here the illumination model): every kernel's stamp changes
    model = tmp_path / "illumination.py"
    model.write_text(model.read_text().replace("ks0 * highlight", "ks0 * highlight * 1.0000001", 1))
    assert kernel_cache.source_digest(kernel_cache.kernel_sources(tmp_path)) != before


LOAD_ONLY = """
import hashlib, sys
import numpy as np
import scanline
from scanline import kernel_cache
frame = scanline.render(scanline.load_scene({scene!r}), scanline.RenderOptions(width_px=48, height_px=32))
print(kernel_cache.LIGHT_LOAD, "scipy.linalg" in sys.modules, hashlib.sha256(np.ascontiguousarray(frame.rgb).tobytes()).hexdigest())
"""


def test_a_cached_kernel_loads_without_the_compilers_full_refresh_and_renders_the_same():
    """A fresh process loads the cached kernels without Numba's context refresh (which imports
    SciPy's BLAS among some 200 modules): the same pixels as this process's render."""
    import hashlib
    import subprocess
    import sys

    import numpy as np

    import scanline

    scene = str(Path(__file__).resolve().parents[1] / "scenes" / "thesis" / "spheres.toml")
    here = scanline.render(scanline.load_scene(scene), scanline.RenderOptions(width_px=48, height_px=32))  # (cached)
    done = subprocess.run([sys.executable, "-c", LOAD_ONLY.format(scene=scene)], capture_output=True, text=True,
                          timeout=600, check=True)  # fmt: skip
    light, blas_loaded, digest = done.stdout.split()
    assert light == "True" and blas_loaded == "False", done.stderr
    assert digest == hashlib.sha256(np.ascontiguousarray(here.rgb).tobytes()).hexdigest()
