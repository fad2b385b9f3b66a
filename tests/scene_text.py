"""Scene files for the tests: TOML text built from Python values, and files written from it.

One writer for the scene text that tests build (the standard library only reads TOML), so a
test states its scene as values (``light("point", position=[1.5, 2.0, 3.0], intensity=4.0)``)
instead of copying TOML blocks from file to file::

    text = scene_text(polygon_object(QUAD, [[0, 1, 2, 3]]) + light("ambient", intensity=0.2))
    path = write_scene(tmp_path, text)

Values keep their Python type in the text: ``4`` is a TOML integer, ``4.0`` a float (written
with ``repr``, so it reads back bit for bit), ``nan`` and ``inf`` as TOML spells them; strings
are quoted; lists become arrays and dicts inline tables. A key that is not a bare TOML key is
quoted. Import it by name (``from tests.scene_text import ...``): pytest's ``pythonpath``
holds the repository root.
"""

from __future__ import annotations

import datetime
import json
import math
import numbers
import re
from pathlib import Path

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def toml_key(key: str) -> str:
    """``key`` as a TOML key: bare where TOML allows it, else a quoted string."""
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_string(text: str) -> str:
    return json.dumps(text).replace("\x7f", "\\u007f")  # TOML forbids a raw DEL


def toml_value(value) -> str:
    """One value as TOML: bool, int, float (``repr``; nan, inf), str, date/time, list, dict."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):  # NumPy integers too
        return str(int(value))
    if isinstance(value, numbers.Real):  # NumPy floats too: repr of the Python float
        value = float(value)
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, datetime.date | datetime.time):
        return value.isoformat()
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        if not value:
            return "{}"
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"no TOML form for {type(value).__name__}")


def toml_document(data: dict) -> str:
    """A whole document as ``key = value`` lines, one a top-level key (tables inline)."""
    return "".join(f"{toml_key(key)} = {toml_value(value)}\n" for key, value in data.items())


def table(header: str, **fields) -> str:
    """A table: its header line (``"[camera]"``, ``"[[lights]]"``) and one line a field."""
    return f"{header}\n" + "".join(f"{toml_key(key)} = {toml_value(value)}\n" for key, value in fields.items())


def camera(**fields) -> str:
    """The ``[camera]`` table."""
    return table("[camera]", **fields)


def light(kind: str, **fields) -> str:
    """One ``[[lights]]`` entry of type ``kind`` ("ambient", "point", "directional", "spot")."""
    return table("[[lights]]", type=kind, **fields)


def scene_object(**fields) -> str:
    """One ``[[objects]]`` entry (``primitive=``, ``mesh=`` or ``points=``/``faces=``)."""
    return table("[[objects]]", **fields)


def polygon_object(points, faces, **fields) -> str:
    """An ``[[objects]]`` entry of explicit polygons; coordinates written as floats.

    Parameters
    ----------
    points : (P, 3) array-like, model space
    faces : sequence of sequences of int
        Indices into ``points``, one sequence a face.
    **fields
        The object's other keys (``type="open"``, ``shading="flat"``, ``material={...}``).
    """
    points = [[float(c) for c in p] for p in points]
    faces = [[int(i) for i in f] for f in faces]
    return scene_object(points=points, faces=faces, **fields)


def scene_text(body: str, *, width: int = 48, height: int = 40, camera: str = "") -> str:
    """A scene file with a default camera at z = 4 looking at the origin.

    ``camera`` replaces the camera's lines other than the image size (TOML ``key = value``
    lines); ``body`` follows the camera (objects, lights, ``[render]``).
    """
    camera = camera or "eye = [0.0, 0.0, 4.0]\nlook_at = [0.0, 0.0, 0.0]\nfov = 40.0"
    return f"[camera]\n{camera}\nwidth = {width}\nheight = {height}\n\n{body}"


def write_scene(folder: Path, text: str, name: str = "scene.toml") -> Path:
    """Write ``text`` as the scene file ``folder / name`` (UTF-8); return its path."""
    path = Path(folder) / name
    path.write_text(text, encoding="utf-8")
    return path
