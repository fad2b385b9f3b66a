"""Claim 5: linear and Kay-Greenberg transparency against a physical reference.

The physical reference (``thesis_physical``, :mod:`crosscheck.plugins`) renders every closed
transparent object as an index-matched shell (no refraction, no reflection at its boundary)
filled with a homogeneous medium of absorption :data:`GLASS_SIGMA` that glows with the
object's ambient colour ``S = ka * Ia``. Along a pixel's ray through the medium, a path
length ``L`` gives, per RGB channel, ``I = (1 - exp(-sigma L)) S + exp(-sigma L) I_behind``
(Beer-Lambert): the glass is darker where the ray crosses more of it. The geometry is the
scanline renderer's own polygons (``same-mesh``), so the outline and the opaque surfaces are
the same in both images and the comparison measures the transparency model only.

Two kinds of glass object (``wall``):

- ``"hollow"`` (the verdict's): a vessel, the medium between the object's surface and the same
  surface scaled by ``1 - WALL`` about the object's centre (turned inside out, so that the
  medium lies outside it). A ray crosses the wall twice, each time along about
  ``thickness / |cos|`` of it: thickest at the silhouette. This is the object Kay and
  Greenberg model, and the thesis' own example [4.5.3, fig. 4.6]: a drinking glass, whose
  walls look darker where they are seen edge on.
- ``"solid"``: the whole inside is medium (a glass ball). The path is the chord, longest
  through the centre and vanishing at the silhouette: the opposite of the Kay-Greenberg
  premise, shown beside the verdict for contrast.

The scene variants compared (:func:`glass_variant`): every closed transparent material becomes
an ambient-only glass (``kd = ks = 0``, ``ka`` kept), so that the thesis model's layer colour
``R_n`` is exactly ``S`` at the front and at the back face of an object, and its composite of a
closed object, ``S (1 - kt_front kt_back) + kt_front kt_back I_behind``, differs from the
medium's only by its transmittance law: ``kt_front kt_back`` against ``exp(-sigma L)``. Opaque
objects keep their materials and are shaded alike by both sides.

The fit (:func:`fit_models`): on :data:`FIT_SCENE` only, the linear ``kt`` (per channel) and
the Kay-Greenberg ``kt_min``, ``kt_max`` (per channel) and ``kt_power`` (shared) that minimise
the squared error (linear RGB, the whole image) of the Phong scanline render against the
physical reference, by grid search (:data:`LINEAR_GRID`, :data:`KG_GRID`, :data:`KG_POWERS`).
Each channel's error depends on that channel's parameters only (the blend is per channel and
``R`` does not depend on ``kt``), so one render per grid point fits all three channels.
Every scene of :data:`SCENES` is then scored with those fitted parameters; the scenes other
than the fitting one are the test.

References
----------
Kay, D. S., and Greenberg, D. (1979). Transparency for computer synthesized images.
SIGGRAPH '79, 158-164.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from scanline.primitives import PRIMITIVES
from scanline.scene import Scene

from . import metrics
from . import to_mitsuba as tm

#: The medium's absorption coefficient, linear RGB, per world unit (a blue-green glass).
GLASS_SIGMA = (2.0, 1.0, 0.6)
#: A hollow glass object's inner surface is the object scaled by ``1 - WALL`` about its centre:
#: each wall is ``WALL / 2`` of the object's extent along the ray thick.
WALL = 0.1
#: The kinds of glass object (see the module docstring); the first decides claim 5.
WALLS = ("hollow", "solid")
#: The scene the transparency parameters are fitted on; the other scenes test them.
FIT_SCENE = "technique/transparent-spheres"
#: Claim 5's scenes: closed transparent objects (a medium needs an inside), curved or not.
SCENES = ("technique/transparent-spheres", "technique/nested-shells", "technique/interpenetrating",
          "thesis/transparency")  # fmt: skip
#: Grid of the linear kt (per channel).
LINEAR_GRID = tuple(np.round(np.linspace(0.02, 0.98, 49), 4))
#: Grid of Kay-Greenberg's kt_min and kt_max (per channel, kt_min <= kt_max).
KG_GRID = tuple(np.round(np.linspace(0.0, 1.0, 21), 4))
#: Kay-Greenberg exponents tried (shared by the channels: the scene schema has one kt_power).
KG_POWERS = (0.25, 0.35, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0)
#: PSNR differences (dB) below this are a tie: neither model is closer.
TIE_DB = 0.1
#: The technique the models are rendered with (the exact normals of the mesh).
TECHNIQUE = "phong"


@dataclasses.dataclass(frozen=True)
class Fitted:
    """The fitted transparency parameters (each (3,) float, linear RGB)."""

    linear_kt: tuple[float, float, float]
    kt_min: tuple[float, float, float]
    kt_max: tuple[float, float, float]
    kt_power: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def media_of(scene: Scene) -> dict[int, tuple[float, float, float]]:
    """The objects that are media in the physical reference: closed and transparent."""
    return {i: GLASS_SIGMA for i, o in enumerate(scene.objects) if o.closed and o.material.transparent}


def applies(scene: Scene) -> bool:
    """The scene has a closed transparent object and no open transparent one."""
    open_glass = any(not o.closed and o.material.transparent for o in scene.objects)
    return bool(media_of(scene)) and not open_glass


def curved_glass(scene: Scene) -> bool:
    """Whether a transparent object of the scene is a curved primitive."""
    return any(
        o.material.transparent and PRIMITIVES.get((o.primitive or {}).get("kind", ""), None) is not None
        and PRIMITIVES[o.primitive["kind"]].curved
        for o in scene.objects
    )  # fmt: skip


def glass_variant(scene: Scene, **transparency) -> Scene:
    """The scene with every closed transparent material an ambient-only glass.

    Parameters
    ----------
    transparency
        The material keys of the glass' transparency (``kt``, ``transparency``, ``kt_min``,
        ``kt_max``, ``kt_power``, as :class:`scanline.scene.Material` takes them); none:
        the materials' own.
    """
    media = media_of(scene)
    objects = []
    for i, obj in enumerate(scene.objects):
        if i in media:
            m = dataclasses.replace(obj.material, kd=np.zeros(3), ks=np.zeros(3))
            if transparency:
                fields = {"transparency": "linear", "kt_min": None, "kt_max": None, "kt_power": 2.0, **transparency}
                fields = {k: (np.asarray(v, float) if k in ("kt", "kt_min", "kt_max") and v is not None else v)
                          for k, v in fields.items()}  # fmt: skip
                if "kt" not in fields:
                    fields["kt"] = fields["kt_max"] if fields["kt_max"] is not None else m.kt
                m = dataclasses.replace(m, **fields)
            obj = dataclasses.replace(obj, material=m)
        objects.append(obj)
    return dataclasses.replace(scene, objects=tuple(objects))


def physical_reference(scene: Scene, *, width: int, height: int, wall: str = "hollow") -> np.ndarray:
    """The physical reference of :func:`glass_variant` ``(scene)``: (H, W, 3) float32, linear RGB.

    ``wall``: ``"hollow"`` (a shell of thickness :data:`WALL`) or ``"solid"`` (see the module
    docstring).
    """
    if wall not in WALLS:
        raise ValueError(f"expected wall in {WALLS}, got {wall!r}")
    glass = glass_variant(scene)
    media = media_of(glass)
    inward: set[int] = set()
    if wall == "hollow":
        inner = []
        for i in media:
            obj = glass.objects[i]
            shrink = np.diag([1.0 - WALL] * 3 + [1.0])
            inner.append(dataclasses.replace(obj, name=f"{obj.name} (inner wall)",
                                             world_from_model=obj.world_from_model @ shrink))  # fmt: skip
        first = len(glass.objects)
        glass = dataclasses.replace(glass, objects=glass.objects + tuple(inner))
        media = {**media, **{first + k: GLASS_SIGMA for k in range(len(inner))}}
        inward = set(range(first, first + len(inner)))
    shapes = tm.mesh_shapes(glass, shading=TECHNIQUE, specular=glass.specular, media=media,
                            inward=frozenset(inward))  # fmt: skip
    description = {
        "type": "scene",
        "integrator": {"type": "thesis_physical", "background": [float(v) for v in glass.camera.background_linear]},
        "sensor": tm.sensor_dict(glass, width_px=width, height_px=height),
        **tm.light_dicts(glass),
        **shapes,
    }
    return tm.render(tm.mi().load_dict(description))


def render_model(scene: Scene, *, width: int, height: int, **transparency) -> np.ndarray:
    """The Phong scanline render of the glass variant with the given transparency."""
    import scanline

    options = scanline.RenderOptions(width_px=width, height_px=height, shading=TECHNIQUE)
    return scanline.render(glass_variant(scene, **transparency), options).rgb


def _channel_sse(rgb: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(3,) sum of squared errors per channel, linear RGB."""
    return ((rgb.astype(np.float64) - reference) ** 2).sum(axis=(0, 1))


def fit_models(scene: Scene, reference: np.ndarray, *, width: int, height: int) -> Fitted:
    """Fit the linear and the Kay-Greenberg parameters to ``reference`` (see the module docstring)."""
    reference = reference.astype(np.float64)
    errors = np.array([_channel_sse(render_model(scene, width=width, height=height, kt=(k,) * 3), reference)
                       for k in LINEAR_GRID])  # fmt: skip
    linear = tuple(float(LINEAR_GRID[i]) for i in errors.argmin(axis=0))
    best = (np.inf, None)
    for p in KG_POWERS:
        pairs = [(lo, hi) for lo, hi in itertools.product(KG_GRID, KG_GRID) if lo <= hi]
        sse = np.array([
            _channel_sse(render_model(scene, width=width, height=height, transparency="kay-greenberg",
                                      kt_min=(lo,) * 3, kt_max=(hi,) * 3, kt_power=p), reference)
            for lo, hi in pairs
        ])  # fmt: skip
        pick = sse.argmin(axis=0)
        total = float(sse[pick, range(3)].sum())
        if total < best[0]:
            best = (total, (p, [pairs[i] for i in pick]))
    p, chosen = best[1]
    return Fitted(
        linear_kt=linear,
        kt_min=tuple(float(lo) for lo, _ in chosen),
        kt_max=tuple(float(hi) for _, hi in chosen),
        kt_power=float(p),
    )


def score(scene: Scene, reference: np.ndarray, fitted: Fitted, *, width: int, height: int) -> dict:
    """LDR PSNR (dB) and max error of the fitted linear and Kay-Greenberg renders against ``reference``."""
    linear = render_model(scene, width=width, height=height, kt=fitted.linear_kt)
    kg = render_model(scene, width=width, height=height, transparency="kay-greenberg", kt_min=fitted.kt_min,
                      kt_max=fitted.kt_max, kt_power=fitted.kt_power)  # fmt: skip
    m_lin, m_kg = metrics.compare(linear, reference), metrics.compare(kg, reference)
    return {
        "linear_psnr_db": m_lin.psnr_db, "kay_greenberg_psnr_db": m_kg.psnr_db,
        "linear_max_abs": m_lin.max_abs, "kay_greenberg_max_abs": m_kg.max_abs,
        "closer": _closer(m_kg.psnr_db - m_lin.psnr_db),
    }  # fmt: skip


def _closer(kg_minus_linear_db: float) -> str:
    if abs(kg_minus_linear_db) < TIE_DB:
        return "tie"
    return "kay-greenberg" if kg_minus_linear_db > 0 else "linear"


def transparency_study(scenes: dict[str, Scene], *, quick: bool) -> dict:
    """Claim 5's study: fit on :data:`FIT_SCENE`, score every scene of :data:`SCENES` present.

    Returns
    -------
    dict
        ``{}`` when the fitting scene is missing; else ``{"fit_scene", "sigma",
        "wall_fraction", "walls": {wall: {"fitted", "scenes": {id: {"role": "fit" | "test",
        "curved", "width", "height", **score}}}}}``, one entry per kind of :data:`WALLS`.
    """
    from .evaluate import image_size

    if FIT_SCENE not in scenes:
        return {}
    out = {"fit_scene": FIT_SCENE, "sigma": list(GLASS_SIGMA), "wall_fraction": WALL, "walls": {}}
    for wall in WALLS:
        width, height = image_size(scenes[FIT_SCENE], quick=quick)
        reference = physical_reference(scenes[FIT_SCENE], width=width, height=height, wall=wall)
        fitted = fit_models(scenes[FIT_SCENE], reference, width=width, height=height)
        study = {"fitted": fitted.as_dict(), "scenes": {}}
        for sid in SCENES:
            if sid not in scenes or not applies(scenes[sid]):
                continue
            w, h = image_size(scenes[sid], quick=quick)
            ref = reference if sid == FIT_SCENE else physical_reference(scenes[sid], width=w, height=h, wall=wall)
            study["scenes"][sid] = {
                "role": "fit" if sid == FIT_SCENE else "test", "curved": curved_glass(scenes[sid]),
                "width": w, "height": h, **score(scenes[sid], ref, fitted, width=w, height=h),
            }  # fmt: skip
        out["walls"][wall] = study
    return out
