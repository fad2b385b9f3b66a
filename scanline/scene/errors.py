"""Turning pydantic's validation errors into one clean line: file, key path, what was expected.

pydantic names a location by its own steps (the tag of the union member it chose, ``[key]``
for a table's key); :func:`input_error` walks that location through :class:`~.spec.SceneSpec`
to give the key path as the user wrote it, ``objects[2].material.kd[1]``, and words the
message in the scene format's terms (an error raised by one of our checks, a
:class:`~.messages.KeyedError`, keeps its own text and key).
"""

from __future__ import annotations

import types
import typing
from pathlib import Path
from typing import Annotated, Any, Union

from pydantic import BaseModel, Discriminator, Tag, ValidationError
from pydantic.fields import FieldInfo

from ..errors import InputError, key_path
from .limits import LIGHT_KINDS
from .messages import KeyedError, show
from .spec import SceneSpec

_UNIONS = (Union, types.UnionType)


def _unwrap(annotation: Any) -> tuple[Any, list]:
    """Strip ``Annotated`` and ``Optional``; return the bare type and the metadata met."""
    metadata: list = []
    while True:
        origin = typing.get_origin(annotation)
        if origin is Annotated:
            annotation, *more = typing.get_args(annotation)
            metadata += more
        elif origin in _UNIONS and type(None) in typing.get_args(annotation):
            rest = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(rest) != 1:
                return annotation, metadata
            annotation = rest[0]
        else:
            return annotation, metadata


def _is_tagged(metadata: list) -> bool:
    return any(isinstance(m, Discriminator) or (isinstance(m, FieldInfo) and m.discriminator) for m in metadata)


def _member_tag(member: Any) -> str | None:
    bare, metadata = _unwrap(member)
    for m in metadata:
        if isinstance(m, Tag):
            return m.tag
    if isinstance(bare, type) and issubclass(bare, BaseModel) and "type" in bare.model_fields:
        return typing.get_args(bare.model_fields["type"].annotation)[0]
    return None


def _field_annotation(model: type[BaseModel], name: str) -> Any:
    info = model.model_fields[name]
    return Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation


def _walk(location: tuple) -> tuple[tuple, Any]:
    """Follow a pydantic error location through the schema.

    Returns the location as the user wrote it (union members' tags dropped) and the type
    found at its end.
    """
    current: Any = SceneSpec
    out: list = []
    parts = list(location)
    while parts:
        bare, metadata = _unwrap(current)
        if typing.get_origin(bare) in _UNIONS and _is_tagged(metadata):
            tag = parts.pop(0)  # pydantic names the chosen member by its tag
            members = {_member_tag(m): m for m in typing.get_args(bare)}
            current = members.get(tag)
            continue
        part = parts.pop(0)
        out.append(part)
        origin = typing.get_origin(bare)
        if isinstance(bare, type) and issubclass(bare, BaseModel):
            current = _field_annotation(bare, part) if part in bare.model_fields else None
        elif origin in (list, tuple):
            args = typing.get_args(bare)
            current = (
                args[0] if origin is list else (args[part] if isinstance(part, int) and part < len(args) else None)
            )
        elif origin is dict:
            current = typing.get_args(bare)[1]
        else:
            current = None
        if current is None:
            out += parts  # off the schema: keep the rest as it is
            return tuple(out), None
    return tuple(out), current


def _quoted_choices(text: str) -> str:
    return text.replace("'", '"')


def _model_keys(annotation: Any) -> str:
    bare, _ = _unwrap(annotation)
    if isinstance(bare, type) and issubclass(bare, BaseModel):
        return ", ".join(bare.model_fields)
    return ""


def _describe(error: dict, location: tuple) -> tuple[tuple, str]:
    """The key path and the 'expected ...' text for one pydantic error."""
    kind = error["type"]
    got = error.get("input")
    ctx = error.get("ctx") or {}
    if isinstance(ctx.get("error"), KeyedError):
        return location + ctx["error"].location, str(ctx["error"])
    if location and location[-1] == "[key]":  # a table key that is not allowed
        return location[:-1], f"unknown key (expected one of {_quoted_choices(ctx.get('expected', ''))})"
    if kind == "extra_forbidden":
        _, parent = _walk(error["loc"][:-1])
        keys = _model_keys(parent)
        return location, "unknown key" + (f" (expected one of: {keys})" if keys else "")
    if kind == "missing":
        return location, "required key is missing"
    if kind == "union_tag_not_found":
        return location + ("type",), (
            "required key is missing (expected one of " + _quoted_choices(_light_tags()) + ")"
        )
    if kind == "union_tag_invalid":
        actual = got.get("type") if isinstance(got, dict) else got
        return location + ("type",), (
            f"expected one of {_quoted_choices(ctx.get('expected_tags', ''))}, got {show(actual)}"
        )
    if kind == "shape":
        return location, f"{error['msg']}, got {show(got)}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return location, f"expected a table, got {show(got)}"
    if kind in ("list_type", "tuple_type"):
        return location, f"expected an array, got {show(got)}"
    if kind == "literal_error":
        return (
            location,
            f"expected one of {_quoted_choices(ctx.get('expected', ''))}, got {show(got)}",
        )
    if kind == "value_error":
        return location, str(ctx.get("error", error["msg"]))
    message = error["msg"].replace("Input should be", "expected").replace("Value error, ", "")
    return location, f"{message}, got {show(got)}"


def _light_tags() -> str:
    return ", ".join(f"'{t}'" for t in LIGHT_KINDS)


def input_error(exc: ValidationError, source: Path | str) -> InputError:
    """The first of pydantic's errors as one :class:`~scanline.errors.InputError`: file, key path, expected."""
    error = exc.errors(include_url=False)[0]  # the first, in the order of the schema's fields
    location, _ = _walk(tuple(error["loc"]))
    location, expected = _describe(error, location)
    return InputError(source, key_path(location), expected)
