"""The one error type that user input can raise.

Every mistake in a scene file, a mesh file or a command-line option becomes an
:class:`InputError` that names the file, the key path inside it and what was expected.
The command-line front end prints ``str(error)`` on one line and exits with status 2.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")  # a TOML bare key: written without quotes


def one_line(text: str) -> str:
    """``text`` with every character that is not printable escaped (``\\n``, ``\\x85``...)."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


class InputError(ValueError):
    """Bad user input: a file, the key path inside it, and what was expected.

    Parameters
    ----------
    file : str or Path
        The file the mistake is in (or ``"<command line>"``).
    key : str
        Key path inside the file, for example ``objects[2].material.kd[1]``; empty when the
        whole file is at fault.
    expected : str
        What was expected, and what was found where that helps.
    """

    def __init__(self, file: str | Path, key: str, expected: str) -> None:
        self.file = str(file)
        self.key = key
        self.expected = one_line(" ".join(str(expected).split()))  # one line, always
        super().__init__(str(self))

    def __str__(self) -> str:
        file = one_line(self.file)  # a file name may hold a line break
        where = f"{file}: {one_line(self.key)}" if self.key else file
        return f"{where}: {self.expected}"


def os_reason(error: OSError) -> str:
    """The operating system's reason for ``error`` (its strerror, else its errno's), or ``""``."""
    return error.strerror or (os.strerror(error.errno) if error.errno else "")


def key_path(location: tuple[str | int, ...]) -> str:
    """Format a location tuple as ``objects[2].material.kd[1]``.

    Keys that TOML would need quotes for are quoted as TOML writes them:
    ``materials."car paint".kd``.
    """
    out = ""
    for part in location:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            text = str(part)
            if not _BARE_KEY.fullmatch(text):
                text = '"' + one_line(text.replace("\\", "\\\\").replace('"', '\\"')) + '"'
            out += ("." if out else "") + text
    return out
