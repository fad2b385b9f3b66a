"""The ``scanline`` command: render a scene file, or describe what a render would do.

    scanline render SCENE -o OUT.png|OUT.exr [--mkdir] [--width W] [--height H] [--shading S]
                    [--specular M] [--aov depth,normal,object,face,coverage] [--threads N]
                    [--transparency on|off] [--interpolation scanline|perspective|mean-value]
                    [--aa MxN] [--aa-shading centre|centroid|per-sample] [-D NAME=VALUE ...]
                    [--shadows none|volumes|map] [--transparent-casters per-face|silhouette]
                    [--shadow-map-resolution N] [--explain]
    scanline info SCENE [--width W] [--height H] [--shading S] [--aov ...] [--transparency on|off]
                  [--interpolation ...] [--shadows ...]

Bad input (a scene file, a mesh file, an option, an output folder that does not exist) ends
with one line on stderr, ``scanline: error: FILE: KEY: what was expected``, exit status 2, and
nothing written; the other exits are in :mod:`scanline.commands`. Warnings about a legal scene
(:func:`scanline.scene_warnings.scene_warnings`) are printed once each on stderr as
``scanline: warning: ...``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .commands import (
    OneLineParser,
    collector_paused,
    exit_process,
    one_shot,
    output_folder,
    print_warnings,
    run_command,
)
from .errors import InputError
from .frame import AOV_NAMES
from .scene.limits import AA_SHADINGS, INTERPOLATIONS, SHADOW_TECHNIQUES, TRANSPARENT_CASTERS

PROG = "scanline"


def _parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROG, description="Scanline Z-buffer renderer (Scanline-ProSIm)")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

    def common(sub: argparse.ArgumentParser) -> None:
        sub.add_argument(
            "scene", type=Path, help="scene file: TOML (docs/scene-format.md) or Mitsuba 3 XML (docs/mitsuba-xml.md)"
        )
        sub.add_argument("--width", type=int, help="image width in pixels (default: the scene's)")
        sub.add_argument("--height", type=int, help="image height in pixels (default: the scene's)")
        sub.add_argument("--shading", choices=("flat", "gouraud", "phong"), help="shade every object so")
        sub.add_argument("--specular", choices=("blinn", "phong"), help="specular model")
        sub.add_argument("--aov", default="", help=f"comma-separated, EXR only: {','.join(AOV_NAMES)}")
        sub.add_argument("--threads", type=int, help="threads for the kernels (default: all cores)")
        sub.add_argument(
            "--transparency", choices=("on", "off"), default="on",
            help="off: render transparent materials as opaque (for comparison and timing)",
        )  # fmt: skip
        sub.add_argument(
            "-D", dest="define", action="append", type=_definition, default=[], metavar="NAME=VALUE",
            help="a Mitsuba XML scene's $NAME (as mitsuba -D gives it); repeatable",
        )  # fmt: skip
        sub.add_argument(
            "--aa", type=_subpixels, metavar="MxN",
            help="antialiasing: M columns by N rows of subpixels on edge pixels (1x1: off; default: the scene's)",
        )  # fmt: skip
        sub.add_argument(
            "--aa-shading", choices=AA_SHADINGS, help="where an edge pixel's surfaces are shaded (default: the scene's)"
        )
        sub.add_argument(
            "--interpolation", choices=INTERPOLATIONS,
            help="interpolate every object's colours and normals inside its faces so (default: the scene's)",
        )  # fmt: skip
        sub.add_argument(
            "--shadows", choices=SHADOW_TECHNIQUES,
            help="shadow technique: volumes (exact), map (shadow maps) or none (default: the scene's)",
        )  # fmt: skip
        sub.add_argument(
            "--transparent-casters", choices=TRANSPARENT_CASTERS,
            help="shadow volumes of transparent casters: per-face (correct) or silhouette (the thesis')",
        )  # fmt: skip
        sub.add_argument(
            "--shadow-map-resolution", type=int, metavar="N",
            help="texels per side of each shadow map face (default: the scene's shadow_map.resolution)",
        )  # fmt: skip

    render = commands.add_parser("render", help="render a scene to an EXR or PNG file")
    common(render)
    render.add_argument("-o", "--output", type=Path, required=True, help="output .exr or .png")
    render.add_argument("--mkdir", action="store_true", help="create the output's folder if it does not exist")
    render.add_argument("--explain", action="store_true", help="print the render plan and why")
    render.add_argument("-q", "--quiet", action="store_true", help="print nothing on success (warnings still)")
    info = commands.add_parser("info", help="objects, faces, edges, lights, and the render plan")
    common(info)
    return parser


def _definition(text: str) -> tuple[str, str]:
    """``-D NAME=VALUE``: a parameter name and its value (the XML reader checks the value)."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not name.strip().replace("_", "a").isalnum():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE with a name of letters, digits and _, got {text!r}")
    return name.strip(), value


def _subpixels(text: str) -> tuple[int, int]:
    """``--aa MxN``: two whole numbers joined by ``x`` (their range is checked with the options)."""
    columns, sep, rows = text.lower().partition("x")
    if not (sep and columns.strip().isdigit() and rows.strip().isdigit()):
        raise argparse.ArgumentTypeError(f"expected MxN, such as 4x4, got {text!r}")
    return int(columns), int(rows)


def _options(args):
    from .pipeline import RenderOptions

    try:
        return RenderOptions(
            width_px=args.width, height_px=args.height, shading=args.shading,
            specular=args.specular, aovs=args.aov, threads=args.threads, transparency=args.transparency,
            interpolation=args.interpolation, antialias=args.aa, antialias_shading=args.aa_shading,
            shadows=args.shadows, transparent_casters=args.transparent_casters,
            shadow_map_resolution=args.shadow_map_resolution,
        )  # fmt: skip
    except InputError as error:
        flags = {"antialias": "aa", "antialias_shading": "aa-shading"}
        flag = flags.get(error.key, error.key.replace("_px", "").replace("_", "-"))
        raise InputError("<command line>", "--" + flag, error.expected) from None


def _load(args):
    """The scene and whether the kernels are about to be compiled (warnings and notice printed)."""
    from .scene import load_scene
    from .scene_warnings import scene_warnings
    from .startup import FIRST_COMPILE_S, kernel_cache_empty

    scene = load_scene(args.scene, parameters=dict(args.define) or None)
    print_warnings(PROG, scene_warnings(scene))
    compiling = kernel_cache_empty()
    if compiling:
        sys.stderr.write(
            f"{PROG}: compiling the renderer's kernels into Numba's cache: this first run takes about "
            f"{FIRST_COMPILE_S} s, later runs load them in under a second\n"
        )
        sys.stderr.flush()
    return scene, compiling


def _render(args) -> None:
    with collector_paused():  # (the imports and the scene: commands.py)
        from .image_io import check_output_path, write_image
        from .pipeline import render
        from .startup import kernel_time, now_ms, process_age_ms

        options = _options(args)
        output = check_output_path(args.output)
        output_folder(output.parent, mkdir=args.mkdir, key="--output")
        if output.suffix.lower() == ".png" and options.aovs:
            raise InputError("<command line>", "--aov", "AOVs need an .exr output (PNG holds RGB only)")
        scene, compiling = _load(args)
    before_render_ms = process_age_ms()
    with kernel_time() as kernels_ms:
        frame = render(scene, options)
    start = now_ms()
    write_image(output, frame)
    write_ms = now_ms() - start
    if args.explain:
        print(frame.plan.explain())
    if not args.quiet:
        render_ms = max(frame.timings_ms["total"] - kernels_ms[0], 0.0)
        startup = f"kernels {'compiled' if compiling else 'loaded'} in {kernels_ms[0]:.0f} ms"
        if before_render_ms is not None:
            total = before_render_ms + kernels_ms[0]
            startup = f"start-up {total:.0f} ms: imports and scene {before_render_ms:.0f} ms, {startup}"
        print(
            f"{output}: {frame.width_px} x {frame.height_px}, render {render_ms:.1f} ms, written in {write_ms:.0f} ms "
            f"({startup})"
        )


def _info(args) -> None:
    with collector_paused():  # (the imports and the scene, as in _render)
        from .pipeline import describe

        options = _options(args)
        scene, _ = _load(args)
    print(describe(scene, options))


def main(argv: list[str] | None = None) -> int:
    """Run the ``scanline`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    args = _parser().parse_args(argv)
    return run_command(PROG, lambda: {"render": _render, "info": _info}[args.command](args))


def entry() -> None:
    """The ``scanline`` console script and ``python -m scanline``: :func:`main`, then the
    process ends without the interpreter's teardown (:func:`scanline.commands.exit_process`)."""
    one_shot()
    exit_process(main())


if __name__ == "__main__":
    entry()
