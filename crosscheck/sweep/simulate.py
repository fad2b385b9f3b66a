"""A simulated wall time of a sweep on W workers, from the durations its tasks recorded.

:func:`makespan` plays a task graph (durations, dependencies) on ``W`` identical single-task
workers by list scheduling, as Dask's scheduler does in effect: whenever a worker is free it
takes the first ready task in ``order``; :func:`sweep_graph` orders the tasks as the runner
prioritises them on a cluster (largest work estimate first, :func:`.tasks.work_estimate`). Transfers, the client's own
work and the scheduler's overhead are left out, so the result is a lower bound of what a
cluster of such workers would take.

:func:`sweep_graph` builds that graph from a run's ``results.jsonl`` and ``references.jsonl``
rows (each task's ``task_ms``: its whole run on the worker), optionally with every duration
scaled to other image sizes (``pixel_ratio``: a task's work apart from its ``setup_ms``, the
scene load and kernel compilation, taken as proportional to its pixel count; a reference's
apart from its scene load and the median compilation of the Mitsuba tasks scored against it),
an extrapolation that the caller must state.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable

from .tasks import work_estimate


def makespan(durations: dict[str, float], deps: dict[str, tuple[str, ...]], order: list[str], *, workers: int) -> float:
    """Simulated wall time (same unit as ``durations``) of the graph on ``workers`` workers."""
    if workers < 1:
        raise ValueError(f"expected at least one worker, got {workers}")
    rank = {t: i for i, t in enumerate(order)}
    waiting = {t: {d for d in deps.get(t, ()) if d in durations} for t in order}
    dependents: dict[str, list[str]] = {t: [] for t in order}
    for t, ds in waiting.items():
        for d in ds:
            dependents[d].append(t)
    ready = [(rank[t], t) for t in order if not waiting[t]]
    heapq.heapify(ready)
    running: list[tuple[float, str]] = []  # (finish time, task)
    now, free, left = 0.0, workers, len(order)
    while left:
        while free and ready:
            _, t = heapq.heappop(ready)
            heapq.heappush(running, (now + durations[t], t))
            free -= 1
        now, t = heapq.heappop(running)
        free += 1
        left -= 1
        for u in dependents[t]:
            waiting[u].discard(t)
            if not waiting[u]:
                heapq.heappush(ready, (rank[u], u))
    return now


def sweep_graph(
    rows: list[dict], references: list[dict], *, pixel_ratio: Callable[[dict], float] | None = None
) -> tuple[dict[str, float], dict[str, tuple[str, ...]], list[str]]:
    """(durations in ms, dependencies, order) of a recorded sweep (see the module docstring).

    A reference read from the cache has no record and costs nothing here; ``pixel_ratio(row)``
    gives the factor by which a task's size-dependent work grows (1 when None).
    """
    ratio = pixel_ratio or (lambda row: 1.0)
    durations: dict[str, float] = {}
    deps: dict[str, tuple[str, ...]] = {}
    order: list[str] = []
    # a reference renders once, so its kernel compilation is not apart in its record: take the
    # median of the Mitsuba rows scored against it (the same scene and integrator)
    compile_ms: dict[str, list[float]] = {}
    for row in rows:
        if row["renderer"] == "mitsuba" and row.get("setup_ms") is not None:
            compile_ms.setdefault(row["reference_key"], []).append(row["setup_ms"] - (row.get("load_ms") or 0.0))
    for ref in references:
        compiled = sorted(compile_ms.get(ref["id"], [0.0]))
        fixed = min(float(ref.get("load_ms") or 0.0) + compiled[len(compiled) // 2], ref["task_ms"])
        durations[ref["id"]] = fixed + (ref["task_ms"] - fixed) * ratio(ref)
        order.append(ref["id"])
    tasks: dict[tuple, list[dict]] = {}
    for row in rows:  # a scanline task gave one row per reference kind, with one machine record
        tasks.setdefault((row["pid"], row["started_at"]), []).append(row)
    for group in tasks.values():
        row = group[0]
        fixed = float(row.get("setup_ms") or 0.0)
        durations[row["id"]] = fixed + (row["task_ms"] - fixed) * ratio(row)
        deps[row["id"]] = tuple(r["reference_key"] for r in group)
        order.append(row["id"])
    # Dask runs the ready task of the highest priority: the runner's work estimate (longest first)
    work = {r["id"]: work_estimate(r["width"], r["height"], r["spp"]) for r in references}
    for group in tasks.values():
        row = group[0]
        work[row["id"]] = work_estimate(row["width"], row["height"], 2 * (row["spp"] or 1))
    order.sort(key=lambda t: -work[t])  # stable: plan order among equals
    return durations, deps, order
