"""The sweep's task graph: what each task renders, and the functions the workers run.

:func:`make_plan` turns a :class:`~.spec.Sweep` into :class:`ReferenceJob` records (one per
reference image: scene x reference kind x technique where the kind depends on it x image size,
rendered at ``reference_spp``) and :class:`RenderJob` records, each needing one or more of
them:

``scanline``
    One per (scene, technique, setting): the scanline render, timed, scored against every
    reference kind of its size (one row per kind).
``mitsuba``
    One per (reference image, spp): Mitsuba at ``spp`` on the reference's own geometry,
    timed, scored against that reference (one row): Mitsuba's time-against-error curve.

The functions :func:`reference_task`, :func:`scanline_task` and :func:`mitsuba_task` are what
a worker runs: they take the scene itself and the reference images (never a path: workers
need no shared disk) and return plain data, the images and timings the client keeps. Each
records where and when it ran (:func:`machine_record`), so that the report can say how many
tasks shared a machine while a time was taken.

Times are milliseconds of wall clock, the best of ``repeats`` warm renders, or of fewer once
the timed renders add up to ``budget_s`` (at least one; other work only ever adds time):
``scanline`` the renderer's own total; ``mitsuba`` its scene load plus its best warm render
at ``spp`` (what ``mitsuba_ms`` means in :mod:`crosscheck.references`).
``cpu_ms`` is the process CPU time of the same best render. ``setup_ms`` is the part of a
task that does not grow with the image (Mitsuba's scene load, and the first render's excess
over the best one: kernel compilation), for the wall-time projection (:mod:`.simulate`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import socket
import time

import numpy as np

from scanline.scene import Scene

from .. import metrics
from .. import references as refs
from .. import to_mitsuba as tm
from .spec import Sweep, render_options

#: The scores every row carries (LDR: sRGB-encoded, clipped; see crosscheck.metrics).
SCORES = ("psnr_db", "ssim", "flip_ldr", "max_abs", "frac_over_1_255")


@dataclasses.dataclass(frozen=True)
class ReferenceJob:
    """One reference image: Mitsuba at ``spp`` on one scene, kind, technique and size."""

    key: str  # the reference cache's key (crosscheck.references.key_of of ``fields``)
    scene: str
    kind: str
    technique: str | None  # same-mesh only: the technique deciding the normals
    scale: float
    width: int
    height: int
    spp: int
    fields: dict


@dataclasses.dataclass(frozen=True)
class RenderJob:
    """One task that renders and scores; ``rows`` are the ids of the rows it gives, one per
    entry of ``references`` ((kind, reference key) pairs)."""

    renderer: str  # "scanline" or "mitsuba"
    scene: str
    technique: str | None
    settings: dict
    width: int
    height: int
    spp: int | None
    references: tuple[tuple[str, str], ...]
    rows: tuple[str, ...]

    @property
    def id(self) -> str:
        return self.rows[0]


@dataclasses.dataclass(frozen=True)
class Plan:
    references: dict[str, ReferenceJob]
    jobs: tuple[RenderJob, ...]
    notes: tuple[str, ...]


def make_plan(sweep: Sweep, scenes: dict[str, Scene]) -> Plan:
    """Every reference image and render task of a sweep, in a stable order."""
    references: dict[str, ReferenceJob] = {}
    curves: dict[tuple[str, str], None] = {}  # (scene, reference key): each scene its own Mitsuba curve
    jobs: list[RenderJob] = []
    notes: list[str] = []
    for sid, scene in scenes.items():
        # the scene file's own text: what decides its scanline renders beyond the reference's key
        # (which digests the geometry, lights and camera, not `[render] antialias`, say): two
        # files alike in all that, as thesis/spheres and thesis/spheres-aa, are two scenes' rows
        source = sweep.scenes.get(sid)
        text_key = hashlib.sha256(source.read_bytes()).hexdigest()[:16] if source is not None else None
        kinds = list(sweep.references)
        if "true-surface" in kinds and not has_true_surface(scene):
            kinds.remove("true-surface")
            notes.append(f"{sid}: no true-surface reference (an object is not a primitive)")
        if "same-mesh" in kinds and tm.scene_shadows(scene) != "none":
            # as the evaluation does: a shadowed render is scored where the reference traces shadows
            if "exact-shadows" in kinds:
                kinds.remove("same-mesh")
            else:
                kinds[kinds.index("same-mesh")] = "exact-shadows"
            notes.append(f"{sid}: exact-shadows in place of same-mesh (the scene renders shadows)")

        def reference(kind, technique, scale, width, height, sid=sid, scene=scene):
            technique = technique if kind in tm.SAME_MESH_KINDS else None
            fields = refs.reference_fields(scene, reference=kind, technique=technique, width_px=width,
                                           height_px=height, seed=sweep.seed)  # fmt: skip
            fields["spp"] = sweep.reference_spp
            key = refs.key_of(fields)
            references.setdefault(key, ReferenceJob(key, sid, kind, technique, scale, width, height,
                                                    sweep.reference_spp, fields))  # fmt: skip
            curves.setdefault((sid, key))
            return key

        cam = scene.camera
        for technique in sweep.techniques:
            for settings in sweep.settings:
                width, height = sweep.size_of(cam.width_px, cam.height_px, settings["scale"])
                pairs = tuple((k, reference(k, technique, settings["scale"], width, height)) for k in kinds)
                rows = tuple(
                    row_id("scanline", technique=technique, settings=settings, reference_key=key, sweep=sweep,
                           scene=sid, scene_text=text_key)
                    for _, key in pairs
                )  # fmt: skip
                jobs.append(RenderJob("scanline", sid, technique, settings, width, height, None, pairs, rows))
    for sid, key in curves:  # a reference two scenes share is rendered once, and curved for each
        ref = references[key]
        for spp in sweep.spp:
            rid = row_id("mitsuba", technique=ref.technique, settings={"scale": ref.scale}, reference_key=key,
                         sweep=sweep, spp=spp, scene=sid)  # fmt: skip
            jobs.append(RenderJob("mitsuba", sid, ref.technique, {"scale": ref.scale}, ref.width, ref.height,
                                  spp, ((ref.kind, key),), (rid,)))  # fmt: skip
    return Plan(references, tuple(jobs), tuple(notes))


def work_estimate(width: int, height: int, samples: int) -> int:
    """A task's work in samples, for ordering only: a reference renders ``spp`` samples per pixel
    once; a Mitsuba task at least twice (the untimed first render and one timed); a scanline
    task counts as two Mitsuba samples per pixel (its renders are that cheap at these sizes)."""
    return int(width) * int(height) * int(samples)


def has_true_surface(scene: Scene) -> bool:
    """Whether every object is a primitive (what :func:`crosscheck.to_mitsuba.true_surface_shapes`
    needs; it raises :class:`~crosscheck.to_mitsuba.NoTrueSurface` otherwise)."""
    return all(obj.primitive is not None and obj.primitive.get("kind") for obj in scene.objects)


def row_id(renderer: str, *, technique, settings: dict, reference_key: str, sweep: Sweep, spp=None, scene=None,
           scene_text=None) -> str:  # fmt: skip
    """A row's identity: everything that decides its numbers (the reference's key holds the
    scene's geometry, lights and camera, the size and the converter; ``scene_text`` digests the
    scene file, whose ``[render]`` table the key leaves out), and the scene it belongs to, so
    that ``--resume`` skips only equals and two alike scenes never share a row."""
    what = {
        "renderer": renderer, "technique": technique, "settings": settings, "reference": reference_key,
        "spp": spp, "repeats": sweep.repeats, "budget_s": sweep.budget_s, "threads": sweep.threads,
        "seed": sweep.seed, "scene": scene, "scene_text": scene_text,
    }  # fmt: skip
    return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:24]


# --- what a worker runs ---------------------------------------------------------------------------


def machine_record() -> dict:
    """Where a task runs and how busy that machine is, at its start."""
    try:
        from distributed import get_worker

        worker = get_worker().address
    except (ImportError, ValueError):
        worker = "in-process"
    return {
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "worker": worker,
        "cpu_count": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "load_1m": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "started_at": time.time(),
    }


@contextlib.contextmanager
def drjit_threads(threads: int):
    """Dr.Jit's thread pool at ``threads`` for the block (a process-wide setting, restored)."""
    import drjit as dr

    before = dr.thread_count()
    dr.set_thread_count(threads)
    try:
        yield
    finally:
        dr.set_thread_count(before)


def _finish(record: dict, started: float) -> dict:
    return {**record, "finished_at": time.time(), "task_ms": (time.perf_counter() - started) * 1e3}


def reference_task(scene: Scene, *, kind: str, technique, width: int, height: int, spp: int, seed: int,
                   threads: int) -> dict:  # fmt: skip
    """Render one reference image: ``{"rgb": (H, W, 3) float32 linear, "meta": {...}, "machine": {...}}``."""
    started, record = time.perf_counter(), machine_record()
    with drjit_threads(threads):
        t0 = time.perf_counter()
        mi_scene = tm.mitsuba_scene(scene, reference=kind, shading=technique, width_px=width, height_px=height)
        t1 = time.perf_counter()
        rgb = mitsuba_render(mi_scene, spp=spp, seed=seed)
        t2 = time.perf_counter()
    meta = {"variant": tm.plugins.VARIANT, "load_ms": (t1 - t0) * 1e3, "render_cold_ms": (t2 - t1) * 1e3,
            "mitsuba_ms": (t2 - t0) * 1e3}  # fmt: skip
    return {"rgb": rgb, "meta": meta, "machine": _finish(record, started)}


def scanline_task(scene: Scene, references: dict, *, technique: str, settings: dict, width: int, height: int,
                  repeats: int, budget_s: float, threads: int) -> dict:  # fmt: skip
    """Render with the scanline renderer, time it, score it against each reference.

    ``references`` maps a reference kind to its (H, W, 3) linear image. Returns ``{"scores":
    {kind: {score: value}}, "time_ms", "cpu_ms", "machine"}``.
    """
    import scanline

    started, record = time.perf_counter(), machine_record()
    options = scanline.RenderOptions(width_px=width, height_px=height, shading=technique, threads=threads,
                                     **render_options(settings))  # fmt: skip
    t0 = time.perf_counter()
    frame = scanline.render(scene, options)  # the first may compile kernels: not timed
    first_ms = (time.perf_counter() - t0) * 1e3
    best, best_cpu, spent_s, timed_renders = np.inf, np.inf, 0.0, 0
    while timed_renders < repeats and (timed_renders == 0 or spent_s < budget_s):
        t, c0 = time.perf_counter(), time.process_time()
        timed = scanline.render(scene, options)
        cpu_ms = (time.process_time() - c0) * 1e3
        spent_s, timed_renders = spent_s + time.perf_counter() - t, timed_renders + 1
        if timed.timings_ms["total"] < best:
            best, best_cpu = timed.timings_ms["total"], cpu_ms
    scores = {kind: score(frame.rgb, rgb) for kind, rgb in references.items()}
    return {"scores": scores, "time_ms": best, "cpu_ms": best_cpu, "setup_ms": max(0.0, first_ms - best),
            "timed_renders": timed_renders, "machine": _finish(record, started)}  # fmt: skip


def mitsuba_task(scene: Scene, reference_rgb: np.ndarray, *, kind: str, technique, width: int, height: int,
                 spp: int, seed: int, repeats: int, budget_s: float, threads: int) -> dict:  # fmt: skip
    """Render with Mitsuba at ``spp``, time it (load + best warm render), score it against the
    reference. Returns ``{"scores": {kind: {...}}, "time_ms", "cpu_ms", "machine"}``."""
    started, record = time.perf_counter(), machine_record()
    with drjit_threads(threads):
        t0 = time.perf_counter()
        mi_scene = tm.mitsuba_scene(scene, reference=kind, shading=technique, width_px=width, height_px=height)
        load_ms = (time.perf_counter() - t0) * 1e3
        t1 = time.perf_counter()
        rgb = mitsuba_render(mi_scene, spp=spp, seed=seed)  # the first compiles the kernel: not timed
        first_ms = (time.perf_counter() - t1) * 1e3
        best, best_cpu, spent_ms, timed_renders = np.inf, np.inf, 0.0, 0
        while timed_renders < repeats and (timed_renders == 0 or spent_ms < budget_s * 1e3):
            t, c0 = time.perf_counter(), time.process_time()
            mitsuba_render(mi_scene, spp=spp, seed=seed)
            wall, cpu_ms = (time.perf_counter() - t) * 1e3, (time.process_time() - c0) * 1e3
            spent_ms, timed_renders = spent_ms + wall, timed_renders + 1
            if wall < best:
                best, best_cpu = wall, cpu_ms
    return {"scores": {kind: score(rgb, reference_rgb)}, "time_ms": load_ms + best, "cpu_ms": best_cpu,
            "load_ms": load_ms, "setup_ms": load_ms + max(0.0, first_ms - best), "timed_renders": timed_renders,
            "machine": _finish(record, started)}  # fmt: skip


def mitsuba_render(mi_scene, *, spp: int, seed: int) -> np.ndarray:
    """A converted scene rendered at ``spp`` (the stratified sampler's ``k x k`` grid of centred
    samples per pixel, box filter): (H, W, 3) float32 linear RGB, row 0 at the top.

    :func:`crosscheck.to_mitsuba.render` with a sample count: that one renders the reports'
    one centred sample per pixel.
    """
    image = tm.mi().render(mi_scene, spp=spp, seed=seed)
    return np.array(image, dtype=np.float32)[..., :3]


def score(test_linear: np.ndarray, reference_linear: np.ndarray) -> dict:
    """The row's scores of a test image against its reference (:data:`SCORES`)."""
    m = metrics.compare(test_linear, reference_linear).as_dict()
    return {k: m[k] for k in SCORES}
