"""What the two command-line programs (``scanline``, ``crosscheck``) share: how they fail.

One rule for both, written in README.md ("Exit status"):

=====================================  ================================================  ======
what happened                          what is printed (stderr)                          status
=====================================  ================================================  ======
success                                the command's own output                          0
a usage mistake (argparse)             ``PROG: error: MESSAGE``                          2
bad input (:class:`InputError`)        ``PROG: error: FILE: KEY: EXPECTED``              2
an OS error (disk full, permission)    ``PROG: error: FILE: REASON``                     2
out of memory                          ``PROG: error: out of memory (HINT)``             2
standard output closed (``| head``)    nothing                                           141
Ctrl-C                                 ``PROG: interrupted, nothing written``            130
a bug                                  ``PROG: internal error: TYPE: MESSAGE``           1
=====================================  ================================================  ======

141 is ``128 + SIGPIPE``: what a shell reports for ``yes | head -1``'s ``yes``, killed by the
signal that a write to a closed pipe raises. Python ignores SIGPIPE and raises
:class:`BrokenPipeError` instead; :func:`run_command` turns it into the same status, without a
traceback and without the "Exception ignored" line that the interpreter's final flush of
standard output would otherwise print. With ``SCANLINE_DEBUG`` set in the environment a bug
raises its traceback instead of the one line.

A console script ends through :func:`exit_process`: once its output is flushed and its files
are in place, it leaves without the interpreter's teardown, which on a process that has loaded
Numba is some 130 ms of garbage collection over every module's objects (a quarter of
``scanline render``'s start-up budget) for memory the operating system frees anyway.
:func:`collector_paused` keeps the cyclic garbage collector off while a command imports its
libraries and reads its scene: their hundred thousand long-lived objects set off some 200
collections (30-40 ms) that find nothing to free. In a console script's process
(:func:`exit_process` ends it) they are then frozen (:func:`gc.freeze`), so that later
collections do not walk them again; a command run in-process (``main()`` from Python) only
gets the collector back.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from .errors import InputError, one_line, os_reason

__all__ = [
    "EXIT_BROKEN_PIPE", "MISSING_FOLDER", "OneLineParser", "collector_paused", "exit_process", "one_shot",
    "os_error_line", "output_folder", "print_warnings", "run_command",
]  # fmt: skip

EXIT_BROKEN_PIPE = 128 + 13  # 128 + SIGPIPE, as a shell reports a tool killed by a closed pipe
MISSING_FOLDER = "expected an existing folder (create it, or pass --mkdir)"


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line ``PROG: error: MESSAGE`` on stderr, exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {one_line(message)}\n")
        raise SystemExit(2)


def output_folder(folder: str | Path, *, mkdir: bool, key: str = "--output") -> Path:
    """The folder an output goes into: it must exist, unless ``mkdir`` (then it is created later).

    The rule of both commands (README, "Output folders"): a missing output folder is refused
    with ``FOLDER: KEY: expected an existing folder (create it, or pass --mkdir)``, so that a
    typo never creates a tree of folders; ``--mkdir`` creates it (with its parents).

    Raises
    ------
    InputError
        The folder does not exist and ``mkdir`` is false, or it is not a folder.
    """
    folder = Path(folder) if str(folder) else Path(".")
    if folder.is_dir():
        return folder
    if folder.exists() or not mkdir:
        raise InputError(folder, key, MISSING_FOLDER if not folder.exists() else "expected a folder, got a file")
    return folder


def os_error_line(error: OSError) -> str:
    """``FILE: REASON`` for an OS error: the file it names and the OS's reason, never empty."""
    reason = os_reason(error) or str(error) or type(error).__name__
    return f"{error.filename}: {reason}" if error.filename is not None else reason


def print_warnings(prog: str, lines: Iterable[str]) -> None:
    """Print each warning once, in order, as ``PROG: warning: LINE`` on stderr."""
    for line in dict.fromkeys(lines):  # once each, first occurrence's order
        sys.stderr.write(f"{prog}: warning: {one_line(line)}\n")


def run_command(prog: str, work: Callable[[], int | None], *, memory_hint: str = "try a smaller resolution") -> int:
    """Run ``work()`` and turn what it raises into one line on stderr and an exit status.

    Parameters
    ----------
    prog : str
        The program's name, the prefix of every line (``scanline``, ``crosscheck``).
    work : callable
        The command; its return value (``None`` meaning 0) is the exit status.
    memory_hint : str
        What the out-of-memory line suggests.

    Returns
    -------
    int
        The exit status (see the module docstring's table).
    """
    try:
        status = work()
        _flush_stdout()  # a closed pipe shows here, for output still buffered
        return 0 if status is None else int(status)
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except InputError as error:
        sys.stderr.write(f"{prog}: error: {error}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted, nothing written\n")
        # Ctrl-C can land inside Numba loading or compiling a kernel; the LLVM objects it cut short
        # then complain from their finalisers as the interpreter exits ("Exception ignored in
        # ObjectRef.__del__", ten lines). The process is ending and the line above says why.
        sys.unraisablehook = _ignore_unraisable
        return 130
    except MemoryError:
        sys.stderr.write(f"{prog}: error: out of memory ({memory_hint})\n")
        return 2
    except OSError as error:  # the environment, not a bug: a full disk, a permission
        sys.stderr.write(f"{prog}: error: {one_line(os_error_line(error))}\n")
        return 2
    except Exception as error:  # a bug: one line, unless asked for the traceback
        if os.environ.get("SCANLINE_DEBUG"):
            raise
        sys.stderr.write(f"{prog}: internal error: {type(error).__name__}: {one_line(str(error))}\n")
        return 1


def _ignore_unraisable(unraisable: object) -> None:
    """An unraisable-exception hook that prints nothing (after an interrupt: see run_command)."""


def _flush_stdout() -> None:
    if sys.stdout is not None:
        sys.stdout.flush()


def _silence_stdout() -> None:
    """Point standard output at /dev/null so the interpreter's last flush cannot fail again."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return  # not a real file (a test's capture): nothing will flush into the pipe
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
    finally:
        os.close(devnull)


_console_process = False  # set by one_shot(): this process ends with the command (exit_process)


def one_shot() -> None:
    """Mark this process as a console script's, which :func:`exit_process` ends."""
    global _console_process
    _console_process = True


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """The cyclic garbage collector off inside the block (imports and scene loading), as before
    after it; in a console script's process, what the block made is frozen first (module
    docstring). Reference counting still frees everything that is not in a cycle."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if _console_process:
            gc.freeze()
        if was_enabled:
            gc.enable()


def exit_process(status: int) -> None:
    """End a console script with ``status`` once its output is flushed, skipping the
    interpreter's teardown (module docstring). Only for a command's last step: no atexit
    handler runs. If a stream cannot be flushed, the ordinary exit reports it."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):
        raise SystemExit(status) from None
    os._exit(status)
