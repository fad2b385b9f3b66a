"""The bounds every mesh file is held to: its size, its coordinates and the scene's budget.

Nothing a file claims is trusted: its size is read up to a limit (:func:`read_bounded`), its
counts are checked against a :class:`MeshBudget` before arrays are allocated, and its
coordinates must be finite and within :data:`MAX_COORDINATE` (:func:`first_bad_point`).
"""

from __future__ import annotations

import errno
import os
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

MAX_MESH_BYTES = 2**30  # binary PLY files above 1 GiB are refused before reading
MAX_TEXT_MESH_BYTES = 2**26  # OBJ and ASCII PLY files above 64 MiB are refused
MAX_COORDINATE = 1e9  # every vertex coordinate lies in [-1e9, 1e9]


@dataclass
class MeshBudget:
    """What a scene may still allocate: vertices, faces and face corners (vertex references).

    :meth:`take` subtracts a mesh's counts, or returns why it does not fit.
    """

    faces: int
    vertices: int
    corners: int

    def take(self, vertices: int, faces: int, corners: int) -> str | None:
        for what, wanted, left in (
            ("vertices", vertices, self.vertices),
            ("faces", faces, self.faces),
            ("face corners", corners, self.corners),
        ):
            if wanted > left:
                return f"expected at most {left} {what} (left of the scene limit), got {wanted}"
        self.vertices -= vertices
        self.faces -= faces
        self.corners -= corners
        return None

    def check(self, path: Path, key: str, *, vertices: int = 0, faces: int = 0, corners: int = 0) -> None:
        """Raise :class:`InputError` unless the counts fit (without taking them)."""
        for what, wanted, left in (
            ("vertices", vertices, self.vertices),
            ("faces", faces, self.faces),
            ("face corners", corners, self.corners),
        ):
            if wanted > left:
                raise InputError(path, key, f"expected at most {left} {what} (the scene limit), got {wanted}")


def unlimited() -> MeshBudget:
    return MeshBudget(faces=2**62, vertices=2**62, corners=2**62)


_FILE_KINDS = (
    (stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
)  # fmt: skip


def _not_regular(mode: int) -> str:
    kind = next((name for test, name in _FILE_KINDS if test(mode)), "not a file")
    return f"is not a regular file ({kind})"


def regular_file_problem(path: Path) -> str | None:
    """Why ``path`` is not a file to read, or None: ``"not found"``, ``"is not a regular file (a FIFO)"``.

    Links are followed (a link to a device is a device). Only :func:`os.stat` is called: opening
    a FIFO to look at it would block until a writer comes. A path that cannot even be looked at
    (a folder without search permission) gives None, and opening it then says why.
    """
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError, ValueError):  # ValueError: a NUL in the name
        return "not found"
    except OSError as error:
        return "not found" if error.errno == errno.ENAMETOOLONG else None
    return None if stat.S_ISREG(mode) else _not_regular(mode)


class NotRegularFileError(OSError):
    """Raised by :func:`read_bounded` for a path that is not a regular file once opened."""


def read_bounded(path: Path, limit: int) -> bytes | None:
    """The bytes of a regular file, or None if it holds more than ``limit``; never reads past it.

    The size the file system reports is checked first (a sparse 4 GiB file is refused
    without reading it), but not trusted: ``/proc`` files report 0 and a file may grow while
    it is read, so the data is read in chunks up to the limit. The file is opened without
    blocking and refused (:class:`NotRegularFileError`) unless it is a regular file, so a
    FIFO or a device swapped in after a check cannot hang or flood the reader.
    """
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)  # a FIFO opens at once
    with os.fdopen(fd, "rb") as stream:
        status = os.fstat(fd)
        if not stat.S_ISREG(status.st_mode):
            raise NotRegularFileError(errno.EINVAL, _not_regular(status.st_mode), str(path))
        size = status.st_size
        if size > limit:
            return None
        chunks = [stream.read(size + 1)]  # one read for an honest file
        total = len(chunks[0])
        while total <= limit and len(chunks[-1]):
            chunks.append(stream.read(min(2**20, limit + 1 - total)))
            total += len(chunks[-1])
    return None if total > limit else b"".join(chunks)


def first_bad_point(points: np.ndarray) -> tuple[int, str] | None:
    """The first vertex with a non-finite coordinate, else the first one out of range; None if all are fine.

    Parameters
    ----------
    points : (P, 3) float64

    Returns
    -------
    (int, str) or None
        The vertex index and what was expected of it.
    """
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if len(bad):
        return int(bad[0]), f"expected finite coordinates, got {points[bad[0]].tolist()}"
    bad = np.flatnonzero((np.abs(points) > MAX_COORDINATE).any(axis=1))
    if len(bad):
        return int(bad[0]), f"expected coordinates in [-1e9, 1e9], got {points[bad[0]].tolist()}"
    return None
