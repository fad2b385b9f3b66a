"""``make demo``: render every scene in scenes/thesis/ into out/ (PNG and EXR)."""

from __future__ import annotations

import sys
from pathlib import Path

from .image_io import write_image
from .pipeline import RenderOptions, render
from .scene import load_scene
from .startup import kernel_time


def main(scene_folder: str = "scenes/thesis", out_folder: str = "out") -> int:
    out = Path(out_folder)
    out.mkdir(parents=True, exist_ok=True)
    scenes = sorted(Path(scene_folder).glob("*.toml"))
    if not scenes:
        print(f"no scenes in {scene_folder}", file=sys.stderr)
        return 2
    for path in scenes:
        scene = load_scene(path)
        with kernel_time() as kernels_ms:
            frame = render(scene, RenderOptions(aovs=("depth", "normal", "object", "face")))
        write_image(out / f"{path.stem}.png", frame)
        write_image(out / f"{path.stem}.exr", frame)
        # the first render of a kernel loads (or, with an empty cache, compiles) it: said apart
        loading = f" (+ {kernels_ms[0]:.0f} ms loading kernels)" if kernels_ms[0] >= 1 else ""
        render_ms = frame.timings_ms["total"] - kernels_ms[0]
        print(f"{out / path.stem}.png and .exr: {frame.width_px} x {frame.height_px}, {render_ms:.1f} ms{loading}")
    print(f"rendered {len(scenes)} scenes into {out.resolve()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
