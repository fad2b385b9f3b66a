"""Mitsuba references, rendered once and cached on disk.

A cache entry is keyed by a SHA-256 of everything that determines the image: the scene's
content (camera, every mesh array, transforms, materials, lights, specular form), the reference
kind, the technique (for ``same-mesh``, whose normals depend on it), the resolution, the
Mitsuba and Dr.Jit versions, the variant, the samples per pixel, the seed, and the source of
the converter and its plugins (so that a change of the translation invalidates the cache).

An entry is two files in the cache folder (:func:`cache_dir`), both written atomically:
``<key>.npy`` (the (H, W, 3) float32 linear image) and ``<key>.json`` (the key's fields, the
image's SHA-256, the timings and the noise floor). An entry whose metadata does not parse,
whose fields differ from the request (stale) or whose image does not match its checksum
(corrupt) is rendered again.

Timings recorded with every reference (milliseconds, wall clock, this machine):
``convert_ms`` (our Python: prepare, triangulate, build meshes), ``load_ms`` (Mitsuba's scene
load: acceleration structure), ``render_cold_ms`` (first render, including any kernel
compilation), ``render_warm_ms`` (the best of :data:`WARM_REPEATS` later renders, kernels
compiled; the first of them, at another seed, gives the noise floor). ``mitsuba_ms`` in the
report is ``load_ms + render_warm_ms``: what a warm Mitsuba needs for the image.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import time
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path

import numpy as np

from scanline.files import write_atomic
from scanline.scene import Scene

from . import locations, metrics
from . import to_mitsuba as tm

SPP = 1
#: Warm renders timed per reference; the best is kept (other processes share the cores).
WARM_REPEATS = 3
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Reference:
    """A reference image and how it was made.

    Attributes
    ----------
    rgb : (H, W, 3) float32, linear RGB
    meta : dict
        ``key``, ``fields`` (what determined it), ``variant``, timings (see the module
        docstring), ``noise_floor`` (metrics of the seed-0 image against the seed-1 image;
        ``deterministic`` true when they are bit-identical), ``cached`` (read from disk).
    """

    rgb: np.ndarray
    meta: dict


def cache_dir() -> Path:
    """The cache folder: ``$CROSSCHECK_CACHE``, else ``scanline-prosim/references`` in the
    user's cache directory (:func:`crosscheck.locations.reference_cache`)."""
    return locations.reference_cache()


def scene_digest(scene: Scene) -> str:
    """SHA-256 of a scene's content (not its path): every array and number the renderers read."""
    h = hashlib.sha256()
    _feed(h, scene.camera)
    for obj in scene.objects:
        _feed(h, obj)
    for light in scene.lights:
        _feed(h, light)
    _feed(h, scene.specular)
    return h.hexdigest()


def _feed(h, value) -> None:
    """Hash a value of the scene's plain data deterministically (arrays by dtype, shape, bytes)."""
    if isinstance(value, np.ndarray):
        h.update(f"nd{value.dtype.str}{value.shape}".encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif is_dataclass(value):
        h.update(type(value).__name__.encode())
        for f in fields(value):
            if f.name in ("path", "name"):
                continue  # where a scene came from, or what an object is called, draws nothing
            h.update(f.name.encode())
            _feed(h, getattr(value, f.name))
    elif isinstance(value, dict):
        for k in sorted(value):
            h.update(str(k).encode())
            _feed(h, value[k])
    elif isinstance(value, list | tuple):
        h.update(b"(")
        for v in value:
            _feed(h, v)
        h.update(b")")
    else:
        h.update(repr(value).encode())


# every source file a reference image depends on beyond the scene's content: the converter,
# the plugins, this module, and the scanline modules the converter builds meshes and lights from
_CONVERTER_SOURCES = (
    "crosscheck/to_mitsuba.py", "crosscheck/plugins.py", "crosscheck/references.py",
    "scanline/primitives.py", "scanline/mesh.py", "scanline/prepare.py", "scanline/triangulate.py",
    "scanline/scene/model.py",
)  # fmt: skip


def converter_digest() -> str:
    """SHA-256 of the converter's source and of the scanline modules it builds on."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent.parent
    for name in _CONVERTER_SOURCES:
        h.update((root / name).read_bytes())
    return h.hexdigest()


def reference_fields(
    scene: Scene, *, reference: str, technique: str | None, width_px: int, height_px: int, seed: int
) -> dict:
    """Everything that determines a reference image, as a JSON-able dict."""
    import drjit
    import mitsuba

    return {
        "schema": SCHEMA_VERSION,
        "scene": scene_digest(scene),
        "reference": reference,
        # the true surface does not depend on the technique being checked
        "technique": technique if reference in tm.SAME_MESH_KINDS else None,
        # the scene's [render] shadows is not scene content the digest reads, but decides this
        "shadows": tm.traces_shadows(scene, reference),
        "specular": scene.specular,
        "width": int(width_px),
        "height": int(height_px),
        "mitsuba": mitsuba.__version__,
        "drjit": drjit.__version__,
        "variant": tm.plugins.VARIANT,
        "spp": SPP,
        "seed": int(seed),
        "converter": converter_digest(),
    }


def key_of(fields_: dict) -> str:
    return hashlib.sha256(json.dumps(fields_, sort_keys=True).encode()).hexdigest()[:32]


def get_reference(
    scene: Scene,
    *,
    reference: str,
    technique: str | None,
    width_px: int | None = None,
    height_px: int | None = None,
    seed: int = 0,
    cache: Path | None = None,
    use_cache: bool = True,
) -> Reference:
    """The reference image of a scene, from the cache when a valid entry exists.

    Parameters
    ----------
    reference : {"same-mesh", "true-surface", "exact-shadows"}
    technique : {"flat", "gouraud", "phong"} or None
        The scanline technique being checked (decides the normals of ``same-mesh`` and
        ``exact-shadows``).
    width_px, height_px : int or None
        Image size (the camera's by default).
    seed : int
        Mitsuba's seed; the noise floor is measured against ``seed + 1``.
    cache : Path or None
        The cache folder (:func:`cache_dir` by default).
    use_cache : bool
        False renders anew (and refreshes the entry).
    """
    width = int(width_px or scene.camera.width_px)
    height = int(height_px or scene.camera.height_px)
    fields_ = reference_fields(
        scene, reference=reference, technique=technique, width_px=width, height_px=height, seed=seed
    )
    key = key_of(fields_)
    folder = Path(cache) if cache is not None else cache_dir()
    if use_cache:
        found = read_entry(folder, key, fields_)
        if found is not None:
            return found
    rgb, meta = render_reference(
        scene, reference=reference, technique=technique, width_px=width, height_px=height, seed=seed
    )
    meta = {"key": key, "fields": fields_, **meta}
    write_entry(folder, key, rgb, meta)
    return Reference(rgb=rgb, meta={**meta, "cached": False})


def render_reference(
    scene: Scene, *, reference: str, technique: str | None, width_px: int, height_px: int, seed: int
) -> tuple[np.ndarray, dict]:
    """Render a reference twice (seeds ``seed`` and ``seed + 1``): the image and its metadata."""
    t0 = time.perf_counter()
    description = tm.scene_dict(scene, reference=reference, shading=technique, width_px=width_px, height_px=height_px)
    t1 = time.perf_counter()
    mi_scene = tm.mi().load_dict(description)
    convert_ms, load_ms = (t1 - t0) * 1e3, (time.perf_counter() - t1) * 1e3
    t2 = time.perf_counter()
    rgb = tm.render(mi_scene, seed=seed)
    t3 = time.perf_counter()
    other = tm.render(mi_scene, seed=seed + 1)
    warm = [(time.perf_counter() - t3) * 1e3]
    for _ in range(WARM_REPEATS - 1):
        t = time.perf_counter()
        tm.render(mi_scene, seed=seed)
        warm.append((time.perf_counter() - t) * 1e3)
    deterministic = bool(np.array_equal(rgb, other))
    # bit-identical images need no scoring: the floor is exact (PSNR inf, every error zero)
    floor = {"psnr_db": math.inf, "max_abs": 0.0} if deterministic else (metrics.compare(other, rgb).as_dict())
    return rgb, {
        "variant": tm.plugins.VARIANT,
        "convert_ms": convert_ms,
        "load_ms": load_ms,
        "render_cold_ms": (t3 - t2) * 1e3,
        "render_warm_ms": min(warm),
        "mitsuba_ms": load_ms + min(warm),
        "noise_floor": {"deterministic": deterministic, **_json_floats(floor)},
    }


def _json_floats(d: dict) -> dict:
    """inf/nan as strings, so the metadata stays strict JSON."""
    out = {}
    for k, v in d.items():
        if isinstance(v, float) and not np.isfinite(v):
            out[k] = str(v)
        else:
            out[k] = v
    return out


def _sha256(rgb: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(rgb, dtype=np.float32).tobytes()).hexdigest()


def read_entry(folder: Path, key: str, fields_: dict) -> Reference | None:
    """A valid cache entry, or None when missing, stale or corrupt (never raises)."""
    meta_path, image_path = folder / f"{key}.json", folder / f"{key}.npy"
    try:
        meta = json.loads(meta_path.read_text())
        if meta.get("fields") != fields_:
            return None  # stale: made from something else
        rgb = np.load(image_path, allow_pickle=False)
        if rgb.shape != (fields_["height"], fields_["width"], 3) or rgb.dtype != np.float32:
            return None
        if _sha256(rgb) != meta.get("sha256"):
            return None  # corrupt: the image is not the one that was written
    except (OSError, ValueError, json.JSONDecodeError, AttributeError, EOFError):
        return None
    return Reference(rgb=rgb, meta={**meta, "cached": True})


def write_entry(folder: Path, key: str, rgb: np.ndarray, meta: dict) -> None:
    """Write an entry atomically: the image first, then the metadata that vouches for it."""
    folder.mkdir(parents=True, exist_ok=True)
    rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    meta = {**meta, "sha256": _sha256(rgb)}
    buffer = io.BytesIO()
    np.save(buffer, rgb, allow_pickle=False)
    write_atomic(folder / f"{key}.npy", buffer.getvalue())
    write_atomic(folder / f"{key}.json", json.dumps(meta, indent=1).encode())
