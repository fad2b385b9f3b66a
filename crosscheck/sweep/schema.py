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

from pathlib import Path

from scanline.schema import json_text, write_or_check

from .spec import sweep_json_schema

DEFAULT_PATH = Path(__file__).resolve().parents[2] / "docs" / "sweep-schema.json"


def schema_text() -> str:
    """The sweep schema as ``docs/sweep-schema.json`` holds it."""
    return json_text(sweep_json_schema())


def main(argv: list[str] | None = None) -> int:
    return write_or_check(schema_text(), prog="crosscheck.sweep.schema", default_path=DEFAULT_PATH, argv=argv)


if __name__ == "__main__":
    raise SystemExit(main())
