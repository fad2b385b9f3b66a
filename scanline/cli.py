"""The ``scanline`` command: render a scene file, or describe what a render would do.

    scanline render SCENE -o OUT.png|OUT.exr [--width W] [--height H] [--shading S]
                    [--specular M] [--aov depth,normal,object,face] [--threads N] [--explain]
    scanline info SCENE [--width W] [--height H] [--shading S] [--aov ...]

Bad input (a scene file, a mesh file or an option) ends with one line on stderr naming the
file, the key and what was expected, exit status 2, and nothing written.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .errors import InputError


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="scanline", description="Scanline Z-buffer renderer (Scanline-ProSIm)")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def common(sub: argparse.ArgumentParser) -> None:
        sub.add_argument("scene", type=Path, help="scene file (TOML, see docs/scene-format.md)")
        sub.add_argument("--width", type=int, help="image width in pixels (default: the scene's)")
        sub.add_argument("--height", type=int, help="image height in pixels (default: the scene's)")
        sub.add_argument("--shading", choices=("flat", "gouraud", "phong"), help="shade every object so")
        sub.add_argument("--specular", choices=("blinn", "phong"), help="specular model")
        sub.add_argument("--aov", default="", help="comma-separated: depth,normal,object,face")
        sub.add_argument("--threads", type=int, help="threads for the kernels (default: all cores)")

    render = commands.add_parser("render", help="render a scene to an EXR or PNG file")
    common(render)
    render.add_argument("-o", "--output", type=Path, required=True, help="output .exr or .png")
    render.add_argument("--explain", action="store_true", help="print the render plan and why")
    render.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    info = commands.add_parser("info", help="objects, faces, edges, lights, and the render plan")
    common(info)
    return parser


def _options(args):
    from .pipeline import RenderOptions

    aovs = tuple(a.strip() for a in args.aov.split(",") if a.strip())
    try:
        return RenderOptions(
            width_px=args.width, height_px=args.height, shading=args.shading,
            specular=args.specular, aovs=aovs, threads=args.threads,
        )  # fmt: skip
    except InputError as error:
        raise InputError("<command line>", "--" + error.key.replace("_px", ""), error.expected) from None


def _render(args) -> None:
    from .image_io import check_output_path, write_image
    from .pipeline import render
    from .scene import load_scene

    options = _options(args)
    output = check_output_path(args.output)
    if output.suffix.lower() == ".png" and options.aovs:
        raise InputError("<command line>", "--aov", "AOVs need an .exr output (PNG holds RGB only)")
    scene = load_scene(args.scene)
    frame = render(scene, options)
    write_image(output, frame)
    if args.explain:
        print(frame.plan.explain())
    if not args.quiet:
        print(f"{output}: {frame.width_px} x {frame.height_px}, {frame.timings_ms['total']:.1f} ms")


def _info(args) -> None:
    from .pipeline import describe
    from .scene import load_scene

    scene = load_scene(args.scene)
    print(describe(scene, _options(args)))


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        {"render": _render, "info": _info}[args.command](args)
    except InputError as error:
        sys.stderr.write(f"scanline: error: {error}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("scanline: interrupted, nothing written\n")
        return 130
    except MemoryError:
        sys.stderr.write("scanline: error: out of memory (try a smaller resolution)\n")
        return 2
    except Exception as error:  # a bug: one line, unless asked for the traceback
        if os.environ.get("SCANLINE_DEBUG"):
            raise
        sys.stderr.write(f"scanline: internal error: {type(error).__name__}: {error}\n")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
