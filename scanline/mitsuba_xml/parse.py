"""Mitsuba 3 XML as a tree of plugin nodes: elements, includes, defaults, ``$name``, refs, transforms.

:func:`parse_file` reads a scene file the way Mitsuba's own parser (``src/core/parser.cpp``)
does and returns its root :class:`Node`; it knows nothing of what the plugins mean (that is
:mod:`.mapping`). What it follows from Mitsuba:

- Object elements (``scene``, ``sensor``, ``film``, ``rfilter``, ``sampler``, ``integrator``,
  ``shape``, ``bsdf``, ``emitter``, ``texture``, ``medium``, ``phase``, ``volume``) need a
  ``type`` (the root ``<scene>`` a ``version``); properties are ``float``, ``integer``,
  ``boolean``, ``string``, ``rgb`` (one or three numbers), ``spectrum``, ``point`` and
  ``vector`` (``x``/``y``/``z`` or ``value``), and ``transform``; a ``<spectrum type=...>`` is
  a spectrum plugin, an object of the texture kind, as Mitsuba takes it.
- ``<transform>`` children apply in the order written: each is multiplied on the left of what
  came before (``translate``, ``rotate`` axis and angle in degrees, ``scale``, ``matrix`` of 16
  or 9 numbers in row order, ``lookat`` origin/target/up).
- Elements nest at most 64 deep in a file (:data:`MAX_NESTING`).
- ``<default name value>`` sets ``$name`` unless the caller gave it; every attribute value has
  its ``$name`` replaced, longest names first; ``\\$`` is a literal dollar; an undefined ``$name``
  is an error.
- ``<include filename>`` merges the children of another scene file (resolved against the
  including file's folder, then the ``<path>`` folders), to a depth of 15 (Mitsuba's
  ``max_include_depth``); a file that includes itself, directly or not, is an error naming the
  cycle.
- ``id`` makes an object referable by ``<ref id>`` anywhere (before or after its
  declaration); ``<alias id as>`` gives it a second name; ids are unique.
- Scenes of version 0.x / 1.x have their camelCase names turned to snake_case, as Mitsuba's
  upgrade does.

Every mistake is an :class:`~scanline.errors.InputError` naming the file, the element with its
line (``line 12 <float name="fov">``) and what was expected. Document type declarations
(and with them entity expansion) are refused: a scene needs none.
"""

from __future__ import annotations

import math
import re
import xml.parsers.expat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..mesh_io import read_bounded, regular_file_problem
from ..scene.limits import MAX_ABS, MAX_SCENE_BYTES

MAX_INCLUDE_DEPTH = 15  # Mitsuba's ParserConfig::max_include_depth
MAX_ELEMENTS = 200_000  # elements in a scene file and every file it includes, each time included, together
MAX_NESTING = 64  # elements inside one another in one file (a scene needs a handful)

OBJECT_TAGS = frozenset(
    ("scene", "sensor", "film", "rfilter", "sampler", "integrator", "shape", "bsdf", "emitter",
     "texture", "medium", "phase", "volume")
)  # fmt: skip
VALUE_TAGS = frozenset(("float", "integer", "boolean", "string", "rgb", "spectrum", "point", "vector"))
TRANSFORM_STEPS = frozenset(("translate", "rotate", "scale", "matrix", "lookat"))

_NUMBER = re.compile(r"[+-]?(\d+\.?\d*([eE][+-]?\d+)?|\.\d+([eE][+-]?\d+)?|inf|nan)", re.IGNORECASE)
_SPLIT = re.compile(r"[\s,]+")
_CAMEL = re.compile(r"(?<=[a-z0-9])([A-Z])")


@dataclass
class Value:
    """One property: its tag (``float``, ``rgb``, ``transform``...), its parsed value and where it was."""

    tag: str
    value: object
    file: Path
    line: int


@dataclass
class Node:
    """One plugin object of the scene.

    Attributes
    ----------
    tag : str
        The element: ``shape``, ``bsdf``, ``emitter``...
    type : str
        The plugin name (``type`` attribute); ``"scene"`` for the root.
    id, name : str or None
        The ``id`` and ``name`` attributes.
    values : dict of str to Value
        The properties by name.
    children : list of Node
        Nested objects and resolved references, in document order.
    file : Path
    line : int
    """

    tag: str
    type: str
    id: str | None
    name: str | None
    file: Path
    line: int
    values: dict[str, Value] = field(default_factory=dict)
    children: list[Node] = field(default_factory=list)

    @property
    def where(self) -> str:
        """``line 12 <shape type="ply" id="bunny">``: the element, for messages."""
        attrs = f' type="{self.type}"' if self.tag != "scene" else ""
        if self.id:
            attrs += f' id="{self.id}"'
        return f"line {self.line} <{self.tag}{attrs}>"

    def error(self, expected: str) -> InputError:
        return InputError(self.file, self.where, expected)


# --- the XML itself: elements with their line numbers ------------------------------------------


@dataclass
class _Element:
    tag: str
    attrs: dict[str, str]
    line: int
    children: list[_Element] = field(default_factory=list)


def _read_xml(path: Path, count: list[int]) -> _Element:
    """Parse one XML file into elements (expat, line numbers kept, no DTD)."""
    problem = regular_file_problem(path)
    if problem:
        raise InputError(path, "", f"scene file {problem}")
    try:
        raw = read_bounded(path, MAX_SCENE_BYTES * 16)
    except OSError as error:
        raise InputError(path, "", f"cannot read scene file ({error.strerror or error})") from None
    if raw is None:
        raise InputError(path, "", f"expected an XML scene file of at most {MAX_SCENE_BYTES * 16} bytes")
    parser = xml.parsers.expat.ParserCreate()
    stack: list[_Element] = []
    root: list[_Element] = []

    def start(tag, attrs):
        count[0] += 1
        if count[0] > MAX_ELEMENTS:
            raise InputError(
                path, f"line {parser.CurrentLineNumber}", f"expected at most {MAX_ELEMENTS} elements with the includes"
            )
        if len(stack) >= MAX_NESTING:
            raise InputError(
                path, f"line {parser.CurrentLineNumber}", f"expected elements nested at most {MAX_NESTING} deep"
            )
        element = _Element(tag, dict(attrs), parser.CurrentLineNumber)
        (stack[-1].children if stack else root).append(element)
        stack.append(element)

    def end(tag):
        stack.pop()

    def doctype(*_):
        raise InputError(path, f"line {parser.CurrentLineNumber}", "expected no <!DOCTYPE> (a scene needs none)")

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.StartDoctypeDeclHandler = doctype
    parser.EntityDeclHandler = doctype
    try:
        parser.Parse(raw, True)
    except xml.parsers.expat.ExpatError as error:
        raise InputError(
            path, f"line {error.lineno}", f"expected well-formed XML ({xml.parsers.expat.errors.messages[error.code]})"
        ) from None
    except RecursionError:
        raise InputError(path, "", "expected XML nested less deeply") from None
    if not root:
        raise InputError(path, "", "expected an XML document with a root element")
    return root[0]


# --- values --------------------------------------------------------------------------------------


def parse_number(text: str, file: Path, where: str, attribute: str) -> float:
    """A finite number within ``MAX_ABS`` from attribute text, else an :class:`InputError`."""
    text = text.strip()
    if not _NUMBER.fullmatch(text):
        raise InputError(file, where, f"expected a number for {attribute}, got {text[:40]!r}")
    value = float(text)
    if not math.isfinite(value) or abs(value) > MAX_ABS:
        raise InputError(
            file, where, f"expected a finite number of magnitude at most {MAX_ABS:g} for {attribute}, got {text[:40]!r}"
        )
    return value


def _numbers(text: str, file: Path, where: str, attribute: str, counts: tuple[int, ...]) -> list[float]:
    parts = [p for p in _SPLIT.split(text.strip()) if p]
    if len(parts) not in counts:
        want = " or ".join(str(c) for c in counts)
        raise InputError(file, where, f"expected {want} numbers in {attribute}, got {len(parts)} ({text!r})")
    return [parse_number(p, file, where, attribute) for p in parts]


def _xyz(el: _Element, file: Path, where: str, default: float | None) -> np.ndarray:
    """``x``/``y``/``z`` attributes, or ``value`` of one or three numbers."""
    if "value" in el.attrs:
        if any(k in el.attrs for k in "xyz"):
            raise InputError(file, where, "expected either value or x, y, z, not both")
        v = _numbers(el.attrs["value"], file, where, "value", (1, 3))
        return np.array(v * 3 if len(v) == 1 else v, dtype=np.float64)
    out = []
    for k in "xyz":
        if k in el.attrs:
            out.append(parse_number(el.attrs[k], file, where, k))
        elif default is None:
            raise InputError(file, where, f"expected the attribute {k} (or value)")
        else:
            out.append(default)
    return np.array(out, dtype=np.float64)


def _rotation(axis: np.ndarray, angle_deg: float) -> np.ndarray:
    """Rotation by ``angle_deg`` about ``axis`` (right-handed), 4 x 4: Mitsuba's ``rotate``."""
    a = axis / np.linalg.norm(axis)
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    x, y, z = a
    m = np.eye(4)
    m[:3, :3] = [
        [c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
        [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
        [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)],
    ]
    return m


def look_at(origin: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray | None:
    """Mitsuba's ``look_at``: columns left, up, forward, origin; None when degenerate."""
    d = target - origin
    if np.linalg.norm(d) == 0.0:
        return None
    d = d / np.linalg.norm(d)
    left = np.cross(up, d)
    if np.linalg.norm(left) < 1e-12:
        return None
    left /= np.linalg.norm(left)
    new_up = np.cross(d, left)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, new_up, d, origin
    return m


def _transform(el: _Element, file: Path, substitute) -> np.ndarray:
    """A ``<transform>`` element: its steps multiplied on the left, in the order written."""
    m = np.eye(4)
    for step in el.children:
        for k, v in step.attrs.items():
            step.attrs[k] = substitute(v, step, file)
        where = f"line {step.line} <{step.tag}>"
        if step.tag not in TRANSFORM_STEPS:
            raise InputError(file, where, "expected translate, rotate, scale, matrix or lookat inside <transform>")
        if step.tag == "translate":
            t = np.eye(4)
            t[:3, 3] = _xyz(step, file, where, 0.0)
            m = t @ m
        elif step.tag == "scale":
            m = np.diag([*_xyz(step, file, where, 1.0), 1.0]) @ m
        elif step.tag == "rotate":
            if "angle" not in step.attrs:
                raise InputError(file, where, "expected the attribute angle (degrees)")
            axis = _xyz(step, file, where, 0.0)
            if not np.any(axis):
                raise InputError(file, where, "expected a non-zero rotation axis")
            m = _rotation(axis, parse_number(step.attrs["angle"], file, where, "angle")) @ m
        elif step.tag == "matrix":
            if "value" not in step.attrs:
                raise InputError(file, where, "expected the attribute value (16 or 9 numbers, row after row)")
            v = _numbers(step.attrs["value"], file, where, "value", (16, 9))
            n = 4 if len(v) == 16 else 3
            mat = np.eye(4)
            mat[:n, :n] = np.array(v).reshape(n, n)
            m = mat @ m
        else:
            for k in ("origin", "target"):
                if k not in step.attrs:
                    raise InputError(file, where, f"expected the attribute {k}")
            origin = np.array(_numbers(step.attrs["origin"], file, where, "origin", (3,)))
            target = np.array(_numbers(step.attrs["target"], file, where, "target", (3,)))
            up = np.array(_numbers(step.attrs["up"], file, where, "up", (3,))) if step.attrs.get("up") else np.zeros(3)
            if not np.any(up):  # Mitsuba picks a perpendicular when up is missing
                d = target - origin
                up = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 * np.linalg.norm(d) else [0.0, 1.0, 0.0])
            la = look_at(origin, target, up)
            if la is None:
                raise InputError(
                    file, where, "expected a lookat with target away from origin and up not along the view"
                )
            m = la @ m
        if step.children:
            raise InputError(file, where, f"expected no elements inside <{step.tag}>")
    if not np.all(np.isfinite(m)):
        raise InputError(file, f"line {el.line} <transform>", "expected a finite transform")
    return m


def _spectrum(el: _Element, file: Path, where: str) -> tuple[np.ndarray, bool]:
    """A ``<spectrum value>`` as RGB and whether exactly so.

    One number is that grey (exact); ``wavelength:value`` pairs give the grey of their mean.
    """
    if "filename" in el.attrs:
        raise InputError(file, where, "expected a spectrum value (spectrum files are not read)")
    text = el.attrs.get("value")
    if text is None:
        raise InputError(file, where, "expected the attribute value")
    if ":" not in text:
        v = _numbers(text, file, where, "value", (1,))
        return np.full(3, v[0]), True
    values = []
    for pair in [p for p in re.split(r"\s*,\s*", text.strip()) if p]:
        parts = pair.split(":")
        if len(parts) != 2:
            raise InputError(file, where, f"expected wavelength:value pairs in value, got {pair!r}")
        parse_number(parts[0], file, where, "value (wavelength)")
        values.append(parse_number(parts[1], file, where, "value"))
    return np.full(3, float(np.mean(values))), False


# --- the tree -----------------------------------------------------------------------------------


class _Parser:
    def __init__(self, parameters: dict[str, str]) -> None:
        self.parameters = dict(parameters)  # the caller's, then <default>s
        self.ids: dict[str, Node] = {}
        self.resolved: set[int] = set()
        self.elements = [0]  # elements read so far, all files together (MAX_ELEMENTS)
        self.search: list[Path] = []
        self.spectra_approximated: list[str] = []

    def substitute(self, text: str, el: _Element, file: Path) -> str:
        if "$" not in text:
            return text
        for key in sorted(self.parameters, key=len, reverse=True):
            text = re.sub(r"(?<!\\)\$" + re.escape(key), lambda _m, k=key: self.parameters[k], text)
        left = re.search(r"(?<!\\)\$([A-Za-z0-9_]*)", text)
        if left:
            raise InputError(
                file,
                f"line {el.line} <{el.tag}>",
                f"expected a value for ${left.group(1)} (a <default> or a parameter)",
            )
        return text.replace("\\$", "$")

    def file(self, path: Path) -> _Element:
        root = _read_xml(path, self.elements)
        if root.tag != "scene":
            raise InputError(path, f"line {root.line} <{root.tag}>", "expected <scene> as the root element")
        if "version" not in root.attrs:
            raise InputError(
                path, f"line {root.line} <scene>", 'expected the attribute version (for example version="3.0.0")'
            )
        version = root.attrs["version"].strip()
        if not re.fullmatch(r"\d{1,4}(\.\d{1,4}){0,2}", version):
            raise InputError(
                path, f"line {root.line} <scene>", f"expected a version such as 3.0.0, got {version[:40]!r}"
            )
        if int(version.split(".")[0]) < 2:
            _upgrade_names(root)
        return root

    def scene(self, path: Path) -> Node:
        path = Path(path)
        root_el = self.file(path)
        root = Node("scene", "scene", root_el.attrs.get("id"), None, path, root_el.line)
        self._children(root, root_el, path, (path.resolve(),))
        self._resolve(root, set())
        return root

    def _children(self, node: Node, el: _Element, file: Path, stack: tuple[Path, ...]) -> None:
        for child in el.children:
            self._element(node, child, file, stack)

    def _element(self, parent: Node, el: _Element, file: Path, stack: tuple[Path, ...]) -> None:
        tag = el.tag
        if tag == "transform":
            name = self.substitute(el.attrs.get("name", ""), el, file)
            if not name:
                raise InputError(file, f"line {el.line} <transform>", "expected the attribute name")
            parent.values[name] = Value("transform", _transform(el, file, self.substitute), file, el.line)
            return
        for k, v in el.attrs.items():
            el.attrs[k] = self.substitute(v, el, file)
        name = el.attrs.get("name")
        where = f"line {el.line} <{tag}" + (f' name="{name}"' if name else "") + ">"
        if tag == "spectrum" and "type" in el.attrs:  # a spectrum plugin: Mitsuba takes it as a texture
            tag = "texture"
        if tag in OBJECT_TAGS:
            if tag == "scene":
                raise InputError(file, where, "expected <scene> only as the root element")
            if "type" not in el.attrs:
                raise InputError(file, where, "expected the attribute type (the plugin's name)")
            node = Node(tag, el.attrs["type"], el.attrs.get("id"), name, file, el.line)
            if node.id is not None:
                self._declare(node.id, node, file, where)
            parent.children.append(node)
            self._children(node, el, file, stack)
            return
        if el.children:
            raise InputError(file, where, f"expected no elements inside <{tag}>")
        if tag in VALUE_TAGS:
            if not name:
                raise InputError(file, where, "expected the attribute name")
            parent.values[name] = Value(tag, self._value(el, file, where), file, el.line)
        elif tag == "ref":
            if "id" not in el.attrs:
                raise InputError(file, where, "expected the attribute id")
            parent.children.append(Node("ref", "", el.attrs["id"], name, file, el.line))
        elif tag == "default":
            if not el.attrs.get("name") or "value" not in el.attrs:
                raise InputError(file, where, "expected the attributes name and value")
            self.parameters.setdefault(el.attrs["name"], el.attrs["value"])
        elif tag == "include":
            self._include(parent, el, file, where, stack)
        elif tag == "alias":
            src, dst = el.attrs.get("id"), el.attrs.get("as")
            if not src or not dst:
                raise InputError(file, where, "expected the attributes id and as")
            if src not in self.ids:
                raise InputError(file, where, f"expected the id of an object declared before, got {src!r}")
            self._declare(dst, self.ids[src], file, where)
        elif tag == "path":
            folder = Path(el.attrs.get("value", ""))
            folder = folder if folder.is_absolute() else file.parent / folder
            if not folder.is_dir():
                raise InputError(file, where, f"expected an existing folder in value, got {el.attrs.get('value')!r}")
            self.search.insert(0, folder)
        elif tag in TRANSFORM_STEPS:
            raise InputError(file, where, f"expected <{tag}> only inside a <transform>")
        else:
            raise InputError(file, where, f"expected a Mitsuba scene element, got <{tag}>")

    def _declare(self, id_: str, node: Node, file: Path, where: str) -> None:
        if id_ in self.ids:
            first = self.ids[id_]
            raise InputError(file, where, f"expected a new id, {id_!r} was declared at {first.file}:{first.line}")
        self.ids[id_] = node

    def _value(self, el: _Element, file: Path, where: str):
        a = el.attrs
        tag = el.tag
        if tag in ("point", "vector"):
            return _xyz(el, file, where, None)
        if tag == "spectrum":
            rgb, exact = _spectrum(el, file, where)
            if not exact:
                self.spectra_approximated.append(f"{file.name}: {where}")
            return rgb
        if "value" not in a:
            raise InputError(file, where, "expected the attribute value")
        text = a["value"]
        if tag == "float":
            return parse_number(text, file, where, "value")
        if tag == "integer":
            if not re.fullmatch(r"\s*[+-]?\d{1,18}\s*", text):  # 64-bit, as Mitsuba's
                raise InputError(
                    file, where, f"expected an integer (of at most 18 digits) for value, got {text[:40]!r}"
                )
            return int(text)
        if tag == "boolean":
            if text.strip().lower() not in ("true", "false"):
                raise InputError(file, where, f'expected "true" or "false" for value, got {text[:40]!r}')
            return text.strip().lower() == "true"
        if tag == "rgb":
            v = _numbers(text, file, where, "value", (1, 3))
            return np.array(v * 3 if len(v) == 1 else v, dtype=np.float64)
        return text  # string

    def _include(self, parent: Node, el: _Element, file: Path, where: str, stack: tuple[Path, ...]) -> None:
        if not el.attrs.get("filename"):
            raise InputError(file, where, "expected the attribute filename")
        target = resolve_path(el.attrs["filename"], file, self.search)
        if target is None:
            raise InputError(file, where, f"expected an existing file in filename, got {el.attrs['filename']!r}")
        real = target.resolve()
        if real in stack:
            cycle = " -> ".join(p.name for p in (*stack, real))
            raise InputError(file, where, f"expected includes without a cycle, got {cycle}")
        if len(stack) >= MAX_INCLUDE_DEPTH:
            raise InputError(file, where, f"expected includes nested at most {MAX_INCLUDE_DEPTH} deep")
        root = self.file(target)
        self._children(parent, root, target, (*stack, real))

    def _resolve(self, node: Node, active: set[int]) -> None:
        """Replace ``ref`` placeholders by the nodes they name (a cycle of refs is an error).

        Each node is resolved once however often it is referenced (``resolved``), so that refs
        sharing objects cannot multiply the work.
        """
        if id(node) in active:
            raise node.error("expected objects that do not contain themselves through <ref>")
        if id(node) in self.resolved:
            return
        active = active | {id(node)}
        for i, child in enumerate(node.children):
            if child.tag == "ref":
                target = self.ids.get(child.id)
                if target is None:
                    ids = sorted(self.ids)
                    known = (
                        ", ".join(ids[:10]) + (f" and {len(ids) - 10} more" if len(ids) > 10 else "") or "none declared"
                    )
                    raise InputError(
                        child.file,
                        f'line {child.line} <ref id="{child.id}">',
                        f"expected the id of a declared object ({known})",
                    )
                node.children[i] = _Named(target, child.name)
                self._resolve(target, active)
            else:
                self._resolve(child, active)
        self.resolved.add(id(node))


def _Named(target: Node, name: str | None) -> Node:
    """A referenced node as its parent sees it: the same object, under the ``ref``'s name."""
    if name is None or name == target.name:
        return target
    return Node(target.tag, target.type, target.id, name, target.file, target.line, target.values, target.children)


def _upgrade_names(el: _Element) -> None:
    """Mitsuba 0.x / 1.x names: camelCase to snake_case (Mitsuba's own upgrade)."""
    if "name" in el.attrs:
        el.attrs["name"] = _CAMEL.sub(lambda m: "_" + m.group(1).lower(), el.attrs["name"])
    for child in el.children:
        _upgrade_names(child)


def resolve_path(name: str, file: Path, search: list[Path]) -> Path | None:
    """A file named in ``file``: absolute, else against ``file``'s folder, then the ``<path>`` folders."""
    p = Path(name)
    if p.is_absolute():
        return p if p.is_file() else None
    for folder in (file.parent, *search):
        if (folder / p).is_file():
            return folder / p
    return None


def parse_file(path: str | Path, *, parameters: dict[str, str] | None = None) -> tuple[Node, _Parser]:
    """Read a Mitsuba 3 XML scene file into its root :class:`Node`.

    Parameters
    ----------
    path : str or Path
    parameters : dict of str to str, optional
        ``$name`` values, as ``mitsuba -D name=value`` gives them; they win over ``<default>``.

    Returns
    -------
    (Node, parser)
        The root, and the parser (its ``search`` folders and the spectra it approximated).
    """
    parser = _Parser(parameters or {})
    return parser.scene(Path(path)), parser
