"""Writing files atomically: a file appears at its path complete or not at all.

Every writer of the project (images, the crosscheck report, the reference cache) writes to a
temporary file in the destination folder and renames it into place (``os.replace``, atomic on
one file system). The temporary file is named ``.NAME.PID.RANDOM.SUFFIX``: hidden, beside the
target, with the writer's process id so that :func:`remove_orphans` can tell the debris of a
killed writer (SIGKILL leaves no chance to clean up) from a write in progress, and with the
target's suffix so that libraries choosing a format by file name (OpenImageIO) pick the right
one. The file gets the usual ``0o666 & ~umask`` mode, not ``mkstemp``'s private 0600.
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "remove_orphans", "write_atomic"]


def write_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring); return the path."""
    with atomic_path(path) as temp:
        temp.write_bytes(data)
    return Path(path)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``, renamed onto it when the block ends without error.

    The caller writes the temporary file by name (as a library that opens files itself
    needs). On any exception, ``KeyboardInterrupt`` included, the temporary file is removed
    and ``path`` is left as it was. Debris of earlier killed writers of ``path`` is removed
    first (:func:`remove_orphans`).

    Yields
    ------
    Path
        ``.NAME.PID.RANDOM.SUFFIX`` in the folder of ``path``; it exists, empty.
    """
    path = Path(path)
    folder = path.parent
    remove_orphans(path)
    temp = None
    # Ctrl-C is held while the file is made and named: an interrupt between mkstemp and the
    # name being known would leave the file behind (a test that signals as soon as the file
    # appears caught it). It lands as soon as the mask is lifted, inside the try.
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=path.suffix, dir=folder)
        temp = Path(name)
        os.close(fd)
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
        yield temp
        os.chmod(temp, 0o666 & ~_umask())  # mkstemp makes 0600 files; give the usual mode
        os.replace(temp, path)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
        if temp is not None:
            temp.unlink(missing_ok=True)  # only still there when something failed


def remove_orphans(path: str | Path) -> None:
    """Remove temporary files that a killed writer of ``path`` left behind.

    A temporary file is named ``.NAME.PID.RANDOM.SUFFIX``; one whose process no longer runs
    can only be debris of an interrupted write.
    """
    path = Path(path)
    for candidate in path.parent.glob(f".{path.name}.*{path.suffix}"):
        parts = candidate.name[len(path.name) + 2 :].split(".")
        if len(parts) < 3 or not parts[0].isdigit():
            continue
        try:
            os.kill(int(parts[0]), 0)
        except ProcessLookupError:
            candidate.unlink(missing_ok=True)
        except PermissionError:
            pass  # another user's live process


def _umask() -> int:
    mask = os.umask(0)  # the only way to read it: set and restore
    os.umask(mask)
    return mask
