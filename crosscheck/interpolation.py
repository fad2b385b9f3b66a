"""Claim 10: interpolation inside polygons, against a ground truth and against the camera's roll.

The scenes (:data:`SCENES`): one planar face each (an L, a five-pointed star, and a square as
the convex control) whose corner normals sample a dome, ``n(p) = p - c`` normalised for one
point ``c`` behind the face. The **ground truth** inside the face is that normal field: the
study recovers ``c`` from the corners (the point nearest to all their normal lines, which must
meet: :data:`MAX_DOME_RESIDUAL`) and renders the same face split into a fine triangulation
(ear clipping, then :data:`TRUTH_LEVELS` midpoint subdivisions), every fine vertex carrying
``n(p)``, Phong-shaded with perspective-correct interpolation, so that what is left of any
interpolation error is second order in a triangle a few pixels across.

Per scene, technique (Gouraud, Phong) and interpolation mode (``scanline``, ``perspective``,
``mean-value``), at the scene's size:

- **error against the truth**: LDR PSNR over the face's pixels, and the mean angle (degrees)
  between the interpolated normal and the truth's (the ``normal`` AOV of both renders);
- **roll change**: the camera rolled about its view axis by each angle of :data:`ROLLS_DEG`,
  the image rotated back (bilinear) and compared with the unrolled one over the face's pixels
  away from its outline (eroded by :data:`ROLL_ERODE_PX`) and inside the image's inscribed
  circle (what stays in the frame at every roll); the worst PSNR over the rolls. The rotation
  back blurs a little by itself: the **resampling floor** is the same round trip applied to
  the unrolled image alone (rotate by the angle, rotate back), and a mode is roll-invariant
  when its change is no worse than the floor by more than :data:`ROLL_TIE_DB` (PSNRs capped at
  :data:`PSNR_CAP_DB`: a quarter turn resamples nothing, its floor is exact).

The verdict: Gouraud "misbehaves" inside a concave face when its ``scanline`` render moves with
the roll (beyond the floor) or errs against the truth by more than the ``mean-value`` render of
the same technique; Phong "does not fix that" when the same holds for Phong. Claim 10 is
confirmed when both hold on every concave scene.

References
----------
Floater, M. S. (2003). Mean value coordinates. Computer Aided Geometric Design 20(1).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from scanline.mesh import Mesh
from scanline.pipeline import RenderOptions, render
from scanline.prepare import prepare_scene
from scanline.scene import Scene
from scanline.scene.limits import INTERPOLATIONS
from scanline.triangulate import triangulate

from . import metrics, tables

#: The study's scenes: concave ones (the claim) and the convex control.
SCENES = {"technique/concave-l": True, "technique/concave-star": True, "technique/convex-square": False}
TECHNIQUES = ("gouraud", "phong")
#: Camera rolls (degrees) the roll change is measured over.
ROLLS_DEG = (15.0, 30.0, 45.0, 60.0, 75.0, 90.0)
ROLL_ERODE_PX = 2  # pixels of the outline left out of the roll comparison (resampled edges)
ROLL_TIE_DB = 3.0  # a change within this of the resampling floor counts as no change
TRUTH_TIE_DB = 1.0  # a scanline render this much below mean-value against the truth "errs more"
TRUTH_LEVELS = 4  # midpoint subdivisions of the truth's triangles (each triangle -> 4^levels)
MAX_DOME_RESIDUAL = 1e-6  # the corner normals' lines must meet this closely (world units)
QUICK_SIDE = 160  # image side of a --quick study
PSNR_CAP_DB = 100.0  # identical images (PSNR inf) count as this when PSNRs are subtracted


def dome_centre(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, float]:
    """The point nearest to every line ``p_i + t n_i`` (least squares) and its largest distance."""
    unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    projector = np.eye(3)[None] - unit[:, :, None] * unit[:, None, :]  # onto each line's normal plane
    centre = np.linalg.solve(projector.sum(axis=0), np.einsum("nij,nj->i", projector, points))
    residual = np.linalg.norm(np.einsum("nij,nj->ni", projector, centre - points), axis=1)
    return centre, float(residual.max())


def truth_scene(scene: Scene) -> Scene | None:
    """The scene with its one face replaced by a fine triangulation carrying the dome's normals.

    None when the scene is not one face of explicit normals whose lines meet (no stated truth).
    """
    if len(scene.objects) != 1 or scene.objects[0].mesh.normals is None or scene.objects[0].mesh.face_count != 1:
        return None
    obj = scene.objects[0]
    m = obj.world_from_model
    points = obj.mesh.points @ m[:3, :3].T + m[:3, 3]
    normals = obj.mesh.normals @ np.linalg.inv(m[:3, :3])
    centre, residual = dome_centre(points, normals)
    if residual > MAX_DOME_RESIDUAL:
        return None
    corners, _ = triangulate(prepare_scene(scene))
    prepared = prepare_scene(scene)
    triangles = [prepared.p_world[prepared.corner_vertex[t]] for t in corners]
    for _ in range(TRUTH_LEVELS):
        finer = []
        for a, b, c in triangles:
            ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
            finer += [np.array([a, ab, ca]), np.array([ab, b, bc]), np.array([ca, bc, c]), np.array([ab, bc, ca])]
        triangles = finer
    fine = np.concatenate(triangles)
    mesh = Mesh(
        points=fine,
        face_start=np.arange(0, len(fine) + 1, 3, dtype=np.int64),
        face_vertices=np.arange(len(fine), dtype=np.int64),
        normals=fine - centre,
    )
    truth = dataclasses.replace(
        obj, mesh=mesh, world_from_model=np.eye(4), shading="phong", interpolation="perspective"
    )
    return dataclasses.replace(scene, objects=(truth,))


def rolled(scene: Scene, roll_deg: float) -> Scene:
    """The scene seen by its camera rolled ``roll_deg`` about the view axis."""
    cam = scene.camera
    forward = (cam.look_at - cam.eye) / np.linalg.norm(cam.look_at - cam.eye)
    up = cam.up - (cam.up @ forward) * forward
    up /= np.linalg.norm(up)
    right = np.cross(forward, up)
    a = math.radians(roll_deg)
    return dataclasses.replace(scene, camera=dataclasses.replace(cam, up=math.cos(a) * up + math.sin(a) * right))


def _rotate(image: np.ndarray, angle_deg: float) -> np.ndarray:
    """``image`` rotated about its centre (bilinear, zero outside)."""
    from skimage.transform import rotate

    return rotate(image, angle_deg, order=1, mode="constant", cval=0.0, preserve_range=True)


def _unroll(image: np.ndarray, mask: np.ndarray, upright_mask: np.ndarray, roll_deg: float) -> tuple[np.ndarray, float]:
    """The rolled render turned back upright, and the sign of the turn that maps its mask best."""
    best = None
    for sign in (1.0, -1.0):
        back_mask = _rotate(mask.astype(np.float64), sign * roll_deg) > 0.5
        overlap = np.count_nonzero(back_mask & upright_mask) / max(np.count_nonzero(back_mask | upright_mask), 1)
        if best is None or overlap > best[0]:
            best = (overlap, sign)
    return _rotate(image, best[1] * roll_deg), best[1]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.clip(np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1)), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def _render(scene: Scene, technique: str, mode: str, side: int):
    """A render with the normal and object AOVs (the costs are the benchmark's: ``make bench``)."""
    options = RenderOptions(
        width_px=side, height_px=side, shading=technique, interpolation=mode, aovs=("normal", "object"), threads=1
    )
    return render(scene, options)


def _inscribed(side: int) -> np.ndarray:
    """The pixels whose centres lie inside the image's inscribed circle, less the erosion margin."""
    centre = side / 2.0
    j, i = np.mgrid[0:side, 0:side] + 0.5
    return (i - centre) ** 2 + (j - centre) ** 2 <= (centre - ROLL_ERODE_PX - 1) ** 2


def _capped(psnr_db: float) -> float:
    return min(psnr_db, PSNR_CAP_DB)


def score_scene(scene: Scene, *, side: int) -> dict | None:
    """One scene's numbers (see the module docstring); None when it states no truth."""
    truth_of = truth_scene(scene)
    if truth_of is None:
        return None
    truth = _render(truth_of, "phong", "perspective", side)
    out = {"techniques": {}, "width": side, "height": side, "truth_faces": truth_of.objects[0].mesh.face_count}
    for technique in TECHNIQUES:
        modes = {}
        for mode in INTERPOLATIONS:
            upright = _render(scene, technique, mode, side)
            mask = upright.aovs["object"] >= 0
            psnr, _ = metrics.masked_psnr(upright.rgb, truth.rgb, mask)
            normal_error = _angle_deg(upright.aovs["normal"][mask], truth.aovs["normal"][mask])
            rolls = []
            for roll in ROLLS_DEG:
                frame = _render(rolled(scene, roll), technique, mode, side)
                back, sign = _unroll(frame.rgb, frame.aovs["object"] >= 0, mask, roll)
                inner = metrics.erode(mask, pixels=ROLL_ERODE_PX) & _inscribed(side)
                change, _ = metrics.masked_psnr(back, upright.rgb, inner)
                floor, _ = metrics.masked_psnr(
                    _rotate(_rotate(upright.rgb, -sign * roll), sign * roll), upright.rgb, inner
                )
                rolls.append({"roll_deg": roll, "change_psnr_db": change, "floor_psnr_db": floor})
            excess = max(_capped(r["floor_psnr_db"]) - _capped(r["change_psnr_db"]) for r in rolls)
            modes[mode] = {
                "truth_psnr_db": psnr,
                "normal_error_deg": float(normal_error.mean()),
                "normal_error_max_deg": float(normal_error.max()),
                "roll_change_psnr_db": min(r["change_psnr_db"] for r in rolls),
                "roll_floor_psnr_db": min(r["floor_psnr_db"] for r in rolls),
                "roll_excess_db": excess,
                "rolls": rolls,
            }
        out["techniques"][technique] = modes
    return out


def interpolation_study(scenes: dict[str, Scene], *, quick: bool) -> dict:
    """Claim 10's study over the scenes of :data:`SCENES` present: ``{}`` when none is.

    Returns ``{"scenes": {id: {"concave", "width", "height", "truth_faces", "techniques":
    {technique: {mode: numbers}}}}}`` (numbers: :func:`score_scene`).
    """
    out = {"scenes": {}, "rolls_deg": list(ROLLS_DEG), "tie_db": ROLL_TIE_DB}
    for sid, concave in SCENES.items():
        if sid not in scenes:
            continue
        side = QUICK_SIDE if quick else min(scenes[sid].camera.width_px, scenes[sid].camera.height_px)
        scored = score_scene(scenes[sid], side=side)
        if scored is not None:
            out["scenes"][sid] = {"concave": concave, **scored}
    return out if out["scenes"] else {}


def misbehaves(modes: dict) -> tuple[bool, str]:
    """Whether the ``scanline`` render moves with the roll or errs more than ``mean-value``."""
    scan, mean = modes["scanline"], modes["mean-value"]
    moves = scan["roll_excess_db"] > ROLL_TIE_DB
    errs = scan["truth_psnr_db"] < mean["truth_psnr_db"] - TRUTH_TIE_DB
    why = []
    if moves:
        why.append(f"moves with the roll ({scan['roll_excess_db']:.1f} dB below the resampling floor)")
    if errs:
        why.append(
            f"errs more against the truth ({scan['truth_psnr_db']:.1f} vs mean-value {mean['truth_psnr_db']:.1f} dB)"
        )
    return moves or errs, " and ".join(why) or "neither moves nor errs more"


def settle(study: dict) -> tuple[str, str] | None:
    """Claim 10's measured text and verdict, or None without concave scenes."""
    concave = {sid: s for sid, s in study.get("scenes", {}).items() if s["concave"]}
    if not concave:
        return None
    parts, verdicts = [], []
    for sid, s in study["scenes"].items():
        for technique in TECHNIQUES:
            modes = s["techniques"][technique]
            bad, why = misbehaves(modes)
            if s["concave"]:
                verdicts.append(bad)
            invariant = [m for m in ("perspective", "mean-value") if modes[m]["roll_excess_db"] <= ROLL_TIE_DB]
            closest = max(INTERPOLATIONS, key=lambda m: modes[m]["truth_psnr_db"])
            parts.append(
                f"{sid} {technique}: scanline {why}; against the truth "
                + ", ".join(
                    f"{m} {modes[m]['truth_psnr_db']:.1f} dB / {modes[m]['normal_error_deg']:.2f} deg"
                    for m in INTERPOLATIONS
                )
                + "; roll-invariant: "
                + (", ".join(invariant) or "none")
                + f"; closest to the truth: {closest}"
            )
    text = (
        "Each concave face (and a convex square for contrast) with corner normals sampling a dome; ground truth the "
        f"dome's normal field on a {4**TRUTH_LEVELS}x finer triangulation; camera rolled "
        f"{', '.join(f'{r:g}' for r in ROLLS_DEG)} deg and turned back. "
        + ". ".join(parts)
        + f". Criterion: on every concave scene, the scanline render of both Gouraud and Phong moves with the roll "
        f"(more than {ROLL_TIE_DB:g} dB below the resampling floor) or errs more than mean-value against the truth "
        f"(by {TRUTH_TIE_DB:g} dB)."
    )
    return (text, "confirmed" if all(verdicts) else "refuted")


COLUMNS = (
    "scene", "technique", "interpolation", "vs truth PSNR (dB)", "normal error (deg)", "roll change PSNR (dB)",
    "resampling floor (dB)",
)  # fmt: skip


def section(study: dict) -> tables.Section | None:
    """The report's table of the study (one row per scene, technique and mode)."""
    if not study:
        return None
    rows = []
    for sid, s in study["scenes"].items():
        for technique, modes in s["techniques"].items():
            for mode, v in modes.items():
                rows.append(
                    (
                        sid + ("" if s["concave"] else " (convex)"), technique, mode, tables.fmt(v["truth_psnr_db"]),
                        tables.fmt(v["normal_error_deg"], 3), tables.fmt(v["roll_change_psnr_db"]),
                        tables.fmt(v["roll_floor_psnr_db"]),
                    )
                )  # fmt: skip
    intro = (
        "Claim 10 (crosscheck/interpolation.py): error of each interpolation mode against the dome's normal field, "
        "and the change of the image when the camera rolls (worst over the rolls, after turning it back; the floor is "
        "what the turn back alone costs). Higher is better in every dB column."
    )
    by_roll = []
    for sid, s in study["scenes"].items():
        for technique, modes in s["techniques"].items():
            for mode, v in modes.items():
                by_roll.append(
                    (sid, technique, mode, *(f"{tables.fmt(r['change_psnr_db'])} ({tables.fmt(r['floor_psnr_db'])})"
                                             for r in v["rolls"]))
                )  # fmt: skip
    header = ("scene", "technique", "interpolation", *(f"{r:g} deg" for r in study["rolls_deg"]))
    return tables.Section(
        "Interpolation inside polygons (claim 10)",
        [
            intro,
            tables.simple_table(COLUMNS, rows),
            tables.Heading("The change against the roll"),
            "PSNR (dB) of the render with the camera rolled by each angle, turned back, against the unrolled one; in "
            "brackets the resampling floor at that angle (a quarter turn resamples nothing: inf).",
            tables.simple_table(header, by_roll),
        ],
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m crosscheck.interpolation [--quick]``: claim 10's study on its scenes, as a table."""
    from scanline.commands import OneLineParser, run_command

    from .evaluate import scene_ids
    from .locations import scenes_folder

    parser = OneLineParser(prog="crosscheck.interpolation", description=main.__doc__)
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_SIDE} px images")
    args = parser.parse_args(argv)

    def work() -> int:
        from scanline.scene import load_scene

        paths = [scenes_folder() / f"{sid}.toml" for sid in SCENES]
        study = interpolation_study({sid: load_scene(p) for sid, p in scene_ids(paths).items()}, quick=args.quick)
        print(tables.section_markdown(section(study)))
        text, verdict = settle(study)
        print(f"\nclaim 10: {verdict}. {text}")
        return 0

    return run_command("crosscheck.interpolation", work)


if __name__ == "__main__":
    raise SystemExit(main())
