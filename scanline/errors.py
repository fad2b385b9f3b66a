"""The one error type that user input can raise.

Every mistake in a scene file, a mesh file or a command-line option becomes an
:class:`InputError` that names the file, the key path inside it and what was expected.
The command-line front end prints ``str(error)`` on one line and exits with status 2.
"""

from __future__ import annotations

from pathlib import Path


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
        self.expected = " ".join(str(expected).split())  # one line, always
        super().__init__(str(self))

    def __str__(self) -> str:
        where = f"{self.file}: {self.key}" if self.key else self.file
        return f"{where}: {self.expected}"


def key_path(location: tuple[str | int, ...]) -> str:
    """Format a location tuple as ``objects[2].material.kd[1]``."""
    out = ""
    for part in location:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out
