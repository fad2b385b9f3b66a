"""The validated field types of the scene schema: each scalar through one checker of this module.

No silent coercion: ``"512"`` is not a number, ``512.0`` is not an integer, ``true`` is not 1;
every alternative (a number *or* an RGB array, a name *or* a table) is a tagged union picked
by the shape of the input (:func:`Either`), so only the chosen member is validated and its
errors keep their exact key paths. Each checker raises one :class:`~.messages.KeyedError`
whose text is the message the user reads.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Discriminator, Field, Tag

from .limits import MAX_ABS, MAX_STRING
from .messages import KeyedError, show, show_number

# --- scalar checkers: each one returns the clean value or raises one clear message --------------


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _real_checker(lo: float, hi: float, *, lo_open: bool, hi_open: bool) -> Callable:
    left, right = "(" if lo_open else "[", ")" if hi_open else "]"
    wanted = f"a number in {left}{show_number(lo)}, {show_number(hi)}{right}"

    def check(value: Any) -> float:
        if not _is_number(value):
            raise KeyedError((), f"expected {wanted}, got {show(value)}")
        try:
            x = float(value)
        except OverflowError:
            raise KeyedError((), f"expected {wanted}, got {show(value)}") from None
        if not math.isfinite(x):
            raise KeyedError((), f"expected a finite number ({wanted}), got {show(x)}")
        if x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
            raise KeyedError((), f"expected {wanted}, got {show(value)}")
        return x

    return check


def Real(lo: float = -MAX_ABS, hi: float = MAX_ABS, *, lo_open: bool = False, hi_open: bool = False) -> Any:
    """A finite float in a range; ints are accepted, bools and strings are not."""
    bounds = {("gt" if lo_open else "ge"): lo, ("lt" if hi_open else "le"): hi}
    check = _real_checker(lo, hi, lo_open=lo_open, hi_open=hi_open)
    return Annotated[float, Field(allow_inf_nan=False, **bounds), BeforeValidator(check)]


def Int(lo: int, hi: int, what: str = "") -> Any:
    """An integer in ``[lo, hi]``; floats (even ``3.0``) and bools are not integers."""
    wanted = what or f"an integer in [{lo}, {hi}]"

    def check(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise KeyedError((), f"expected {wanted}, got {show(value)}")
        return value

    return Annotated[int, Field(ge=lo, le=hi), BeforeValidator(check)]


def _string(value: Any) -> str:
    if not isinstance(value, str):
        raise KeyedError((), f"expected a string, got {show(value)}")
    if len(value) > MAX_STRING:
        raise KeyedError((), f"expected a string of at most {MAX_STRING} characters")
    return value


Text = Annotated[str, Field(max_length=MAX_STRING), BeforeValidator(_string)]


def _path_string(value: Any) -> str:
    value = _string(value)
    if not value or "\0" in value:
        raise KeyedError((), f"expected a file path, got {show(value)}")
    return value


PathText = Annotated[str, Field(min_length=1, max_length=MAX_STRING), BeforeValidator(_path_string)]


def _array_of(count: int, what: str) -> Callable:
    def check(value: Any) -> Any:
        if not isinstance(value, list | tuple):
            raise KeyedError((), f"expected an array of {count} {what}, got {show(value)}")
        if len(value) != count:
            raise KeyedError((), f"expected an array of {count} {what}, got an array of {len(value)}")
        return value

    return check


def Vec(item: Any, count: int = 3, what: str = "numbers") -> Any:
    """A fixed-length array; its items are checked one by one (errors name ``key[i]``)."""
    return Annotated[tuple[(item,) * count], BeforeValidator(_array_of(count, what))]


def _shape_of(value: Any) -> str | None:
    if _is_number(value):
        return "number"
    if isinstance(value, list | tuple):
        return "array"
    if isinstance(value, dict):
        return "table"
    if isinstance(value, str):
        return "string"
    return None


def Either(first: Any, first_tag: str, second: Any, second_tag: str, expected: str) -> Any:
    """A union chosen by the shape of the input (number, array, table or string).

    Only the chosen member is validated, so its errors keep their exact key paths; an input
    of neither shape gets ``expected``.
    """

    def pick(value: Any) -> str | None:
        shape = _shape_of(value)
        return shape if shape in (first_tag, second_tag) else None

    return Annotated[
        Annotated[first, Tag(first_tag)] | Annotated[second, Tag(second_tag)],
        Discriminator(pick, custom_error_type="shape", custom_error_message=expected),
    ]


Coordinate = Real()
Vec3 = Vec(Coordinate)
NonNegative = Real(0.0, MAX_ABS)
Unit = Real(0.0, 1.0)
Rgb = Either(
    NonNegative, "number", Vec(NonNegative, 3, "numbers [r, g, b]"), "array",
    "expected a number or an array [r, g, b] of 3 numbers",
)  # fmt: skip
Transmittance = Either(
    Unit, "number", Vec(Unit, 3, "numbers [r, g, b]"), "array",
    "expected a number in [0, 1] or an array [r, g, b] of 3 such numbers",
)  # fmt: skip
Angle = Real(-1e6, 1e6)


def _nonzero_scale(value: Any) -> Any:
    if _is_number(value) and not isinstance(value, bool) and value == 0:
        raise KeyedError((), "expected a non-zero scale factor, got 0")
    return value


ScaleFactor = Annotated[Real(), BeforeValidator(_nonzero_scale)]
Scale = Either(
    ScaleFactor, "number", Vec(ScaleFactor, 3, "numbers [sx, sy, sz]"), "array",
    "expected a number or an array [sx, sy, sz] of 3 numbers",
)  # fmt: skip
Rotate = Either(
    Vec(Angle, 3, "angles [x, y, z] in degrees"), "array",
    dict[Literal["x", "y", "z"], Angle], "table",
    "expected an array [x, y, z] of angles in degrees or a table such as {y = 30, x = 10}",
)  # fmt: skip
