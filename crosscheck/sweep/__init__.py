"""``crosscheck sweep``: run time against error over scenes x techniques x settings x Mitsuba spp.

    crosscheck sweep SWEEP.toml [-o DIR [--mkdir]] [--quick] [--workers N | --scheduler ADDRESS]
                     [--resume] [-q]

The pipeline, one module a stage:

1. :mod:`.spec`: read and validate the sweep file (:func:`load_sweep`), find its scenes;
2. :mod:`.tasks`: the task graph (:func:`make_plan`): one reference image per scene, kind,
   technique (same-mesh) and size, rendered once; one task per (scene, technique, setting)
   and per (reference, spp); the functions workers run;
3. :mod:`.execute`: run what ``DIR/results.jsonl`` lacks, in-process or on Dask, appending
   rows as they finish;
4. :mod:`.output`: ``DIR/summary.md``, ``DIR/index.html`` and the figures.

:func:`run_sweep` is the whole of it for Python callers; ``docs/sweeps.md`` is the user's guide.
"""

from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass
from pathlib import Path

from scanline.errors import InputError

__all__ = ["RESULTS", "SweepRun", "add_parser", "cmd_sweep", "local_cluster", "run_sweep"]

# This module imports only what argparse needs (``crosscheck --help`` loads no Mitsuba); the
# stages are imported where they are used.
#: The rows of a sweep, in its output folder (:mod:`.execute`).
RESULTS = "results.jsonl"

#: Seconds a client waits to reach a scheduler (``--scheduler``) before giving up.
CONNECT_TIMEOUT_S = 20


@dataclass(frozen=True)
class SweepRun:
    """What :func:`run_sweep` did: the sweep, its plan, the counts and the files written."""

    sweep: object  # .spec.Sweep
    plan: object  # .tasks.Plan
    counts: dict
    written: dict
    mode: str


def default_output(path: Path, *, quick: bool) -> Path:
    """``reports/sweep-NAME`` of the checkout (``sweep-NAME-quick`` with ``--quick``)."""
    from .. import locations

    return locations.reports_folder() / f"sweep-{Path(path).stem}{'-quick' if quick else ''}"


def check_output(out: Path, *, resume: bool, mkdir: bool) -> Path:
    """The output folder: inside an existing folder (or ``mkdir``); holding no results of an
    earlier run unless ``resume``."""
    from scanline.commands import output_folder

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(out, "--output", "expected a folder, got a file")
    output_folder(out.parent, mkdir=mkdir, key="--output")
    if (out / RESULTS).exists() and not resume:
        raise InputError(out / RESULTS, "", "holds the rows of an earlier sweep: pass --resume to finish it, "
                         "or choose another -o")  # fmt: skip
    return out


def local_cluster(workers: int, **kwargs):
    """A ``distributed.LocalCluster`` of ``workers`` single-threaded worker processes on
    127.0.0.1 (a random free port; its dashboard too)."""
    from distributed import LocalCluster

    options = {"n_workers": workers, "threads_per_worker": 1, "processes": True, "host": "127.0.0.1",
               "dashboard_address": "127.0.0.1:0", **kwargs}  # fmt: skip
    return LocalCluster(**options)


@contextlib.contextmanager
def _client(*, workers: int | None, scheduler: str | None, client):
    """The Dask client to run on (None: in-process), and a line saying where that is."""
    if client is not None:
        yield client, f"on the Dask cluster at {client.scheduler.address}"
        return
    if workers is None and scheduler is None:
        yield None, "in-process (no cluster)"
        return
    from distributed import Client

    if workers is not None:
        with local_cluster(workers) as cluster, Client(cluster) as c:
            yield c, f"on a LocalCluster of {workers} worker processes"
        return
    try:
        c = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as error:
        raise InputError("<command line>", "--scheduler", f"expected a reachable Dask scheduler at "
                         f"{scheduler!r} ({type(error).__name__}: {error})") from None  # fmt: skip
    try:
        yield c, f"on the Dask cluster at {scheduler}"
    finally:
        c.close()


def run_sweep(
    path: str | Path,
    *,
    out: str | Path | None = None,
    quick: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    client=None,
    resume: bool = False,
    mkdir: bool = False,
    cache: Path | None = None,
    progress: bool = True,
) -> SweepRun:
    """Run a sweep file and write its report; see the module docstring and ``docs/sweeps.md``.

    Parameters
    ----------
    path : str or Path
        The sweep file.
    out : str or Path or None
        The output folder (:func:`default_output` when None).
    quick : bool
        Small images and the file's ``[quick]`` choices.
    workers : int or None
        Run on a new LocalCluster of this many worker processes.
    scheduler : str or None
        Run on the existing Dask cluster at this address (``tcp://host:port``).
    client : distributed.Client or None
        Run on this client's cluster (for callers that hold one); none of the three: in-process.
    resume : bool
        Keep the rows ``out/results.jsonl`` holds and run only the missing tasks.
    cache : Path or None
        The reference cache (:func:`crosscheck.references.cache_dir` by default).

    Raises
    ------
    InputError
        A bad sweep file or scene, an output folder that already holds results (without
        ``resume``), an unreachable scheduler.
    """
    from scanline.scene import load_scene

    from .execute import execute, rows_of
    from .output import write_outputs
    from .spec import load_sweep
    from .tasks import make_plan

    if sum(x is not None for x in (workers, scheduler, client)) > 1:
        raise InputError("<command line>", "--workers", "expected --workers or --scheduler, not both")
    if workers is not None and workers < 1:
        raise InputError("<command line>", "--workers", f"expected at least 1, got {workers}")
    sweep = load_sweep(path, quick=quick)
    scenes = {sid: load_scene(p) for sid, p in sweep.scenes.items()}
    out = check_output(Path(out) if out is not None else default_output(path, quick=quick), resume=resume, mkdir=mkdir)
    plan = make_plan(sweep, scenes)
    with _client(workers=workers, scheduler=scheduler, client=client) as (c, mode):
        if c is not None:
            sys.stderr.write(f"crosscheck sweep: Dask dashboard at {c.dashboard_link}\n")
        out.mkdir(parents=True, exist_ok=True)
        counts = execute(plan, sweep, scenes, out, client=c, cache=cache, progress=progress)
    rows, references = rows_of(out, plan)
    written = write_outputs(out, sweep, rows, references, mode=mode, notes=plan.notes,
                            total=sum(len(j.rows) for j in plan.jobs))  # fmt: skip
    return SweepRun(sweep, plan, counts, {**written, "results": out / RESULTS}, mode)


def add_parser(commands) -> None:
    """The ``sweep`` subcommand's options (``crosscheck.cli`` registers it)."""
    from pathlib import Path as _Path

    p = commands.add_parser("sweep", help="run time against error: scenes x techniques x settings x Mitsuba spp")
    p.add_argument("sweep", type=_Path, help="sweep file (TOML; docs/sweeps.md)")
    p.add_argument("-o", "--output", type=_Path, help="output folder (reports/sweep-NAME by default)")
    p.add_argument("--mkdir", action="store_true", help="create the output's missing parent folders")
    p.add_argument("--quick", action="store_true", help="small images, and the file's [quick] choices")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", help="run on a local Dask cluster of N worker processes")
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:port)")
    p.add_argument("--resume", action="store_true", help="keep the rows of an earlier run in the folder, run the rest")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def cmd_sweep(args) -> int:
    """``crosscheck sweep``: prints the path of ``index.html``; after Ctrl-C, how many rows
    were kept (exit status 130)."""
    out = args.output or default_output(args.sweep, quick=args.quick)
    try:
        run = run_sweep(args.sweep, out=out, quick=args.quick, workers=args.workers, scheduler=args.scheduler,
                        resume=args.resume, mkdir=args.mkdir, progress=not args.quiet)  # fmt: skip
    except KeyboardInterrupt:
        from .execute import read_rows

        kept = len(read_rows(Path(out) / RESULTS))
        sys.stderr.write(f"crosscheck: interrupted: {kept} rows kept in {Path(out) / RESULTS}; "
                         "run again with --resume to finish the sweep\n")  # fmt: skip
        return 130
    c = run.counts
    print(f"{c['ran']} tasks run, {c['skipped']} already done, {c['references_rendered']} references rendered "
          f"({run.mode})")  # fmt: skip
    print(Path(run.written["html"]).resolve())
    return 0
