"""Running a sweep's plan: in-process, or on a Dask cluster; results appended as they finish.

:func:`execute` runs every task of a :class:`~.tasks.Plan` that ``DIR/results.jsonl`` does not
hold yet, and appends each finished row to it as one line (:class:`ResultLog`: one ``write``
of a whole line on a file opened for appending, so a line is there whole or not at all).

Where the tasks run (:class:`Runner`):

- no cluster (``client=None``): on the calling thread, one after the other;
- a ``distributed.Client``: each reference image and each render task is a Dask task. A
  render task takes its references as Dask dependencies (the scheduler moves them between
  workers), so a reference is rendered once for every row that needs it; references read
  from the cache enter the graph as tasks holding the image, so that the scheduler can
  recompute anything a lost worker held. A task running on a worker that dies is rescheduled
  on another by Dask itself.

The client owns the reference cache (:mod:`crosscheck.references`: a reference rendered by a
worker comes back to the client, which writes it) and the results; workers need no shared disk.
Every reference rendered is also recorded in ``DIR/references.jsonl`` with its timings, for
the report and the wall-time projection (:mod:`.simulate`).
"""

from __future__ import annotations

import json
import os
import sys
import warnings
from collections import Counter
from pathlib import Path

from scanline.scene import Scene

from .. import references as refs
from ..evaluate import json_number
from . import RESULTS
from .spec import Sweep
from .tasks import Plan, ReferenceJob, RenderJob, mitsuba_task, reference_task, scanline_task, work_estimate

#: The references a sweep rendered, with their timings, beside its results.
REFERENCES = "references.jsonl"


class ResultLog:
    """An append-only JSON-lines file: the rows of one task are written by one ``os.write`` of
    their whole lines, so that a task's rows are all there or none."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def append(self, rows: list[dict]) -> None:
        line = "".join(json.dumps({k: json_number(v) for k, v in row.items()}) + "\n" for row in rows).encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            written = os.write(fd, line)
            if written != len(line):  # a full disk: take the partial line back out
                os.ftruncate(fd, os.fstat(fd).st_size - written)
                raise OSError(28, os.strerror(28), str(self.path))
        finally:
            os.close(fd)


def read_rows(path: Path) -> list[dict]:
    """The rows of a JSON-lines file (none when it is missing); a line that does not parse (a
    write cut short by a crash of the machine) is left out."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    rows = []
    for line in text.splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and "id" in row:
            rows.append(row)
    return rows


def execute(plan: Plan, sweep: Sweep, scenes: dict[str, Scene], out: Path, *, client=None, cache: Path | None = None,
            progress: bool = True) -> dict:  # fmt: skip
    """Run what ``out/results.jsonl`` lacks of ``plan``; return ``{"ran", "skipped", "total"}``
    (render tasks). See the module docstring."""
    from tqdm import tqdm

    done = {row["id"] for row in read_rows(out / RESULTS)}
    todo = [job for job in plan.jobs if not all(r in done for r in job.rows)]
    needed = {key for job in todo for _, key in job.references}
    cache = Path(cache) if cache is not None else refs.cache_dir()
    cached = {key: _read_cached(cache, plan.references[key]) for key in needed}
    to_render = [key for key in needed if cached[key] is None]
    total = len(todo) + len(to_render)
    bar = tqdm(total=total, desc="sweep", unit="task", disable=not progress, file=sys.stderr, dynamic_ncols=True)
    runner = Runner(plan, sweep, scenes, out, cache=cache, bar=bar, done=done)
    try:
        if client is None:
            runner.in_process(todo, cached)
        else:
            runner.on_cluster(client, todo, cached)
    finally:
        bar.close()
    return {"ran": len(todo), "skipped": len(plan.jobs) - len(todo), "total": len(plan.jobs),
            "references_rendered": len(to_render)}  # fmt: skip


def _read_cached(cache: Path, ref: ReferenceJob):
    found = refs.read_entry(cache, ref.key, ref.fields)
    return None if found is None else found.rgb


class Runner:
    """Submits a plan's tasks and records what comes back (rows, references)."""

    def __init__(self, plan: Plan, sweep: Sweep, scenes: dict, out: Path, *, cache: Path, bar, done: set) -> None:
        self.plan, self.sweep, self.scenes, self.out, self.cache, self.bar = plan, sweep, scenes, out, cache, bar
        self.done = set(done)  # row ids results.jsonl holds: never written twice
        self.results = ResultLog(out / RESULTS)
        self.reference_log = ResultLog(out / REFERENCES)

    # -- the task calls, the same for both ways of running ------------------------------------------

    def reference_call(self, ref: ReferenceJob):
        return reference_task, (self.scenes[ref.scene],), {
            "kind": ref.kind, "technique": ref.technique, "width": ref.width, "height": ref.height,
            "spp": ref.spp, "seed": self.sweep.seed, "threads": self.sweep.threads,
        }  # fmt: skip

    def job_call(self, job: RenderJob, images: dict):
        """``images``: reference key -> image (or a Dask future of it)."""
        scene = self.scenes[job.scene]
        common = {"technique": job.technique, "width": job.width, "height": job.height,
                  "repeats": self.sweep.repeats, "budget_s": self.sweep.budget_s,
                  "threads": self.sweep.threads}  # fmt: skip
        if job.renderer == "scanline":
            by_kind = {kind: images[key] for kind, key in job.references}
            return scanline_task, (scene, by_kind), {"settings": job.settings, **common}
        ((kind, key),) = job.references
        return mitsuba_task, (scene, images[key]), {"kind": kind, "spp": job.spp, "seed": self.sweep.seed, **common}

    # -- what comes back -----------------------------------------------------------------------------

    def keep_reference(self, ref: ReferenceJob, result: dict) -> None:
        """Write a rendered reference into the cache, and its record into references.jsonl."""
        meta = {"key": ref.key, "fields": ref.fields, **result["meta"]}
        refs.write_entry(self.cache, ref.key, result["rgb"], meta)
        self.reference_log.append([{
            "id": ref.key, "scene": ref.scene, "reference": ref.kind, "technique": ref.technique,
            "settings": {"scale": ref.scale}, "width": ref.width, "height": ref.height, "spp": ref.spp,
            "time_ms": result["meta"]["mitsuba_ms"], "load_ms": result["meta"]["load_ms"],
            "threads": self.sweep.threads, **result["machine"],
        }])  # fmt: skip
        self.bar.update(1)

    def keep_job(self, job: RenderJob, result: dict) -> None:
        """Append the job's rows (those results.jsonl lacks) to it."""
        rows = []
        for (kind, key), rid in zip(job.references, job.rows, strict=True):
            if rid in self.done:
                continue
            rows.append({
                "id": rid, "renderer": job.renderer, "scene": job.scene, "technique": job.technique,
                "settings": job.settings, "width": job.width, "height": job.height, "reference": kind,
                "reference_spp": self.plan.references[key].spp, "reference_key": key, "spp": job.spp,
                **result["scores"][kind], "time_ms": result["time_ms"], "cpu_ms": result["cpu_ms"],
                "load_ms": result.get("load_ms"), "setup_ms": result["setup_ms"],
                "repeats": self.sweep.repeats, "timed_renders": result["timed_renders"],
                "threads": self.sweep.threads, **result["machine"],
            })  # fmt: skip
        self.results.append(rows)
        self.done.update(r["id"] for r in rows)
        self.bar.set_postfix_str(f"{job.scene} {job.renderer} {job.technique or ''}".rstrip(), refresh=False)
        self.bar.update(1)

    # -- in-process ----------------------------------------------------------------------------------

    def in_process(self, todo: list[RenderJob], cached: dict) -> None:
        """Every task on the calling thread; a reference is kept only while a task still needs it."""
        uses = Counter(key for job in todo for _, key in job.references)
        images = {k: v for k, v in cached.items() if v is not None}
        for job in todo:
            for _, key in job.references:
                if key not in images:
                    ref = self.plan.references[key]
                    fn, args, kwargs = self.reference_call(ref)
                    result = fn(*args, **kwargs)
                    self.keep_reference(ref, result)
                    images[key] = result["rgb"]
            fn, args, kwargs = self.job_call(job, images)
            self.keep_job(job, fn(*args, **kwargs))
            for _, key in job.references:
                uses[key] -= 1
                if uses[key] == 0:
                    del images[key]

    # -- on a Dask cluster ---------------------------------------------------------------------------

    def on_cluster(self, client, todo: list[RenderJob], cached: dict) -> None:
        """Submit everything, then keep results in the order they finish."""
        from distributed import as_completed

        check_workers(client)
        futures, what = {}, {}
        for key in {key for job in todo for _, key in job.references}:
            ref = self.plan.references[key]
            if cached[key] is not None:
                # the image itself in the graph: recomputable if the worker holding it dies (scattered
                # data would be lost with it), at the cost of the scheduler holding it, which Dask warns of
                with warnings.catch_warnings():
                    warnings.filterwarnings("ignore", message="Sending large graph", category=UserWarning)
                    futures[key] = client.submit(_image, cached[key], key=f"cached-reference-{key}", pure=False)
            else:
                fn, args, kwargs = self.reference_call(ref)
                rendered = client.submit(fn, *args, **kwargs, key=f"reference-{key}", pure=False,
                                         priority=work_estimate(ref.width, ref.height, ref.spp))  # fmt: skip
                what[rendered.key] = ("reference", ref)
                futures[key] = client.submit(_rgb_of, rendered, key=f"reference-image-{key}", pure=False,
                                             priority=work_estimate(ref.width, ref.height, ref.spp))  # fmt: skip
                futures[rendered.key] = rendered
        for job in todo:
            fn, args, kwargs = self.job_call(job, futures)
            # the longest first among the ready ones, so that no long task starts last and leaves
            # the other workers idle at the end (longest processing time first)
            future = client.submit(fn, *args, **kwargs, key=f"{job.renderer}-{job.id}", pure=False,
                                   priority=work_estimate(job.width, job.height, 2 * (job.spp or 1)))  # fmt: skip
            what[future.key] = ("job", job)
            futures[future.key] = future
        pending = [futures[k] for k in what]
        try:
            for future in as_completed(pending):
                kind, item = what[future.key]
                result = future.result()  # a task's own exception is raised here (a bug, not a lost worker)
                if kind == "reference":
                    self.keep_reference(item, result)
                else:
                    self.keep_job(item, result)
                future.release()
        finally:  # an error or Ctrl-C: what is still queued or running goes
            client.cancel([f for f in futures.values() if not f.done()])


def worker_software() -> dict:
    """What decides a worker's images: the Mitsuba and Dr.Jit versions and the converter's
    source (:func:`crosscheck.references.converter_digest`), as the reference cache keys them."""
    import drjit
    import mitsuba

    return {"mitsuba": mitsuba.__version__, "drjit": drjit.__version__, "converter": refs.converter_digest()}


def check_workers(client) -> None:
    """Refuse a cluster whose workers would render other images than the client's cache keys say.

    Raises
    ------
    InputError
        A worker has another Mitsuba, Dr.Jit or converter source than the client.
    """
    from scanline.errors import InputError

    mine = worker_software()
    try:
        answers = client.run(worker_software)
    except Exception as error:  # a worker without the project (or Mitsuba) cannot even run the question
        raise InputError("<command line>", "--scheduler", "expected workers with this project and the crosscheck "
                         f"extra installed ({type(error).__name__}: {error})") from None  # fmt: skip
    for address, theirs in answers.items():
        if theirs != mine:
            differ = ", ".join(
                f"{k} {theirs.get(k)!s:.12} (client {mine[k]!s:.12})" for k in mine if theirs.get(k) != mine[k]
            )
            raise InputError("<command line>", "--scheduler", f"expected workers with the client's software: worker "
                             f"{address} has {differ}; install the same checkout and versions there")  # fmt: skip


def _image(rgb):
    """A cached reference image, as the result of a Dask task."""
    return rgb


def _rgb_of(result: dict):
    """The image of a :func:`reference_task` result (the render tasks' dependency)."""
    return result["rgb"]


def rows_of(out: Path, plan: Plan) -> tuple[list[dict], list[dict]]:
    """The rows of ``out/results.jsonl`` and ``out/references.jsonl`` that belong to ``plan``
    (the last of each id, should a task have been recorded twice)."""
    wanted = {rid for job in plan.jobs for rid in job.rows}
    rows = {r["id"]: r for r in read_rows(out / RESULTS) if r["id"] in wanted}
    references = {r["id"]: r for r in read_rows(out / REFERENCES) if r["id"] in plan.references}
    order = [rid for job in plan.jobs for rid in job.rows if rid in rows]
    return [_numbers(rows[rid]) for rid in order], list(references.values())


def _numbers(row: dict) -> dict:
    """Back from JSON: ``"inf"``/``"nan"`` strings as floats."""
    return {k: (float(v) if isinstance(v, str) and v in ("inf", "-inf", "nan") else v) for k, v in row.items()}
