"""scanline/commands.py: what both command-line programs do with what a command raises."""

from __future__ import annotations

import errno

import pytest

from scanline.commands import (
    EXIT_BROKEN_PIPE,
    MISSING_FOLDER,
    OneLineParser,
    collector_paused,
    output_folder,
    print_warnings,
    run_command,
)
from scanline.errors import InputError


def _raise(error: BaseException):
    def work():
        raise error

    return work


@pytest.mark.parametrize(
    "error, status, line",
    [
        (
            InputError("s.toml", "camera.width", "expected an integer"),
            2,
            "prog: error: s.toml: camera.width: expected an integer",
        ),
        (KeyboardInterrupt(), 130, "prog: interrupted, nothing written"),
        (MemoryError(), 2, "prog: error: out of memory (try a smaller resolution)"),
        (
            OSError(errno.ENOSPC, "No space left on device", "out/x.png"),
            2,
            "prog: error: out/x.png: No space left on device",
        ),
        (OSError(errno.EIO, ""), 2, "prog: error: Input/output error"),  # never an empty reason
        (BrokenPipeError(errno.EPIPE, "Broken pipe"), EXIT_BROKEN_PIPE, None),
        (ZeroDivisionError("division by zero"), 1, "prog: internal error: ZeroDivisionError: division by zero"),
    ],
)
def test_run_command_maps_each_exception_to_one_line_and_a_status(capsys, monkeypatch, error, status, line):
    monkeypatch.delenv("SCANLINE_DEBUG", raising=False)
    assert run_command("prog", _raise(error)) == status
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == ("" if line is None else line + "\n")


def test_run_command_returns_the_status_of_the_work_and_raises_bugs_when_debugging(monkeypatch):
    assert run_command("prog", lambda: None) == 0
    assert run_command("prog", lambda: 3) == 3
    monkeypatch.setenv("SCANLINE_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        run_command("prog", _raise(ZeroDivisionError()))


def test_a_usage_mistake_is_one_line_exit_2(capsys):
    parser = OneLineParser(prog="prog")
    parser.add_argument("--n", type=int)
    with pytest.raises(SystemExit) as caught:
        parser.parse_args(["--n", "x"])
    assert caught.value.code == 2
    assert capsys.readouterr().err == "prog: error: argument --n: invalid int value: 'x'\n"


def test_warnings_are_printed_once_each_in_order(capsys):
    print_warnings("prog", ["b", "a", "b"])
    assert capsys.readouterr().err == "prog: warning: b\nprog: warning: a\n"


def test_a_missing_output_folder_is_refused_unless_mkdir(tmp_path):
    assert output_folder(tmp_path, mkdir=False) == tmp_path
    missing = tmp_path / "no" / "such"
    with pytest.raises(InputError) as caught:
        output_folder(missing, mkdir=False)
    assert str(caught.value) == f"{missing}: --output: {MISSING_FOLDER}"
    assert output_folder(missing, mkdir=True) == missing and not missing.exists()  # the writer creates it
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="expected a folder, got a file"):
        output_folder(tmp_path / "file", mkdir=True)


def test_after_an_interrupt_a_finaliser_complaining_at_exit_adds_no_lines():
    """Ctrl-C inside Numba's kernel loading left LLVM objects whose finalisers printed a ten-line
    "Exception ignored in ObjectRef.__del__" after the one line (a CI run caught it)."""
    import subprocess
    import sys

    child = (
        "import sys\n"
        "from scanline.commands import run_command\n"
        "class CutShort:\n"
        "    def __del__(self):\n"
        "        raise AttributeError('no _as_parameter_')\n"
        "def work():\n"
        "    global left\n"
        "    left = CutShort()\n"
        "    raise KeyboardInterrupt\n"
        "status = run_command('prog', work)\n"
        "del left\n"
        "sys.exit(status)\n"
    )
    done = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=60)
    assert done.returncode == 130
    assert done.stderr == "prog: interrupted, nothing written\n"


def test_an_in_process_command_leaves_the_collector_as_it_was():
    """collector_paused freezes what it made only in a console script's process (one_shot)."""
    import gc

    frozen = gc.get_freeze_count()
    with collector_paused():
        assert not gc.isenabled()
        made = [[] for _ in range(100)]
    assert gc.isenabled() and gc.get_freeze_count() == frozen and len(made) == 100


def test_the_console_script_ends_with_its_status_and_its_output_flushed(tmp_path):
    """exit_process skips the interpreter's teardown: what was printed still arrives, in full."""
    import subprocess
    import sys

    child = (
        "import sys\n"
        "from scanline import commands\n"
        "commands.one_shot()\n"
        "with commands.collector_paused():\n"
        "    kept = [[i] for i in range(1000)]\n"
        "print('x' * 100000, end='')\n"
        "sys.stderr.write('done\\n')\n"
        "commands.exit_process(3)\n"
    )
    done = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=60)
    assert done.returncode == 3 and done.stdout == "x" * 100000 and done.stderr == "done\n"
