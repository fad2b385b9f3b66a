"""Write (or check) ``docs/scene-schema.json``, the JSON Schema of the scene format.

    python -m scanline.schema            # regenerate docs/scene-schema.json
    python -m scanline.schema --check    # exit 1 if the committed file is out of date

The schema is generated from the pydantic models in :mod:`scanline.scene.spec`; editors that read
JSON Schema for TOML (Taplo, Even Better TOML) can use it to check scene files as they are
typed. It is the shape of a scene file; the limits that depend on several values at once
(pixel count, the scene's face budget, mesh files) are checked by the loader only.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .files import write_atomic
from .scene.build import scene_json_schema

DEFAULT_PATH = Path(__file__).resolve().parent.parent / "docs" / "scene-schema.json"


def json_text(schema: dict) -> str:
    """A schema as the committed files hold it: sorted keys, 2-space indent, final newline."""
    return json.dumps(schema, indent=2, sort_keys=True) + "\n"


def schema_text() -> str:
    """The scene schema as ``docs/scene-schema.json`` holds it."""
    return json_text(scene_json_schema())


def write_or_check(text: str, *, prog: str, default_path: Path, argv: list[str] | None = None) -> int:
    """The command line of a schema file: write ``text`` to it, or (``--check``) exit 1 if it differs.

    Shared by ``python -m scanline.schema`` and ``python -m crosscheck.sweep.schema``.
    """
    parser = argparse.ArgumentParser(prog=f"python -m {prog}", description="write or check a JSON Schema file")
    parser.add_argument("-o", "--output", type=Path, default=default_path, help="where to write it")
    parser.add_argument("--check", action="store_true", help="only check that the file is current")
    args = parser.parse_args(argv)
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.is_file() else ""
        if current != text:
            print(f"{args.output} is out of date: run python -m {prog}", file=sys.stderr)
            return 1
        return 0
    write_atomic(args.output, text.encode("utf-8"))
    print(args.output)
    return 0


def main(argv: list[str] | None = None) -> int:
    return write_or_check(schema_text(), prog="scanline.schema", default_path=DEFAULT_PATH, argv=argv)


if __name__ == "__main__":
    sys.exit(main())
