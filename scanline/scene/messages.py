"""How scene-file mistakes are worded: values shown TOML-style, and checks that know their key.

Plain Python (no pydantic), so that checks such as :func:`scanline.scene.limits.check_image_size`
can be used without loading the schema.
"""

from __future__ import annotations

import datetime
import math
from typing import Any


class KeyedError(ValueError):
    """A check that knows the key it is about, relative to the value being validated."""

    def __init__(self, location: tuple, message: str) -> None:
        super().__init__(message)
        self.location = tuple(location)


def show(value: Any) -> str:
    """A short, TOML-flavoured rendering of a value for an error message."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value) if abs(value) < 10**30 else f"an integer of {len(str(abs(value)))} digits"
    if isinstance(value, float):
        if value != value:
            return "nan"
        return {math.inf: "inf", -math.inf: "-inf"}.get(value, repr(value))
    if isinstance(value, str):
        text = value if len(value) <= 40 else value[:37] + "..."
        return '"' + text.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return f"an array of {len(value)}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, datetime.date | datetime.time):
        return f"a date/time ({value.isoformat()})"
    return type(value).__name__


def show_number(x: float) -> str:
    """A number as messages print it: ``1e-09``, ``0.5``, ``180``."""
    return f"{x:g}"
