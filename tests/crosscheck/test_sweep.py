"""``crosscheck sweep`` (crosscheck/sweep/): the same numbers in-process and on a two-worker
LocalCluster on loopback, resume after an interruption, a worker killed mid-sweep, bad sweep
files (one line, exit 2, nothing written), and the report's analysis (Pareto front, equal-error
interpolation, shared-machine counts, the wall-time simulation) on hand-made rows.

The sweep is ``sweeps/quick-example.toml --quick``: one scene, images of 12 and 24 pixels,
Mitsuba at 1 and 4 spp against 16 spp. Every cluster here binds to 127.0.0.1, is bounded by
timeouts and is closed by its fixture or its own ``with``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from crosscheck_testing import ROOT

from crosscheck.cli import main
from crosscheck.sweep import RESULTS, run_sweep
from crosscheck.sweep.output import equal_error_time, pareto_front, shared_counts
from crosscheck.sweep.simulate import makespan, sweep_graph
from tests.conftest import unavailable

EXAMPLE = ROOT / "sweeps" / "quick-example.toml"
ROW_KEYS = {"scene", "technique", "settings", "reference", "spp", "psnr_db", "ssim", "flip_ldr", "time_ms",
            "host", "cpu_count", "load_1m", "worker"}  # fmt: skip
SCORES = ("psnr_db", "ssim", "flip_ldr", "max_abs", "frac_over_1_255")
#: Seconds any one sweep of these tests may take (a 2-core machine shared with other work).
BOUND_S = 240


def semantic(rows: list[dict]) -> dict:
    """Rows by what they measure (not by id: the id holds the converter's digest, which another
    engineer's edit of the scanline sources may change between two runs of the session)."""
    out = {}
    for r in rows:
        key = (r["renderer"], r["scene"], r["technique"], json.dumps(r["settings"], sort_keys=True),
               r["reference"], r["spp"], r["width"], r["height"])  # fmt: skip
        assert key not in out, f"row recorded twice: {key}"
        out[key] = {k: r[k] for k in SCORES}
    return out


def read(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A reference cache of this module's own (the client's; workers never see it)."""
    return tmp_path_factory.mktemp("sweep-refs")


@pytest.fixture(scope="module")
def in_process(mitsuba, cache, tmp_path_factory) -> list[dict]:
    """The example sweep run in-process: the numbers every other run must give."""
    out = tmp_path_factory.mktemp("sweep") / "in-process"
    run = run_sweep(EXAMPLE, out=out, quick=True, cache=cache, progress=False)
    assert run.mode.startswith("in-process")
    assert len(read(out / "references.jsonl")) == len(run.plan.references) == 6  # each rendered once
    return read(out / RESULTS)


@pytest.fixture(scope="module")
def cluster():
    """A two-worker LocalCluster on 127.0.0.1 and a client of it, closed at the end."""
    try:
        from distributed import Client
    except ImportError as error:
        unavailable(f"dask.distributed is not installed ({error}): it is in the crosscheck extra")
    from crosscheck.sweep import local_cluster

    cluster = local_cluster(2, timeout=60)
    client = Client(cluster, timeout=60)
    try:
        client.wait_for_workers(2, timeout=60)
        yield cluster, client
    finally:
        client.close(timeout=30)
        cluster.close(timeout=30)


def test_in_process_rows_hold_the_schema_and_the_report_is_written(in_process):
    # 2 techniques x 2 sizes scanline tasks, 2 kinds each; 6 references x 2 spp Mitsuba rows
    assert len(in_process) == 2 * 2 * 2 + 6 * 2
    for row in in_process:
        assert ROW_KEYS <= row.keys()
        assert row["worker"] == "in-process"
        assert row["reference_spp"] == 16
        assert 0 < row["ssim"] <= 1 and row["flip_ldr"] >= 0 and row["time_ms"] > 0
        assert 1 <= row["timed_renders"] <= row["repeats"]
    mitsuba_rows = [r for r in in_process if r["renderer"] == "mitsuba"]
    assert {r["spp"] for r in mitsuba_rows} == {1, 4}
    # more samples, closer to the 16-spp reference: Mitsuba's curve falls as it should
    for r in mitsuba_rows:
        if r["spp"] == 4:
            one = next(m for m in mitsuba_rows if m["reference_key"] == r["reference_key"] and m["spp"] == 1)
            assert r["psnr_db"] > one["psnr_db"]


@pytest.mark.slow
def test_cli_two_workers_give_the_in_process_numbers(in_process, tmp_path):
    out = tmp_path / "two"
    env = {**os.environ, "CROSSCHECK_CACHE": str(tmp_path / "empty-cache")}  # the workers render every reference
    process = subprocess.Popen(
        [sys.executable, "-m", "crosscheck.cli", "sweep", str(EXAMPLE), "--quick", "-o", str(out), "--workers", "2",
         "-q"], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        stdout, stderr = process.communicate(timeout=BOUND_S)
    finally:
        if process.poll() is None:  # past the bound: the command and its worker processes go
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 0, stderr
    assert "Dask dashboard at http://127.0.0.1:" in stderr
    rows = read(out / RESULTS)
    assert semantic(rows) == semantic(in_process)
    # each reference rendered once on the cluster, and shared by the 2 to 4 rows that need it
    references = read(out / "references.jsonl")
    assert len(references) == len({r["id"] for r in references}) == 6
    assert {r["reference_key"] for r in rows} == {r["id"] for r in references}
    assert len(list((tmp_path / "empty-cache").glob("*.npy"))) == 6  # the client wrote them into its cache
    assert len({r["worker"] for r in rows}) == 2  # both workers took tasks
    assert all(r["worker"].startswith("tcp://127.0.0.1:") for r in rows)
    html = (out / "index.html").read_text()
    assert "Pareto front" in html and "Time ratio at equal error" in html and "data:image/png;base64," in html
    summary = (out / "summary.md").read_text()
    assert "tasks on host" in summary
    assert "at most 2 tasks at once" in summary and "simulated" in summary and "64 workers" in summary


def test_resume_after_an_interruption_finishes_with_the_same_numbers(in_process, cache, tmp_path, monkeypatch,
                                                                      capsys):  # fmt: skip
    from crosscheck.sweep import execute

    out = tmp_path / "resumed"
    append = execute.ResultLog.append
    calls = {"n": 0}

    def append_then_interrupt(self, rows):
        append(self, rows)
        if self.path.name == RESULTS:
            calls["n"] += len(rows)
            if calls["n"] >= 5:
                raise KeyboardInterrupt  # Ctrl-C right after the task that wrote the fifth row

    monkeypatch.setenv("CROSSCHECK_CACHE", str(cache))
    monkeypatch.setattr(execute.ResultLog, "append", append_then_interrupt)
    assert main(["sweep", str(EXAMPLE), "--quick", "-o", str(out), "-q"]) == 130
    err = capsys.readouterr().err
    first = read(out / RESULTS)
    assert len(first) == calls["n"] < len(in_process)
    assert f"interrupted: {len(first)} rows kept in {out / RESULTS}" in err and "--resume" in err
    # without --resume the folder's rows are not overwritten
    monkeypatch.setattr(execute.ResultLog, "append", append)
    assert main(["sweep", str(EXAMPLE), "--quick", "-o", str(out), "-q"]) == 2
    assert "pass --resume" in capsys.readouterr().err
    assert main(["sweep", str(EXAMPLE), "--quick", "-o", str(out), "-q", "--resume"]) == 0
    assert "already done" in capsys.readouterr().out
    rows = read(out / RESULTS)
    assert rows[: len(first)] == first  # kept as they were
    assert semantic(rows) == semantic(in_process)  # every row once, the same numbers


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_still_gives_the_same_numbers(in_process, cache, cluster, tmp_path):
    _, client = cluster
    out = tmp_path / "killed"
    address = client.scheduler.address
    outcome: dict = {}

    def sweep():
        try:
            outcome["run"] = run_sweep(EXAMPLE, out=out, quick=True, scheduler=address, cache=cache, progress=False)
        except BaseException as error:  # reported by the test thread
            outcome["error"] = error

    pids = client.run(os.getpid)  # worker address -> its process id
    thread = threading.Thread(target=sweep, daemon=True)
    thread.start()
    deadline = time.monotonic() + BOUND_S
    # mid-sweep: some rows written, a task in flight
    while not ((out / RESULTS).exists() and any(client.processing().values())):
        assert time.monotonic() < deadline and thread.is_alive(), "the sweep ended or stalled before the kill"
        time.sleep(0.01)
    busy = next(w for w, tasks in client.processing().items() if tasks)
    os.kill(pids[busy], signal.SIGKILL)  # the worker dies holding a task; its nanny starts another
    killed_at = len(read(out / RESULTS))
    thread.join(timeout=BOUND_S)
    assert not thread.is_alive(), "the sweep did not finish after a worker was killed"
    assert "error" not in outcome, outcome.get("error")
    rows = read(out / RESULTS)
    assert killed_at < len(rows)  # the kill came before the end
    assert semantic(rows) == semantic(in_process)


@pytest.mark.parametrize(
    ("text", "key", "needle"),
    [
        ("scenes = [", "", "expected valid TOML"),
        ('spp = [1]', "scenes", "required key missing"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [1, 3]', "spp[1]", "expected samples per pixel in 1, 4"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [1, 1024]', "spp", "below reference_spp (1024)"),
        ('scenes = ["nowhere/*.toml"]\nspp = [1]', "scenes[0]", "expected scene files, none match"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [1]\ntechniques = ["toon"]', "techniques[0]", "flat"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [1]\nbogus = 1', "bogus", "unknown key"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [1]\n[settings]\nscale = [0, 1]', "settings.scale[0]",
         "expected a number in (0, 1]"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [1]\n[settings]\nshading = ["flat"]', "settings.shading",
         "expected a setting axis among"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [1]\n[settings]\ntransparency = ["maybe"]',
         "settings.transparency[0]", "expected on or off"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [4, 4]', "spp", "expected distinct values"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [1]\n[timing]\nrepeats = 0', "timing.repeats",
         "greater than or equal to 1"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [1]\n[timing]\nbudget_s = 0', "timing.budget_s",
         "greater than 0"),
        ('scenes = ["../scenes/thesis/spheres.toml"]\nspp = [1]\n[timing]\nbudget_s = nan', "timing.budget_s",
         "finite number"),
    ],
)  # fmt: skip
def test_a_bad_sweep_file_is_one_line_and_exit_2_and_writes_nothing(text, key, needle, tmp_path, capsys):
    folder = tmp_path / "sweeps"
    folder.mkdir()
    (tmp_path / "scenes").symlink_to(ROOT / "scenes")
    bad = folder / "bad.toml"
    bad.write_text(text)
    out = tmp_path / "out"
    assert main(["sweep", str(bad), "-o", str(out), "-q"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    where = f"{bad}: {key}: " if key else f"{bad}: "
    assert lines[0].startswith(f"crosscheck: error: {where}") and needle in lines[0], lines[0]
    assert not out.exists()


@pytest.mark.parametrize("renderer", ["scanline", "mitsuba"])
def test_the_time_budget_ends_the_timed_renders_early_but_never_before_one(mitsuba, renderer):
    from crosscheck.sweep.tasks import mitsuba_task, scanline_task
    from scanline.scene import load_scene

    scene = load_scene(ROOT / "scenes" / "thesis" / "spheres.toml")
    common = {"technique": "phong", "width": 16, "height": 16, "repeats": 4, "threads": 1}
    reference = np.full((16, 16, 3), 0.25, np.float32)

    def timed(budget_s: float) -> int:
        if renderer == "scanline":
            result = scanline_task(scene, {"same-mesh": reference}, settings={}, budget_s=budget_s, **common)
        else:
            result = mitsuba_task(scene, reference, kind="same-mesh", spp=1, seed=0, budget_s=budget_s, **common)
        assert result["time_ms"] > 0
        return result["timed_renders"]

    assert timed(1e-9) == 1  # the first timed render exceeds any budget: it is the only one
    assert timed(3600.0) == 4  # an ample budget: every repeat


def test_missing_sweep_file_and_exclusive_options(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "none.toml")]) == 2
    assert "none.toml: sweep file not found" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        main(["sweep", str(EXAMPLE), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"])
    assert stop.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_an_unreachable_scheduler_is_one_line(mitsuba, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("crosscheck.sweep.CONNECT_TIMEOUT_S", 2)
    assert (
        main(["sweep", str(EXAMPLE), "--quick", "-o", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9", "-q"])
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--scheduler: expected a reachable Dask scheduler at 'tcp://127.0.0.1:9'" in err[0]


# --- the analysis, on hand-made rows ------------------------------------------------------------------


def test_pareto_front_keeps_only_undominated_points():
    points = [(1.0, 30.0), (2.0, 29.0), (2.0, 35.0), (10.0, 40.0), (20.0, 39.0)]
    assert pareto_front(points, higher_is_better=True) == [0, 2, 3]
    flip = [(1.0, 0.1), (2.0, 0.2), (3.0, 0.05)]
    assert pareto_front(flip, higher_is_better=False) == [0, 2]


def test_equal_error_time_interpolates_log_time_and_bounds_the_ends():
    curve = [(1, 10.0, 30.0), (4, 40.0, 36.0), (16, 160.0, 42.0)]
    t, how = equal_error_time(curve, 33.0, higher_is_better=True)
    assert how == "=" and t == pytest.approx(20.0)  # halfway in PSNR: the geometric mean of 10 and 40
    assert equal_error_time(curve, 25.0, higher_is_better=True) == (10.0, "<")
    assert equal_error_time(curve, 50.0, higher_is_better=True) == (160.0, ">")
    flip = [(1, 10.0, 0.2), (4, 40.0, 0.1)]
    assert equal_error_time(flip, 0.15, higher_is_better=False) == (pytest.approx(20.0), "=")


def test_shared_counts_are_the_most_tasks_at_once_on_a_host():
    def row(i, host, start, end):
        return {"id": str(i), "host": host, "pid": i, "started_at": start, "finished_at": end}

    rows = [row(1, "a", 0, 10), row(2, "a", 1, 3), row(3, "a", 5, 6), row(4, "b", 0, 10), row(5, "a", 11, 12)]
    counts = shared_counts(rows, [])
    assert counts == {"1": 2, "2": 2, "3": 2, "4": 1, "5": 1}


def test_makespan_follows_dependencies_and_workers():
    durations = {"r": 4.0, "a": 2.0, "b": 2.0, "c": 2.0}
    deps = {"a": ("r",), "b": ("r",), "c": ()}
    order = ["r", "a", "b", "c"]
    assert makespan(durations, deps, order, workers=1) == 10.0
    assert makespan(durations, deps, order, workers=2) == 6.0  # r | c, then a | b
    assert makespan(durations, deps, order, workers=64) == 6.0  # bound by the chain r -> a


def test_sweep_graph_scales_all_but_the_setup(in_process, cache, tmp_path):
    refs_rows = []
    rows = [r for r in in_process if r["renderer"] == "mitsuba"][:1]
    durations, deps, order = sweep_graph(rows, refs_rows, pixel_ratio=lambda r: 4.0)
    (only,) = durations.values()
    r = rows[0]
    assert r["load_ms"] <= r["setup_ms"] < r["task_ms"]
    assert only == pytest.approx(r["setup_ms"] + 4.0 * (r["task_ms"] - r["setup_ms"]))
    assert deps[order[0]] == (r["reference_key"],)


def test_the_simulated_order_is_the_runners_priority_largest_work_first():
    def row(rid, renderer, spp, side, started):
        return {"id": rid, "renderer": renderer, "spp": spp, "width": side, "height": side, "pid": 1,
                "started_at": started, "task_ms": 10.0, "setup_ms": 0.0, "reference_key": "ref"}  # fmt: skip

    references = [{"id": "ref", "task_ms": 50.0, "load_ms": 0.0, "width": 8, "height": 8, "spp": 16}]
    rows = [
        row("scan", "scanline", None, 64, 1.0),
        row("m1", "mitsuba", 1, 32, 2.0),
        row("m64", "mitsuba", 64, 16, 3.0),
    ]
    _, deps, order = sweep_graph(rows, references)
    # work in samples: m64 16*16*128, scan 64*64*2, m1 32*32*2, the reference 8*8*16
    assert order == ["m64", "scan", "m1", "ref"]
    assert deps["m64"] == ("ref",)


def test_the_committed_json_schema_is_current():
    from crosscheck.sweep import schema

    assert schema.main(["--check"]) == 0, "run python -m crosscheck.sweep.schema"


def test_every_shipped_sweep_file_loads(mitsuba):
    from crosscheck.sweep.spec import load_sweep

    for path in sorted((ROOT / "sweeps").glob("*.toml")):
        for quick in (False, True):
            sweep = load_sweep(path, quick=quick)
            assert sweep.scenes and sweep.settings
    thesis = load_sweep(ROOT / "sweeps" / "thesis.toml")
    assert set(thesis.scenes) == {f"thesis/{p.stem}" for p in (ROOT / "scenes" / "thesis").glob("*.toml")}
    assert thesis.spp == (1, 4, 16, 64, 256) and len(thesis.settings) == 3


def test_a_shadowed_scene_is_scored_where_the_reference_traces_shadows(mitsuba):
    from crosscheck.sweep.spec import load_sweep
    from crosscheck.sweep.tasks import make_plan
    from scanline.scene import load_scene

    sweep = load_sweep(ROOT / "sweeps" / "thesis.toml", quick=True)
    scenes = {
        sid: load_scene(p) for sid, p in sweep.scenes.items() if sid in ("thesis/shadow-polygon", "thesis/spheres")
    }
    plan = make_plan(sweep, scenes)
    kinds = {(ref.scene, ref.kind) for ref in plan.references.values()}
    assert ("thesis/shadow-polygon", "exact-shadows") in kinds and ("thesis/spheres", "same-mesh") in kinds
    assert not {("thesis/shadow-polygon", "same-mesh"), ("thesis/spheres", "exact-shadows")} & kinds
    assert any("thesis/shadow-polygon: exact-shadows in place of same-mesh" in n for n in plan.notes)


def test_two_alike_scenes_keep_their_own_rows_and_share_their_references(mitsuba):
    # thesis/spheres-aa is thesis/spheres with [render] antialias = [4, 4]: the same references,
    # other scanline renders; once they shared row ids, and the antialiased rows were dropped
    from crosscheck.sweep.spec import load_sweep
    from crosscheck.sweep.tasks import make_plan
    from scanline.scene import load_scene

    sweep = load_sweep(ROOT / "sweeps" / "thesis.toml", quick=True)
    scenes = {sid: load_scene(p) for sid, p in sweep.scenes.items() if sid in ("thesis/spheres", "thesis/spheres-aa")}
    plan = make_plan(sweep, scenes)
    row_ids = [rid for job in plan.jobs for rid in job.rows]
    assert len(row_ids) == len(set(row_ids))
    by_scene = {sid: [j for j in plan.jobs if j.scene == sid] for sid in scenes}
    assert len(by_scene["thesis/spheres"]) == len(by_scene["thesis/spheres-aa"]) > 0
    for renderer in ("scanline", "mitsuba"):
        a = {(j.technique, j.width, j.spp, j.references) for j in by_scene["thesis/spheres"] if j.renderer == renderer}
        b = {
            (j.technique, j.width, j.spp, j.references) for j in by_scene["thesis/spheres-aa"] if j.renderer == renderer
        }
        assert a == b and a  # the same references, each scene its own rows
    assert len(plan.references) == len({key for job in plan.jobs for _, key in job.references})


def test_a_worker_with_other_software_is_refused(mitsuba):
    from crosscheck.sweep.execute import check_workers, worker_software
    from scanline.errors import InputError

    class Cluster:  # what Client.run returns: worker address -> the function's result there
        def __init__(self, answer):
            self.answer = answer

        def run(self, fn):
            return {"tcp://127.0.0.1:1": self.answer}

    mine = worker_software()
    check_workers(Cluster(mine))  # the same software: accepted
    with pytest.raises(InputError, match=r"--scheduler: .*worker tcp://127.0.0.1:1 has mitsuba 0.0.1 \(client "):
        check_workers(Cluster({**mine, "mitsuba": "0.0.1"}))

    class Bare:  # a worker that cannot import the project
        def run(self, fn):
            raise ModuleNotFoundError("No module named 'crosscheck'")

    with pytest.raises(InputError, match=r"expected workers with this project .*No module named 'crosscheck'"):
        check_workers(Bare())
