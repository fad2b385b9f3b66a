"""Write (or check) ``docs/sweep-schema.json``, the JSON Schema of the sweep file.

    python -m crosscheck.sweep.schema            # regenerate docs/sweep-schema.json
    python -m crosscheck.sweep.schema --check    # exit 1 if the committed file is out of date

Generated from the pydantic models of :mod:`crosscheck.sweep.spec`, as ``scanline.schema``
does for scene files; editors that read JSON Schema for TOML (Taplo, Even Better TOML) check a
sweep file as it is typed (``#:schema ../docs/sweep-schema.json`` on its first line). The
checks that need the file system or several values at once (scene globs, spp below
reference_spp, setting values) are the loader's only.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .spec import sweep_json_schema

DEFAULT_PATH = Path(__file__).resolve().parents[2] / "docs" / "sweep-schema.json"


def schema_text() -> str:
    """The schema as the committed file holds it: sorted keys, 2-space indent, final newline."""
    return json.dumps(sweep_json_schema(), indent=2, sort_keys=True) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m crosscheck.sweep.schema", description=__doc__.split("\n")[0])
    parser.add_argument("-o", "--output", type=Path, default=DEFAULT_PATH, help="where to write it")
    parser.add_argument("--check", action="store_true", help="only check that the file is current")
    args = parser.parse_args(argv)
    text = schema_text()
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.is_file() else ""
        if current != text:
            print(f"{args.output} is out of date: run python -m crosscheck.sweep.schema", file=sys.stderr)
            return 1
        return 0
    args.output.write_text(text, encoding="utf-8")
    print(args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
