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

from .scene.build import scene_json_schema

DEFAULT_PATH = Path(__file__).resolve().parent.parent / "docs" / "scene-schema.json"


def schema_text() -> str:
    """The schema as the committed file holds it: sorted keys, 2-space indent, final newline."""
    return json.dumps(scene_json_schema(), indent=2, sort_keys=True) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scanline.schema", description=__doc__.split("\n")[0])
    parser.add_argument("-o", "--output", type=Path, default=DEFAULT_PATH, help="where to write it")
    parser.add_argument("--check", action="store_true", help="only check that the file is current")
    args = parser.parse_args(argv)
    text = schema_text()
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.is_file() else ""
        if current != text:
            print(f"{args.output} is out of date: run python -m scanline.schema", file=sys.stderr)
            return 1
        return 0
    args.output.write_text(text, encoding="utf-8")
    print(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
