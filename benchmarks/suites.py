"""The benchmark suites of ``make bench`` (issue 4). Each returns a JSON-ready dict.

Every figure is a median of repeated runs after warm-up; every comparison is a ratio measured
in the same run; peers run in processes of their own (``benchmarks.peers.run_peer``).
The scanline renderer is timed in this process in a frame loop, prepared geometry and output
buffers reused (``render(..., prepared=..., out=...)``: the counterpart of a GPU peer's
uploaded meshes and framebuffer); the time with fresh output buffers and with the prepare
stage is reported beside it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import scanline
from scanline.prepare import prepare_scene
from scanline.scene import Light, parse_scene

ROOT = Path(__file__).resolve().parent.parent
TIMING_SPHERE = ROOT / "scenes" / "thesis" / "timing-sphere.toml"
SPHERE_100K = ROOT / "benchmarks" / "scenes" / "sphere-100k.toml"


def time_scanline(scene, options, *, repeats: int, warmup: int = 3) -> dict:
    """Median per-frame time of the scanline renderer in a frame loop.

    Prepared geometry and the output buffers are reused between frames
    (``render(..., prepared=..., out=...)``), as a GPU peer keeps its uploaded meshes, its
    framebuffer and its readback buffer; ``fresh_buffers_ms`` (new output arrays every frame:
    the first touch of their pages is paid in the frame) and ``total_with_prepare_ms`` (the
    prepare stage too) are reported beside it.
    """
    prepared = prepare_scene(scene, shading=options.shading)
    frame = scanline.render(scene, options, prepared=prepared)
    for _ in range(warmup):
        frame = scanline.render(scene, options, prepared=prepared, out=frame)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        frame = scanline.render(scene, options, prepared=prepared, out=frame)
        times.append(time.perf_counter() - start)
    fresh = []
    for _ in range(max(3, repeats // 4)):
        start = time.perf_counter()
        scanline.render(scene, options, prepared=prepared)
        fresh.append(time.perf_counter() - start)
    start = time.perf_counter()
    scanline.render(scene, options)
    with_prepare = time.perf_counter() - start
    return {
        "median_ms": 1e3 * statistics.median(times),
        "min_ms": 1e3 * min(times),
        "p90_ms": 1e3 * float(np.percentile(times, 90)),
        "fresh_buffers_ms": 1e3 * statistics.median(fresh),
        "total_with_prepare_ms": 1e3 * with_prepare,
        "repeats": repeats,
        "frame": frame,
    }


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR in dB of two linear images clipped to [0, 1] (data range 1)."""
    mse = float(np.mean((np.clip(a, 0, 1) - np.clip(b, 0, 1)) ** 2))
    return math.inf if mse == 0 else 10 * math.log10(1.0 / mse)


# --- suite 2: peers ---------------------------------------------------------------------------


#: Interleaved rounds of each peer-table cell (scanline block, then llvmpipe block): the
#: ratio is reported as the median of the rounds' ratios with its min-max (a noisy machine).
PEER_ROUNDS = 5
#: Faces above which a peer cell times fewer frames per round (a frame is 0.1-0.5 s there).
BIG_MESH_FACES = 200_000


def _million_face_scenes(folder: Path) -> list[Path]:
    """The issue-12 peer scenes, written into ``folder``: the timing sphere as 1000 x 500
    (500 000 quads: llvmpipe draws them as 998 000 triangles), as 1000 x 1000 (1 000 000 faces),
    and a 1000 x 1000-quad height-field terrain (a binary PLY beside its scene file)."""
    base = SPHERE_100K.read_text()
    paths = []
    for name, slices, stacks in (("sphere-998k-triangles", 1000, 500), ("sphere-1m", 1000, 1000)):
        path = folder / f"{name}.toml"
        text = base.replace("slices = 400", f"slices = {slices}").replace("stacks = 250", f"stacks = {stacks}")
        path.write_text(text)
        paths.append(path)
    divisions = 1000
    t = np.linspace(-0.5, 0.5, divisions + 1)
    xs, zs = np.meshgrid(t, t, indexing="ij")
    ys = 0.05 * np.sin(17 * xs) * np.cos(13 * zs)
    points = np.stack([xs.ravel(), ys.ravel(), zs.ravel()], axis=1).astype("<f4")
    n = divisions + 1
    i, k = np.meshgrid(np.arange(divisions), np.arange(divisions), indexing="ij")
    a = (i * n + k).ravel()
    quads = np.stack([a, a + 1, a + n + 1, a + n], axis=1).astype("<i4")
    faces = np.zeros(len(quads), dtype=[("n", "u1"), ("v", "<i4", (4,))])
    faces["n"], faces["v"] = 4, quads
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\nproperty float x\n"
              f"property float y\nproperty float z\nelement face {len(quads)}\n"
              "property list uchar int vertex_indices\nend_header\n")  # fmt: skip
    (folder / "terrain-1m.ply").write_bytes(header.encode() + points.tobytes() + faces.tobytes())
    terrain = base.split("[[objects]]")[0] + (
        '[[objects]]\nname = "terrain"\nmesh = "terrain-1m.ply"\nscale = 2.5\nrotate = [35.0, 0.0, 0.0]\n'
        'shading = "phong"\nmaterial = { ka = [0.2, 0.2, 0.2], kd = [0.7, 0.55, 0.2], ks = [0.5, 0.5, 0.5], '
        "n = 25.0 }\n\n[[lights]]" + base.split("[[lights]]", 1)[1]
    )  # fmt: skip
    (folder / "terrain-1m.toml").write_text(terrain)
    return [*paths, folder / "terrain-1m.toml"]


def peer_cell(path: Path, scene, *, width: int, height: int, shading: str, frames: int, rounds: int,
              image: Path) -> dict:  # fmt: skip
    """One cell of the peer table: ``rounds`` interleaved rounds of the scanline renderer (a
    frame loop of ``frames``) and llvmpipe (a process of its own timing ``frames``), each
    round's ratio of the two medians; the row holds the medians over the rounds, the median
    ratio and its min-max, and the scanline frame's stage timings."""
    from benchmarks.peers import PeerFailed, run_peer

    options = scanline.RenderOptions(width_px=width, height_px=height, shading=shading)
    row = {"scene": path.stem, "faces": scene.face_count, "width": width, "height": height, "shading": shading,
           "rounds": rounds, "frames_per_round": frames}  # fmt: skip
    ours_ms, fresh_ms, peer_ms, ratios = [], [], [], []
    for round_ in range(rounds):
        ours = time_scanline(scene, options, repeats=frames, warmup=3 if round_ == 0 else 1)
        ours_ms.append(ours["median_ms"])
        fresh_ms.append(ours["fresh_buffers_ms"])
        row["scanline_with_prepare_ms"] = ours["total_with_prepare_ms"]
        row["stages_ms"] = {k: round(v, 3) for k, v in ours["frame"].timings_ms.items()}
        try:
            record = run_peer("llvmpipe", str(path), "--width", str(width), "--height", str(height),
                              "--shading", shading, "--repeats", str(frames), "--image", str(image))  # fmt: skip
        except PeerFailed as error:
            row["llvmpipe"] = f"unavailable: {error}"
            rounds = round_ + 1
            break
        peer_ms.append(1e3 * record["frame"]["median_s"])
        ratios.append(ours_ms[-1] / peer_ms[-1])
    row["scanline_ms"] = statistics.median(ours_ms)
    row["scanline_fresh_buffers_ms"] = statistics.median(fresh_ms)
    if ratios:
        row.update(llvmpipe_ms=statistics.median(peer_ms), ratio_scanline_over_llvmpipe=statistics.median(ratios),
                   ratio_min=min(ratios), ratio_max=max(ratios),
                   psnr_db_vs_llvmpipe=psnr(ours["frame"].rgb, np.load(image)))  # fmt: skip
    return row


def peers(*, quick: bool) -> dict:
    """The peer table (every cell: :func:`peer_cell`), the timing sphere against llvmpipe 4x
    MSAA, Mitsuba by spp and pyrender. The full run adds the 3840 x 2160 timing sphere, the
    100k-face sphere and the million-face scenes (:func:`_million_face_scenes`) at 400 x 400
    and 1920 x 1080, and the stage timings of the largest case."""
    from benchmarks.peers import PeerFailed, run_peer

    repeats = 10 if quick else 40
    rounds = 2 if quick else PEER_ROUNDS
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cases = [(TIMING_SPHERE, 400, 400), (TIMING_SPHERE, 1920, 1080)]
        if not quick:
            cases.append((TIMING_SPHERE, 3840, 2160))
            for path in (SPHERE_100K, *_million_face_scenes(Path(tmp))):
                cases += [(path, 400, 400), (path, 1920, 1080)]
        for path, width, height in cases:
            scene = scanline.load_scene(path)
            frames = repeats if scene.face_count < BIG_MESH_FACES else max(5, repeats // 4)
            for shading in ("gouraud", "phong"):
                image = Path(tmp) / f"{path.stem}-{shading}-{width}.npy"
                rows.append(peer_cell(path, scene, width=width, height=height, shading=shading, frames=frames,
                                      rounds=rounds, image=image))  # fmt: skip
        largest = max(rows, key=lambda r: (r["faces"] * r["width"] * r["height"], r["shading"] == "phong"))
        msaa = {}
        try:
            record = run_peer("llvmpipe", str(TIMING_SPHERE), "--shading", "phong", "--msaa", "4",
                              "--repeats", str(repeats))  # fmt: skip
            msaa = {"llvmpipe_msaa4_phong_400_ms": 1e3 * record["frame"]["median_s"],
                    "scanline": "4x4 adaptive against it: the antialias suite"}  # fmt: skip
        except PeerFailed as error:
            msaa = {"llvmpipe": f"unavailable: {error}"}
        mitsuba = {}
        try:
            record = run_peer("mitsuba_peer", str(TIMING_SPHERE), "--spp", "1", "4", "16", "64",
                              "--repeats", "3" if quick else "5")  # fmt: skip
            mitsuba = {spp: 1e3 * v["median_s"] for spp, v in record["frames"].items()}
        except PeerFailed as error:
            mitsuba = {"unavailable": str(error)}
        pyrender = {}
        try:
            record = run_peer("pyrender_peer", str(TIMING_SPHERE), "--repeats", str(repeats))
            pyrender = {"phong_400_ms": 1e3 * record["frame"]["median_s"]}
        except PeerFailed as error:
            pyrender = {"unavailable": str(error)}
    return {"rows": rows, "largest": {k: largest[k] for k in ("scene", "faces", "width", "height", "shading",
                                                               "stages_ms")},
            "msaa": msaa, "mitsuba_ms_by_spp": mitsuba, "pyrender": pyrender}  # fmt: skip


# --- suite 3: run time against error ----------------------------------------------------------


def time_vs_error(*, quick: bool) -> dict:
    """Scanline techniques and Mitsuba sample counts, timed, against one reference image.

    The reference is Mitsuba on the true (analytic) surfaces at 64 stratified samples per pixel:
    what a user would call the right picture. Each scanline technique is one point (time,
    error); Mitsuba on the same mesh at 1, 4, 16, 64 spp are the others.
    """
    from benchmarks.peers import PeerFailed, run_peer

    path = ROOT / "scenes" / "thesis" / "spheres.toml"
    size = 200 if quick else 400
    points = []
    with tempfile.TemporaryDirectory() as tmp:
        try:
            run_peer("mitsuba_peer", str(path), "--width", str(size), "--height", str(size),
                     "--reference", "true-surface", "--spp", "64", "--repeats", "1",
                     "--image-dir", tmp)  # fmt: skip
            reference = np.load(Path(tmp) / "mitsuba_spp64.npy")
        except PeerFailed as error:
            return {"unavailable": str(error)}
        scene = scanline.load_scene(path)
        for shading in ("flat", "gouraud", "phong"):
            options = scanline.RenderOptions(width_px=size, height_px=size, shading=shading)
            ours = time_scanline(scene, options, repeats=10)
            points.append({"renderer": "scanline", "setting": shading, "time_ms": ours["median_ms"],
                           "psnr_db": psnr(ours["frame"].rgb, reference)})  # fmt: skip
        same = Path(tmp) / "same"
        same.mkdir()
        record = run_peer("mitsuba_peer", str(path), "--width", str(size), "--height", str(size),
                          "--spp", "1", "4", "16", "64", "--repeats", "2", "--image-dir", str(same))  # fmt: skip
        for spp, frame in record["frames"].items():
            image = np.load(same / f"mitsuba_spp{spp}.npy")
            points.append({"renderer": "mitsuba same-mesh", "setting": f"{spp} spp",
                           "time_ms": 1e3 * frame["median_s"], "psnr_db": psnr(image, reference)})  # fmt: skip
    return {"scene": path.stem, "size": size, "reference": "mitsuba true-surface 64 spp", "points": points}


# --- suite 4: scaling -------------------------------------------------------------------------


def _sphere_scene(slices: int, stacks: int):
    text = TIMING_SPHERE.read_text().replace("slices = 38", f"slices = {slices}")
    return parse_scene(text.replace("stacks = 20", f"stacks = {stacks}"), source=TIMING_SPHERE)


def _terrain_scene(divisions: int):
    """A height-field terrain of divisions^2 quads seen from above at an angle."""
    text = TIMING_SPHERE.read_text().replace("slices = 38", "slices = 3").replace("stacks = 20", "stacks = 2")
    scene = parse_scene(text, source=TIMING_SPHERE)
    t = np.linspace(-0.5, 0.5, divisions + 1)
    xs, zs = np.meshgrid(t, t, indexing="ij")
    ys = 0.05 * np.sin(17 * xs) * np.cos(13 * zs)
    points = np.stack([xs.ravel(), ys.ravel(), zs.ravel()], axis=1)
    n = divisions + 1
    i, k = np.meshgrid(np.arange(divisions), np.arange(divisions), indexing="ij")
    a = (i * n + k).ravel()
    quads = np.stack([a, a + 1, a + n + 1, a + n], axis=1)
    mesh = scanline.mesh.Mesh(points, np.arange(0, 4 * len(quads) + 1, 4, dtype=np.int64), quads.ravel())
    obj = dataclasses.replace(scene.objects[0], mesh=mesh, name="terrain", primitive=None,
                              world_from_model=np.diag([2.5, 2.5, 2.5, 1.0]) @ _rot_x(35.0))  # fmt: skip
    return dataclasses.replace(scene, objects=(obj,))


def _rot_x(deg: float) -> np.ndarray:
    from scanline.scene import rotation_deg

    return rotation_deg("x", deg)


def _fit_slope(x, y) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def scaling(*, quick: bool) -> dict:
    repeats = 5 if quick else 15
    faces_rows = []
    grids = [(10, 10), (38, 20), (100, 100), (320, 320)] + ([] if quick else [(1000, 1000)])
    for slices, stacks in grids:
        scene = _sphere_scene(slices, stacks)
        result = time_scanline(scene, scanline.RenderOptions(shading="phong", aovs=("coverage",)), repeats=repeats)
        covered = int(np.count_nonzero(result["frame"].aovs["coverage"]))
        faces_rows.append({"mesh": "sphere", "faces": scene.face_count, "ms": result["median_ms"],
                           "covered_px": covered})  # fmt: skip
    for divisions in [30, 100] + ([] if quick else [300, 700]):
        scene = _terrain_scene(divisions)
        result = time_scanline(scene, scanline.RenderOptions(shading="phong", aovs=("coverage",)), repeats=repeats)
        faces_rows.append({"mesh": "terrain", "faces": scene.face_count, "ms": result["median_ms"],
                           "covered_px": int(np.count_nonzero(result["frame"].aovs["coverage"]))})  # fmt: skip
    res_rows = []
    scene = scanline.load_scene(TIMING_SPHERE)
    sizes = [(256, 256), (512, 512), (1024, 1024), (1920, 1080)] + ([] if quick else [(3840, 2160)])
    for width, height in sizes:
        options = scanline.RenderOptions(width_px=width, height_px=height, shading="phong", aovs=("coverage",))
        result = time_scanline(scene, options, repeats=repeats)
        res_rows.append({"width": width, "height": height, "ms": result["median_ms"],
                         "covered_px": int(np.count_nonzero(result["frame"].aovs["coverage"]))})  # fmt: skip
    spheres = [r for r in faces_rows if r["mesh"] == "sphere"]
    return {
        "faces": faces_rows,
        "resolution": res_rows,
        "slope_time_vs_faces_sphere": _fit_slope([r["faces"] for r in spheres], [r["ms"] for r in spheres]),
        "slope_time_vs_pixels": _fit_slope([r["width"] * r["height"] for r in res_rows], [r["ms"] for r in res_rows]),
        "slope_time_vs_covered_pixels": _fit_slope([r["covered_px"] for r in res_rows], [r["ms"] for r in res_rows]),
        "note": "timed with the coverage AOV on (it counts covered pixels); phong shading",
    }


# --- suite 5: cold start ----------------------------------------------------------------------

FIRST_IMAGE = """
import time; start = time.perf_counter()
import scanline
frame = scanline.render(scanline.load_scene({scene!r}))
print((time.perf_counter() - start) * 1e3)
"""


def cold_start(*, quick: bool) -> dict:
    def once(env) -> dict:
        start = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", FIRST_IMAGE.format(scene=str(TIMING_SPHERE))],
                             env=env, capture_output=True, text=True, check=True, cwd=ROOT)  # fmt: skip
        return {"process_ms": 1e3 * (time.perf_counter() - start), "import_to_image_ms": float(out.stdout.split()[-1])}

    def command(env, png: Path) -> float:
        """``scanline render`` of the timing sphere to a 400 x 400 PNG in a fresh process, ms."""
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "scanline", "render", str(TIMING_SPHERE), "-o", str(png)],
                       env=env, capture_output=True, text=True, check=True, cwd=ROOT)  # fmt: skip
        return 1e3 * (time.perf_counter() - start)

    runs = 2 if quick else 5
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        empty = once(env)
        warm = [once(env) for _ in range(runs)]
    with tempfile.TemporaryDirectory() as cache:  # what `make setup` does on a new machine
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "scanline.warmup"], env=env, capture_output=True, text=True,
                       check=True, cwd=ROOT)  # fmt: skip
        warmup_s = time.perf_counter() - start
        after_warmup = once(env)
        cli_ms = [command(env, Path(cache) / "first.png") for _ in range(runs)]
    installed = [once(dict(os.environ)) for _ in range(runs)]
    return {
        "empty_cache": empty,
        "warm_cache_median_process_ms": statistics.median(w["process_ms"] for w in warm),
        "warm_cache_median_import_to_image_ms": statistics.median(w["import_to_image_ms"] for w in warm),
        "package_cache_median_process_ms": statistics.median(w["process_ms"] for w in installed),
        "warmup_s": warmup_s,
        "first_image_after_warmup_process_ms": after_warmup["process_ms"],
        "cli_png_400_warm_median_ms": statistics.median(cli_ms),
        "cli_png_400_warm_ms": cli_ms,
    }


# --- suite 6: feature cost --------------------------------------------------------------------


def feature_cost(*, quick: bool) -> dict:
    """The same opaque scene with a feature present but unused, against without it.

    Interleaved runs (A, B, A, B, ...) so that drift of the machine hits both alike.
    """
    repeats = 20 if quick else 80
    base = scanline.load_scene(TIMING_SPHERE)
    far_spot = Light("spot", np.ones(3), position=np.array([0.0, 50.0, 0.0]),
                     direction=np.array([0.0, 1.0, 0.0]), attenuation=np.array([0.0, 1.0, 0.0]),
                     exponent=2.0, cutoff_deg=10.0)  # fmt: skip
    offscreen = dataclasses.replace(base.objects[0], name="off-screen",
                                    world_from_model=np.array([[1, 0, 0, 40], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]))  # fmt: skip
    cases = {
        "spot that reaches nothing": dataclasses.replace(base, lights=base.lights + (far_spot,)),
        "object outside the view": dataclasses.replace(base, objects=base.objects + (offscreen,)),
    }
    options = scanline.RenderOptions(shading="phong")
    out = {}
    for name, scene in cases.items():
        prepared_a, prepared_b = prepare_scene(base), prepare_scene(scene)
        a, b = [], []
        for _ in range(3):
            scanline.render(base, options, prepared=prepared_a)
            scanline.render(scene, options, prepared=prepared_b)
        for _ in range(repeats):
            start = time.perf_counter()
            scanline.render(base, options, prepared=prepared_a)
            a.append(time.perf_counter() - start)
            start = time.perf_counter()
            scanline.render(scene, options, prepared=prepared_b)
            b.append(time.perf_counter() - start)
        out[name] = {"without_ms": 1e3 * statistics.median(a), "with_ms": 1e3 * statistics.median(b),
                     "cost_percent": 100 * (statistics.median(b) / statistics.median(a) - 1)}  # fmt: skip
    out["compiled out"] = (
        "transparency off, antialias [1, 1] and interpolation 'scanline' run the kernels compiled without "
        "their code (None-typed arguments: docs/design.md), the images bit for bit; shadows land in a later issue"
    )
    return out


# --- memory -----------------------------------------------------------------------------------

PEAK = """
import scanline
frame = scanline.render(scanline.load_scene({scene!r}), scanline.RenderOptions(width_px=7680, height_px=4320))
print(next(line.split()[1] for line in open("/proc/self/status") if line.startswith("VmHWM")))  # KiB, this process only
"""


TRANSPARENCY_SCENE = ROOT / "scenes" / "thesis" / "transparency.toml"


def _peak_mib(scene: Path) -> float:
    out = subprocess.run([sys.executable, "-c", PEAK.format(scene=str(scene))], capture_output=True,
                         text=True, check=True, cwd=ROOT)  # fmt: skip
    return int(out.stdout.split()[-1]) / 1024


def memory(*, quick: bool) -> dict:
    """Peak RSS of a fresh process rendering 7680 x 4320: the opaque timing sphere, and the
    thesis' transparency scene (the layers kernel's per-band pools)."""
    out = {"scene": TIMING_SPHERE.stem, "width": 7680, "height": 4320, "peak_rss_mib": _peak_mib(TIMING_SPHERE),
           "note": "opaque scene"}  # fmt: skip
    if TRANSPARENCY_SCENE.exists():
        out["transparency_scene"] = TRANSPARENCY_SCENE.stem
        out["transparency_peak_rss_mib"] = _peak_mib(TRANSPARENCY_SCENE)
        out["note"] = "opaque scene; the transparency scene beside it"
    return out


# --- transparency ------------------------------------------------------------------------------


def _quad_stack(n_layers: int, *, size_px: int):
    """``n_layers`` transparent squares over half the image (a parallel camera), kt 0.9."""
    from tests.scene_text import camera, light, polygon_object

    view = camera(eye=[0.0, 0.0, 10.0], look_at=[0.0, 0.0, 0.0], projection="parallel", view_height=2.0,
                  width=size_px, height=size_px)  # fmt: skip
    body = "".join(
        polygon_object([[-1.0, -0.5, z], [1.0, -0.5, z], [1.0, 0.5, z], [-1.0, 0.5, z]], [[0, 1, 2, 3]],
                       type="open", shading="flat", material={"ka": 0.5, "kd": 0.0, "ks": 0.0, "kt": 0.9})
        for z in np.linspace(-1.0, 1.0, n_layers)
    )  # fmt: skip
    return scanline.parse_scene(view + body + light("ambient", intensity=1.0))


def transparency(*, quick: bool) -> dict:
    """The layers kernel's cost: the timing sphere made transparent (kt 0.5: every covered pixel
    then has two layers, front and back) against opaque, per shading technique (claim 4's
    measurement, :func:`crosscheck.studies.transparency_overhead`); and a stack of n
    transparent quads over half the image, n = 1..32, whose time must grow linearly in n."""
    from crosscheck.studies import interleaved_best, scanline_timer, transparency_overhead

    rounds = 15 if quick else 60
    size = 400
    overhead = transparency_overhead(scanline.load_scene(TIMING_SPHERE), rounds=rounds, width=size, height=size)
    counts = [1, 2, 4, 8, 16, 32]
    timers = {
        n: scanline_timer(_quad_stack(n, size_px=size), technique="flat", width=size, height=size, threads=1, cpu=True)
        for n in counts
    }
    best = interleaved_best(timers, rounds=rounds)
    stack_ms = [best[n] for n in counts]
    return {
        "timing_sphere_400": overhead,
        "stack": {"size_px": size, "layers": counts, "ms": stack_ms,
                  "slope_log_log": _fit_slope(counts[2:], stack_ms[2:]),
                  "ms_per_layer": float(np.polyfit(counts, stack_ms, 1)[0])},  # fmt: skip
        "note": "one-thread CPU time, best of interleaved renders",
    }


STAR_FIELD = ROOT / "scenes" / "technique" / "concave-star.toml"
INTERPOLATION_MODES = ("scanline", "perspective", "mean-value")


def _star_field(n: int):
    """``n x n`` concave stars (10 corners each) tiling the concave-star scene's view, each with
    the dome normals of that scene's star: a mesh of concave polygons."""
    scene = parse_scene(STAR_FIELD.read_text(), source=STAR_FIELD)
    star = scene.objects[0].mesh
    size = 2.6 / n
    offsets = (np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), axis=-1).reshape(-1, 2) + 0.5) * size
    offsets = np.column_stack([offsets - 1.3, np.zeros(len(offsets))])
    k = len(star.points)
    points = (star.points[None] * (size / 2.6) + offsets[:, None]).reshape(-1, 3)
    mesh = scanline.mesh.Mesh(
        points, np.arange(0, k * n * n + 1, k, dtype=np.int64), np.arange(k * n * n, dtype=np.int64),
        normals=np.tile(star.normals, (n * n, 1)),
    )  # fmt: skip
    obj = dataclasses.replace(scene.objects[0], mesh=mesh, name=f"{n}x{n} stars")
    return dataclasses.replace(scene, objects=(obj,))


def _frame_timer(scene, options):
    """A callable: one frame (prepared geometry and buffers reused), its CPU time in ms."""
    prepared = prepare_scene(scene, shading=options.shading)
    frame = scanline.render(scene, options, prepared=prepared)

    def timer() -> float:
        nonlocal frame
        t0 = time.thread_time()
        frame = scanline.render(scene, options, prepared=prepared, out=frame)
        return (time.thread_time() - t0) * 1e3

    return timer


#: Issue 12's target: the plain API call at most this many times the frame loop's frame.
API_CALL_TARGET = 1.25


def api_call(*, quick: bool) -> dict:
    """Issue 12: the plain API call ``scanline.render(scene, options)`` (no ``prepared``, no ``out``:
    the prepare stage and the plan from their caches, new output arrays) against the frame loop
    (``prepared=`` and ``out=`` reused), the timing sphere at 400 x 400, each shading, on one
    thread and on all; interleaved rounds, the median wall time of each, and their ratio."""
    rounds = 30 if quick else 200
    scene = scanline.load_scene(TIMING_SPHERE)
    out = {"scene": TIMING_SPHERE.stem, "size": [400, 400], "rounds": rounds, "target": f"<= {API_CALL_TARGET:g}",
           "cases": {}}  # fmt: skip
    for threads in (1, None):
        for shading in ("flat", "gouraud", "phong"):
            options = scanline.RenderOptions(width_px=400, height_px=400, shading=shading, threads=threads)
            prepared = prepare_scene(scene, shading=shading)
            frame = scanline.render(scene, options, prepared=prepared)
            scanline.render(scene, options)  # the caches filled
            loop, plain = [], []
            for _ in range(rounds):
                start = time.perf_counter()
                frame = scanline.render(scene, options, prepared=prepared, out=frame)
                loop.append(time.perf_counter() - start)
                start = time.perf_counter()
                scanline.render(scene, options)
                plain.append(time.perf_counter() - start)
            loop_ms, plain_ms = 1e3 * statistics.median(loop), 1e3 * statistics.median(plain)
            out["cases"][f"{shading}, {threads or 'all'} thread{'s' if threads != 1 else ''}"] = {
                "frame_loop_ms": loop_ms, "plain_call_ms": plain_ms, "ratio": plain_ms / loop_ms,
                "met": plain_ms / loop_ms <= API_CALL_TARGET,
            }  # fmt: skip
    return out


def interpolation(*, quick: bool) -> dict:
    """Issue 13: the cost of ``perspective`` and ``mean-value`` against ``scanline`` (the thesis'),
    side by side: the timing sphere (quads, 400 x 400) and a field of concave stars, Gouraud and
    Phong, one thread, a frame loop; best of interleaved rounds, CPU time."""
    from crosscheck.studies import interleaved_best

    rounds = 10 if quick else 40
    size = 400
    cases = {"timing sphere": scanline.load_scene(TIMING_SPHERE), "star field 12x12": _star_field(12)}
    out = {"size_px": size, "rounds": rounds, "cases": {}}
    for name, scene in cases.items():
        for technique in ("gouraud", "phong"):
            timers = {
                mode: _frame_timer(scene, scanline.RenderOptions(
                    width_px=size, height_px=size, shading=technique, interpolation=mode, threads=1))
                for mode in INTERPOLATION_MODES
            }  # fmt: skip
            best = interleaved_best(timers, rounds=rounds)
            out["cases"][f"{name} {technique}"] = {
                "faces": scene.face_count, "ms": best,
                "ratio": {m: best[m] / best["scanline"] for m in INTERPOLATION_MODES},
            }  # fmt: skip
    out["note"] = "one-thread CPU time per frame (prepared geometry and buffers reused), best of interleaved rounds"
    return out


AA_SETTINGS = ((2, 2), (4, 4), (8, 8))
#: Full supersamples beyond this many pixels are not timed (8x8 of 1920 x 1080 is 133 Mpx).
SUPERSAMPLE_MAX_PIXELS = 40_000_000

AA_PEAK = """
import scanline
options = scanline.RenderOptions(width_px=7680, height_px=4320, shading="phong", antialias=(8, 8))
frame = scanline.render(scanline.load_scene({scene!r}), options)
print(next(line.split()[1] for line in open("/proc/self/status") if line.startswith("VmHWM")))  # KiB, this process only
"""


def box_downsample(rgb: np.ndarray, m: int, n: int) -> np.ndarray:
    """An (n H, m W, 3) image box-filtered to (H, W, 3): the mean of each n x m block."""
    h, w = rgb.shape[0] // n, rgb.shape[1] // m
    return rgb.reshape(h, n, w, m, 3).mean(axis=(1, 3), dtype=np.float32)


def _supersample_timer(scene, *, width: int, height: int, m: int, n: int):
    """A callable: one one-thread frame at m W x n H without antialiasing, box-downsampled; its
    CPU time in ms (the downsampling included); and a one-element list holding the last image."""
    options = scanline.RenderOptions(width_px=m * width, height_px=n * height, shading="phong", threads=1,
                                     antialias=(1, 1))  # fmt: skip
    prepared = prepare_scene(scene, shading="phong")
    frame = scanline.render(scene, options, prepared=prepared)
    image = [box_downsample(frame.rgb, m, n)]

    def timer() -> float:
        nonlocal frame
        t0 = time.thread_time()
        frame = scanline.render(scene, options, prepared=prepared, out=frame)
        image[0] = box_downsample(frame.rgb, m, n)
        return (time.thread_time() - t0) * 1e3

    return timer, image


def antialias(*, quick: bool) -> dict:
    """Issue 10: adaptive m x n antialiasing against no antialiasing, against a full supersample
    of the same kernel (m W x n H, antialiasing off, box-downsampled) and against llvmpipe's 4x
    MSAA, on the timing sphere (Phong) at 400 x 400 and 1920 x 1080. One thread; the scanline
    cases timed side by side, best of interleaved rounds (CPU time), llvmpipe's median frame in a
    process of its own. At 400 x 400 the edge-pixel error of 4x4 and of 4x MSAA against the
    area-coverage reference (:mod:`crosscheck.antialias`), and the peak memory of an 8x8 render
    at 7680 x 4320 in a fresh process."""
    from benchmarks.peers import PeerFailed, run_peer
    from crosscheck.studies import interleaved_best

    rounds = 5 if quick else 20
    scene = scanline.load_scene(TIMING_SPHERE)
    out = {"scene": TIMING_SPHERE.stem, "shading": "phong", "rounds": rounds, "cases": {}}
    for width, height in ((400, 400), (1920, 1080)):
        timers, images = {}, {}
        timers["no antialiasing"] = _frame_timer(scene, scanline.RenderOptions(
            width_px=width, height_px=height, shading="phong", threads=1, antialias=(1, 1)))  # fmt: skip
        for m, n in AA_SETTINGS:
            options = scanline.RenderOptions(width_px=width, height_px=height, shading="phong", threads=1,
                                             antialias=(m, n))  # fmt: skip
            timers[f"{m}x{n} adaptive"] = _frame_timer(scene, options)
            if m * n * width * height <= SUPERSAMPLE_MAX_PIXELS:
                timers[f"{m}x{n} supersample"], images[f"{m}x{n} supersample"] = _supersample_timer(
                    scene, width=width, height=height, m=m, n=n
                )
        best = interleaved_best(timers, rounds=rounds)
        case = {"ms": best, "ratio_to_aliased": {k: v / best["no antialiasing"] for k, v in best.items()}}
        adaptive = scanline.render(scene, scanline.RenderOptions(width_px=width, height_px=height, shading="phong",
                                                                 antialias=(4, 4)))  # fmt: skip
        if "4x4 supersample" in images:
            difference = np.abs(adaptive.rgb - images["4x4 supersample"][0])
            case["adaptive_vs_supersample_4x4_max_abs"] = float(difference.max())
        case["not_timed"] = [f"{m}x{n} supersample ({m * n * width * height / 1e6:.0f} Mpx)" for m, n in AA_SETTINGS
                             if m * n * width * height > SUPERSAMPLE_MAX_PIXELS]  # fmt: skip
        for samples in (0, 4):
            try:
                record = run_peer("llvmpipe", str(TIMING_SPHERE), "--width", str(width), "--height", str(height),
                                  "--shading", "phong", "--msaa", str(samples), "--threads", "1",
                                  "--repeats", "10" if quick else "40")  # fmt: skip
                case[f"llvmpipe_msaa{samples}_ms"] = 1e3 * record["frame"]["median_s"]
            except PeerFailed as error:
                case[f"llvmpipe_msaa{samples}"] = f"unavailable: {error}"
        out["cases"][f"{width}x{height}"] = case
    out["error_400"] = _antialias_error(scene)
    try:
        done = subprocess.run([sys.executable, "-c", AA_PEAK.format(scene=str(TIMING_SPHERE))], capture_output=True,
                              text=True, check=True, cwd=ROOT)  # fmt: skip
        out["peak_rss_8x8_7680x4320_mib"] = round(int(done.stdout.split()[-1]) / 1024, 1)
    except subprocess.CalledProcessError as error:
        out["peak_rss_8x8_7680x4320_mib"] = f"failed: {error.stderr.strip().splitlines()[-1:]}"
    out["targets"] = antialias_targets(out)
    out["note"] = (
        "one-thread CPU time per frame (prepared geometry and buffers reused), best of interleaved rounds; a "
        "supersample's time includes its box downsampling; llvmpipe: median frame, one rasteriser thread"
    )
    return out


#: Issue 10's targets: 4x4 adaptive at most this many times the aliased render ...
AA_COST_TARGET = 2.5
#: ... and a render of 7680 x 4320 at 8x8 under this peak (MiB).
AA_PEAK_TARGET_MIB = 2048


def antialias_targets(out: dict) -> dict:
    """Issue 10's benchmark targets, each ``{"measured", "target", "met"}`` (absent where not measured)."""
    targets = {}
    for size, case in out["cases"].items():
        ratio = case["ratio_to_aliased"]["4x4 adaptive"]
        targets[f"4x4 adaptive / aliased, {size}"] = {"measured": ratio, "target": f"<= {AA_COST_TARGET:g}",
                                                      "met": ratio <= AA_COST_TARGET}  # fmt: skip
        if "llvmpipe_msaa4_ms" in case:
            ours, msaa = case["ms"]["4x4 adaptive"], case["llvmpipe_msaa4_ms"]
            targets[f"4x4 adaptive ms / llvmpipe 4x MSAA ms, {size}"] = {
                "measured": ours / msaa, "target": "<= 1", "met": ours <= msaa}  # fmt: skip
    e = out.get("error_400", {})
    if "scanline 4x4" in e and "llvmpipe 4x MSAA" in e:
        ours, msaa = e["scanline 4x4"]["edge_psnr_db"], e["llvmpipe 4x MSAA"]["edge_psnr_db"]
        targets["edge PSNR 4x4 adaptive - 4x MSAA (dB), 400x400"] = {"measured": ours - msaa, "target": "> 0",
                                                                     "met": ours > msaa}  # fmt: skip
    peak = out.get("peak_rss_8x8_7680x4320_mib")
    if isinstance(peak, float):
        targets["peak RSS MiB, 8x8 at 7680x4320"] = {"measured": peak, "target": f"< {AA_PEAK_TARGET_MIB}",
                                                     "met": peak < AA_PEAK_TARGET_MIB}  # fmt: skip
    return targets


def _antialias_error(scene) -> dict:
    """Edge-pixel and whole-image LDR PSNR at 400 x 400 of no antialiasing, 4x4 adaptive and
    llvmpipe 4x MSAA against the area-coverage reference (from the user's reference cache)."""
    from benchmarks.peers import PeerFailed, run_peer
    from crosscheck import antialias as aa
    from crosscheck import metrics

    size = 400
    with tempfile.TemporaryDirectory() as tmp:
        reference = aa.area_coverage(scene, width_px=size, height_px=size)
        edges = aa.edge_mask(aa.fine_aovs(scene, width_px=size, height_px=size)["object"], aa.GRID)
        images = {
            f"scanline {m}x{n}": scanline.render(scene, scanline.RenderOptions(
                width_px=size, height_px=size, shading="phong", antialias=(m, n))).rgb
            for m, n in ((1, 1), (4, 4))
        }  # fmt: skip
        for samples in (0, 4):
            image = Path(tmp) / f"msaa{samples}.npy"
            try:
                run_peer("llvmpipe", str(TIMING_SPHERE), "--width", str(size), "--height", str(size), "--shading",
                         "phong", "--msaa", str(samples), "--repeats", "1", "--image", str(image))  # fmt: skip
                images[f"llvmpipe {samples}x MSAA" if samples else "llvmpipe no MSAA"] = np.load(image)
            except PeerFailed:
                pass  # its timing case records why
    out = {"edge_pixels": int(np.count_nonzero(edges)), "grid": aa.GRID}
    for name, rgb in images.items():
        out[name] = {"edge_psnr_db": metrics.masked_psnr(rgb, reference.rgb, edges)[0],
                     "psnr_db": metrics.masked_psnr(rgb, reference.rgb, np.ones_like(edges))[0]}  # fmt: skip
    return out


def main_json(result: dict, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2, default=str))
    tmp.replace(path)


_ = resource  # used in the PEAK child
