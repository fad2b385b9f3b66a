"""The ``crosscheck`` command: Mitsuba references, the report, and image metrics.

    crosscheck report [SCENE|FOLDER ...] [--quick] [-o DIR [--mkdir]] [--no-cache]
    crosscheck refs [SCENE|FOLDER ...] [--quick] [--no-cache]
    crosscheck compare TEST.exr REFERENCE.exr [--json]
    crosscheck sweep SWEEP.toml [-o DIR] [--quick] [--workers N | --scheduler ADDRESS] [--resume]
    crosscheck export SCENE -o DIR [--mkdir] [--technique T] [--reference K] [--plugins | --builtin]
    crosscheck render-xml SCENE.xml -o IMAGE [--spp N]

With no scene, ``report`` and ``refs`` take every scene in ``scenes/thesis`` and
``scenes/technique`` of the checkout the package lives in, whatever the working directory
(an installed copy outside a checkout needs the scenes named). ``report`` writes into the
checkout's ``reports/latest`` (``reports/quick`` with ``--quick``) unless ``-o`` says
otherwise, and prints the path of ``index.html``.
Failures follow the rule both commands share (:mod:`scanline.commands`): bad input (a scene,
an image, an option, two scenes with one id) ends with one line ``crosscheck: error: ...`` on
stderr naming the file, the key and what was expected, exit status 2, and nothing written; a
closed standard output (``crosscheck compare a.png b.png | true``) ends quietly. ``-o DIR``
is created inside an existing folder; a missing parent is refused unless ``--mkdir``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from scanline.commands import OneLineParser, run_command
from scanline.errors import InputError

from . import locations, sweep


def _parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="crosscheck", description="Scanline renderer against Mitsuba 3")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    report = commands.add_parser("report", help="render, compare and write the report")
    report.add_argument("scenes", nargs="*", type=Path, help="scene files or folders")
    report.add_argument("--quick", action="store_true", help="small images (what CI uses)")
    report.add_argument("-o", "--output", type=Path, help="report folder (created inside an existing folder)")
    report.add_argument("--mkdir", action="store_true", help="create the output's missing parent folders")
    report.add_argument("--no-cache", action="store_true", help="render references anew")
    report.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    refs = commands.add_parser("refs", help="render (or reuse) the Mitsuba references only")
    refs.add_argument("scenes", nargs="*", type=Path, help="scene files or folders")
    refs.add_argument("--quick", action="store_true", help="small images")
    refs.add_argument("--no-cache", action="store_true", help="render references anew")
    compare = commands.add_parser("compare", help="metrics of a test image against a reference")
    compare.add_argument("test", type=Path, help="test image (EXR linear, or PNG sRGB)")
    compare.add_argument("reference", type=Path, help="reference image")
    compare.add_argument("--json", action="store_true", help="print JSON")
    export = commands.add_parser("export", help="write the scene as Mitsuba 3 XML and PLY meshes (crosscheck.export)")
    export.add_argument("scene", type=Path, help="scene file (TOML)")
    export.add_argument("-o", "--output", type=Path, required=True, help="folder for scene.xml and meshes/")
    export.add_argument("--mkdir", action="store_true", help="create the output's missing parent folders")
    export.add_argument("--technique", choices=("flat", "gouraud", "phong"), help="shading override")
    export.add_argument("--reference", choices=("same-mesh", "true-surface", "exact-shadows"), default="same-mesh")
    plugin_set = export.add_mutually_exclusive_group()
    plugin_set.add_argument("--plugins", action="store_true", help="the project's plugins (default)")
    plugin_set.add_argument("--builtin", action="store_true", help="built-in plugins only")
    render_xml = commands.add_parser("render-xml", help="render Mitsuba XML with the project's plugins registered")
    render_xml.add_argument("scene", type=Path, help="Mitsuba 3 XML scene")
    render_xml.add_argument("-o", "--output", type=Path, required=True, help="image (.exr linear, .png sRGB)")
    render_xml.add_argument("--spp", type=int, help="samples per pixel (the XML's $spp parameter)")
    sweep.add_parser(commands)  # crosscheck sweep: its options and its code live in crosscheck.sweep
    return parser


def scene_paths(given: list[Path]) -> list[Path]:
    """Scene files from the command line (folders expand to their ``*.toml``)."""
    from .evaluate import discover_scenes

    if not given:
        folder = locations.scenes_folder()
        if folder is None:
            raise InputError(
                "<command line>", "scenes",
                f"expected scene files or folders: none given, and the crosscheck package "
                f"({locations.PACKAGE}) is not in a checkout of the project, which has scenes/",
            )  # fmt: skip
        found = discover_scenes(folder)
        if not found:
            raise InputError("<command line>", "scenes", f"no scene given and none in {folder}/thesis or technique")
        return found
    out: list[Path] = []
    for path in given:
        if path.is_dir():
            inside = sorted(path.glob("*.toml"))
            if not inside:
                raise InputError(path, "", "expected a folder holding scene files (*.toml)")
            out += inside
        elif path.is_file():
            out.append(path)
        else:
            raise InputError(path, "", "scene file not found")
    return out


def _check_output_folder(path: Path, *, mkdir: bool) -> Path:
    """The report folder ``path``: created by the report inside an existing folder, as an
    image is; its missing parents are refused unless ``mkdir`` (``--mkdir``) allows them."""
    existing = next((p for p in (path, *path.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise InputError(existing, "", "expected a folder, got a file")
    if not mkdir and existing not in (path, path.parent):
        raise InputError(path.parent, "", "expected an existing folder (create it, or pass --mkdir)")
    return path


def _load_scenes(paths: list[Path]) -> None:
    """Validate every scene before any rendering (bad input fails fast, writes nothing)."""
    from scanline.scene import load_scene

    for p in paths:
        load_scene(p)


def cmd_report(args) -> int:
    from . import evaluate, report
    from .claims import settle_claims

    paths = scene_paths(args.scenes)
    evaluate.scene_ids(paths)  # unique ids, before any work
    default = locations.reports_folder() / ("quick" if args.quick else "latest")
    out = _check_output_folder(args.output or default, mkdir=args.mkdir)
    _load_scenes(paths)
    cache = None
    if args.no_cache:
        import tempfile

        cache = Path(tempfile.mkdtemp(prefix="crosscheck-refs-"))
    ev = evaluate.evaluate(paths, quick=args.quick, cache=cache, progress=not args.quiet)
    written = report.write_report(ev, out)
    from .measured import load_measured

    claims = settle_claims(ev, measured=load_measured())
    for c in claims:
        if c["verdict"] != "not yet testable":
            print(f"claim {c['id']}: {c['verdict']}")
    print(written["html"].resolve())
    return 0


def cmd_refs(args) -> int:
    from scanline.scene import load_scene

    from . import references
    from . import to_mitsuba as tm
    from .evaluate import TECHNIQUES, image_size, scene_ids

    ids = scene_ids(scene_paths(args.scenes))
    _load_scenes(list(ids.values()))
    for sid, path in ids.items():
        scene = load_scene(path)
        width, height = image_size(scene, quick=args.quick)
        first, *others = tm.reference_kinds(scene)  # same-mesh, or exact-shadows on a shadowed scene
        jobs = [(kind, None) for kind in others] + [(first, t) for t in TECHNIQUES]
        if "true-surface" not in others:
            jobs.insert(0, ("true-surface", None))  # a mesh file: reported as skipped, as before
        for kind, technique in jobs:
            try:
                ref = references.get_reference(
                    scene, reference=kind, technique=technique, width_px=width, height_px=height,
                    use_cache=not args.no_cache,
                )  # fmt: skip
            except tm.NoTrueSurface as error:
                print(f"{sid} {kind}: skipped ({error})")
                continue
            state = "cached" if ref.meta.get("cached") else "rendered"
            print(
                f"{sid} {kind}{' ' + technique if technique else ''} "
                f"{width}x{height}: {state}, Mitsuba {ref.meta['mitsuba_ms']:.1f} ms "
                f"({ref.meta['variant']}), key {ref.meta['key']}"
            )
    return 0


def cmd_compare(args) -> int:
    from scanline.image_io import read_image

    from . import metrics

    images = []
    for path in (args.test, args.reference):
        pixels, names = read_image(path)
        if pixels.shape[2] < 3:
            raise InputError(path, "", f"expected an RGB image, got channels {names}")
        images.append(pixels[..., :3])
    if images[0].shape != images[1].shape:
        raise InputError(
            args.reference, "",
            f"expected the size of {args.test} ({images[0].shape[1]}x{images[0].shape[0]}), "
            f"got {images[1].shape[1]}x{images[1].shape[0]}",
        )  # fmt: skip
    for path, img in zip((args.test, args.reference), images, strict=True):
        if not (img == img).all() or (abs(img) == math.inf).any():
            raise InputError(path, "", "expected finite pixel values (found NaN or inf)")
    m = metrics.compare(images[0], images[1]).as_dict()
    if args.json:
        print(json.dumps({k: (str(v) if isinstance(v, float) and not math.isfinite(v) else v)
                          for k, v in m.items()}))  # fmt: skip
    else:
        for k, v in m.items():
            print(f"{k:>18}: {v:.6g}")
    return 0


def cmd_export(args) -> int:
    from . import export

    return export.cmd_export(args, out_dir=_check_output_folder(args.output, mkdir=args.mkdir))


def cmd_render_xml(args) -> int:
    from . import export

    return export.cmd_render_xml(args)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``crosscheck`` console script: the exit status of
    :func:`scanline.commands.run_command` (one line on stderr for any failure)."""

    def work() -> int:
        args = _parser().parse_args(argv)
        commands = {"report": cmd_report, "refs": cmd_refs, "compare": cmd_compare,
                    "export": cmd_export, "render-xml": cmd_render_xml, "sweep": sweep.cmd_sweep}  # fmt: skip
        return commands[args.command](args)

    return run_command("crosscheck", work, memory_hint="try --quick")


if __name__ == "__main__":
    raise SystemExit(main())
