"""Fill Numba's cache: compile every kernel for the kinds of render the commands make.

``make setup`` runs ``python -m scanline.warmup`` once per install and again whenever a
source file of the package changes (the Makefile's ``.venv/.kernels`` stamp), so that the
README's first command (``make demo``), ``scanline render`` and ``crosscheck report`` load the
kernels from the cache instead of compiling them (about 40 s on this project's 2-core
machine, announced on stderr, see :mod:`scanline.startup`).

A kernel is compiled once per combination of argument types, and the types follow the
options: with or without AOVs, transparent layers, antialiasing, shadow volumes or maps, a
shading override, one thread or several. :func:`cases` renders every scene of ``scenes/thesis`` and
``scenes/technique`` at a few pixels with each such combination, which is what the commands
ask for; the image size does not change a type. ``tests/test_warmup.py`` checks, in the
cache the set-up filled (an empty one before it, on a fresh clone), that the demo's,
``scanline render``'s and the quick report's renders compile nothing.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator
from pathlib import Path

#: The scene folders the warm-up renders (those of the repository; a missing one is skipped).
SCENE_FOLDERS = ("scenes/thesis", "scenes/technique")
#: Image side of the warm-up renders, in pixels (any size compiles the same kernels).
SIDE_PX = 12
#: The option sets every scene is rendered with: what the demo (AOVs), ``scanline render``
#: (none), and the crosscheck's technique overrides ask for.
PER_SCENE = (
    {},
    {"aovs": ("depth", "normal", "object", "face")},
    {"shading": "flat"},
    {"shading": "gouraud"},
    {"shading": "phong"},
)
#: Options tried on every scene beside those, each with every shading override: the
#: techniques a scene can switch on from the command line.
VARIANTS = (
    {"antialias": (2, 2)},
    {"antialias": (2, 2), "antialias_shading": "per-sample"},
    {"antialias": (2, 2), "aovs": ("depth", "normal", "object", "face", "coverage")},
    {"aovs": ("coverage",)},
    {"shadows": "volumes"},
    {"shadows": "map", "shadow_map_resolution": 16},
    {"transparency": "off"},
    {"interpolation": "mean-value"},
)
SHADINGS = (None, "flat", "gouraud", "phong")
#: Each case on one thread and on two: a small image scans on the calling thread
#: (``scan_bands_serial``), a large one on every thread (``scan_bands``), two kernels.
THREADS = (1, 2)


def cases(root: Path) -> Iterator[tuple[Path, dict]]:
    """(scene file, RenderOptions fields) of every warm-up render."""
    for folder in SCENE_FOLDERS:
        for path in sorted((root / folder).glob("*.toml")):
            for options in PER_SCENE:
                yield path, options
            for options in VARIANTS:
                for shading in SHADINGS:
                    yield path, {**options, **({"shading": shading} if shading else {})}


def kernel_cache_counts() -> tuple[int, int]:
    """(signatures compiled, signatures loaded from the cache) by this process's kernels so far."""
    from .startup import scanline_kernels

    compiled = loaded = 0
    for kernel in {id(k): k for k in scanline_kernels()}.values():  # a kernel imported by two modules: once
        compiled += sum(kernel.stats.cache_misses.values())
        loaded += sum(kernel.stats.cache_hits.values())
    return compiled, loaded


def warm_up(root: Path, *, out=sys.stderr) -> tuple[int, int, float]:
    """Render every case (:func:`cases`); returns (compiled, loaded, seconds)."""
    from .errors import InputError
    from .pipeline import RenderOptions, render
    from .scene import load_scene

    started = time.perf_counter()
    loaded_scenes: dict[Path, object] = {}
    for path, options in cases(root):
        if path not in loaded_scenes:
            loaded_scenes[path] = load_scene(path)
        scene = loaded_scenes[path]
        for threads in THREADS:
            fields = {"width_px": SIDE_PX, "height_px": SIDE_PX, "threads": threads, **options}
            try:
                render(scene, RenderOptions(**fields))
            except InputError as error:  # an option this scene refuses (e.g. a shading it lacks)
                print(f"scanline warm-up: skipped {path.name} with {options}: {error}", file=out)
    compiled, loaded = kernel_cache_counts()
    return compiled, loaded, time.perf_counter() - started


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scanline.warmup", description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1],
                        help="the repository holding scenes/ (default: this package's)")  # fmt: skip
    args = parser.parse_args(argv)
    if not any((args.root / f).is_dir() for f in SCENE_FOLDERS):
        print(f"scanline warm-up: no {' or '.join(SCENE_FOLDERS)} under {args.root}: nothing to compile",
              file=sys.stderr)  # fmt: skip
        return 0
    print("scanline warm-up: filling Numba's kernel cache (compiled once per install or source change)",
          file=sys.stderr)  # fmt: skip
    compiled, loaded, seconds = warm_up(args.root)
    print(f"scanline warm-up: {compiled} kernel signatures compiled, {loaded} loaded from the cache, "
          f"in {seconds:.1f} s", file=sys.stderr)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
