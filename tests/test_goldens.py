"""Golden images of the thesis scenes.

Tolerance model: the renderer is deterministic, so a render must match its golden to a
max-abs error of 1e-5 in linear RGB (room for a different CPU's rounding of the same float64
arithmetic, far below one 8-bit step, 1/255). Goldens are rendered at 160 x 160 to keep the
repository small. On failure the evidence (ours, golden, |difference|) is written beside the
test's temporary folder and the paths are printed. Regenerate with ``make goldens``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import scanline
from tests.conftest import ROOT, assert_finite

GOLDENS = ROOT / "tests" / "goldens"
SCENES = sorted((ROOT / "scenes" / "thesis").glob("*.toml"))
SIZE = 160
MAX_ABS = 1e-5


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_thesis_scene_matches_golden(path: Path, regenerate_goldens: bool, tmp_path: Path):
    scene = scanline.load_scene(path)
    frame = scanline.render(scene, scanline.RenderOptions(width_px=SIZE, height_px=SIZE))
    assert_finite(frame)
    golden_path = GOLDENS / f"{path.stem}.exr"
    if regenerate_goldens:
        scanline.write_image(golden_path, frame)
        pytest.skip(f"regenerated {golden_path}")
    assert golden_path.exists(), f"no golden for {path.stem}: run `make goldens`"
    golden, _ = scanline.read_image(golden_path)
    error = np.abs(frame.rgb - golden[..., :3])
    if error.max() > MAX_ABS:
        evidence = tmp_path / path.stem
        scanline.write_image(evidence.with_name(f"{path.stem}-ours.exr"), frame)
        scanline.write_image(evidence.with_name(f"{path.stem}-golden.exr"), golden[..., :3])
        scanline.write_image(evidence.with_name(f"{path.stem}-diff.exr"), error)
        pytest.fail(
            f"{path.stem}: max abs error {error.max():.3g} > {MAX_ABS} at "
            f"{np.unravel_index(error.argmax(), error.shape)}; evidence in {tmp_path}"
        )
