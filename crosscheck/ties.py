"""Where a reference cannot be trusted: coplanar overlapping surfaces of different materials.

Where two objects' faces lie in one plane and overlap on screen, both are the nearest
surface: which one a pixel shows is a tie. The scanline renderer breaks it by rule (depths
within ``scanline.scan.DEPTH_TIE`` go to the lower face index, so the earlier object in the
scene wins); a ray tracer such as Mitsuba keeps whichever hit its acceleration structure and
float32 rounding happen to favour, which has nothing to do with the scene's order and may
change from pixel to pixel (z-fighting). There the reference's choice is arbitrary, and a
score over those pixels measures the coin, not the technique: two coplanar quads of
different colours score 14.6 dB against Mitsuba's same-mesh reference in one order and
166 dB in the other (``tests/crosscheck/test_crosscheck_ties.py``).

:func:`coplanar_ties` finds these pixels from the data: it renders each object alone with
the ``depth`` AOV, and marks the pixels where the nearest surfaces of two objects of
different materials are within :data:`TIE_RELATIVE` of each other. The report puts the
fraction, the objects and the score without those pixels beside each row of the scene.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from scanline.scene import Scene

#: Share of the image below which ties are not worth a note (a few pixels where two objects
#: touch at an angle, say): 0.1 %.
NOTE_MIN_FRACTION = 1e-3

#: Relative depth difference below which two surfaces tie for a float32 ray tracer: a few
#: float32 ulps (6e-8) of the hit distance, grown by its intersection's cancellation.
TIE_RELATIVE = 1e-5


@dataclass(frozen=True)
class Ties:
    """The pixels whose nearest surfaces tie.

    Attributes
    ----------
    mask : (H, W) bool
        True where the nearest surfaces of two objects of different materials are within
        :data:`TIE_RELATIVE` of each other in depth.
    objects : tuple of str
        The names of the objects involved, in scene order.
    """

    mask: np.ndarray
    objects: tuple[str, ...]

    @property
    def fraction(self) -> float:
        """The share of the image's pixels that tie, in [0, 1]."""
        return float(self.mask.mean()) if self.mask.size else 0.0


def _material_ids(scene: Scene) -> list[int]:
    """Each object's material as an index: equal coefficients, equal index."""
    seen: list[tuple] = []
    ids = []
    for obj in scene.objects:
        m = obj.material
        key = (tuple(np.ravel(m.ka)), tuple(np.ravel(m.kd)), tuple(np.ravel(m.ks)), float(m.n), tuple(np.ravel(m.kt)))
        if key not in seen:
            seen.append(key)
        ids.append(seen.index(key))
    return ids


def coplanar_ties(scene: Scene, *, width: int, height: int) -> Ties:
    """The pixels where surfaces of different materials tie for the nearest (see the module
    docstring).

    Parameters
    ----------
    scene : Scene
    width, height : int
        The image size in pixels, as rendered for the comparison.

    Returns
    -------
    Ties
        An all-False mask when fewer than two materials are in the scene (no render is made).
    """
    import scanline

    materials = _material_ids(scene)
    mask = np.zeros((height, width), bool)
    if len(set(materials)) < 2:
        return Ties(mask, ())
    options = scanline.RenderOptions(width_px=width, height_px=height, shading="flat", aovs=("depth",))
    nearest = np.full((height, width), np.inf)  # camera-space depth of the nearest surface so far
    nearest_object = np.full((height, width), -1)
    tied_with = np.full((height, width, 2), -1)  # the first two objects of each pixel's tie
    for k, obj in enumerate(scene.objects):
        depth = scanline.render(replace(scene, objects=(obj,)), options).aovs["depth"].astype(np.float64)
        depth[depth <= 0] = np.inf  # 0 on the background
        with np.errstate(invalid="ignore"):  # inf - inf off both surfaces
            close = np.abs(depth - nearest) <= TIE_RELATIVE * np.minimum(depth, nearest)
        nearer = (depth < nearest) & ~close
        # a nearer surface ends any tie behind it; a close one of another material starts one
        held_material = np.where(nearest_object >= 0, np.take(materials, nearest_object), -1)
        tie_here = close & (held_material != materials[k]) & ~mask
        tied_with[tie_here] = np.stack([nearest_object[tie_here], np.full(tie_here.sum(), k)], axis=-1)
        mask = (mask | tie_here) & ~nearer
        tied_with[nearer] = -1
        nearest_object = np.where(nearer, k, nearest_object)
        nearest = np.where(nearer | close, np.minimum(depth, nearest), nearest)
    involved = set(np.unique(tied_with[mask]).tolist()) - {-1}
    return Ties(mask, tuple(obj.name for k, obj in enumerate(scene.objects) if k in involved))


def worth_a_note(tied: Ties) -> bool:
    """True when the ties cover at least :data:`NOTE_MIN_FRACTION` of the image."""
    return tied.fraction >= NOTE_MIN_FRACTION


def _names(tied: Ties) -> str:
    return ", ".join(f"`{name}`" for name in tied.objects)


def row_note(tied: Ties, untied_psnr_db: float) -> str:
    """The note beside a row: how much of the image ties, and the PSNR (dB) without it."""
    return (
        f"coplanar tie on {100 * tied.fraction:.1f}% of pixels ({_names(tied)}): the reference's "
        f"choice there is arbitrary; PSNR elsewhere {untied_psnr_db:.2f} dB"
    )


def scene_note(tied: Ties) -> str:
    """The scene's entry in the report's notes ("" when the ties are not worth one)."""
    if not worth_a_note(tied):
        return ""
    return (
        f"objects {_names(tied)} have coplanar overlapping faces of different materials on "
        f"{100 * tied.fraction:.1f}% of the pixels. There the nearest surface is a tie: the "
        f"scanline renderer gives it to the earlier object by rule, a ray tracer to whichever "
        f"hit its acceleration structure and float32 rounding favour (z-fighting), so the "
        f"reference's choice is arbitrary there and this scene's scores count a coin toss; "
        f"each row's note has the PSNR without those pixels."
    )
