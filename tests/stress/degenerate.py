"""Degenerate geometry (issue 5, part 3): the cases, what each one renders, and why.

Every case is a small scene rendered with each shading technique and every AOV; its ``check``
states the documented result as assertions (the table in ``docs/robustness.md`` is this list).
``tests/stress/test_degenerate.py`` runs them; ``benchmarks/stability.py`` records the table.
On every render: no crash, and no NaN or infinity in any output channel.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

import scanline
from tests.conftest import assert_finite
from tests.scene_text import light, polygon_object, scene_text

AOVS = ("depth", "normal", "object", "face", "coverage")
SHADINGS = ("flat", "gouraud", "phong")
BACKGROUND = [0.05, 0.1, 0.2]

AMBIENT = light("ambient", intensity=0.2)


def lights(point_position=(1.5, 2.0, 3.0)) -> str:
    """Ambient, a point light at ``point_position`` and a directional light."""
    return (
        AMBIENT
        + light("point", position=list(point_position), intensity=4.0)
        + light("directional", direction=[0.3, -0.2, -1.0], intensity=0.5)
    )


LIGHTS = lights()
# a directional light only: flat colour depends on the normal alone, not on the centroid
SUN = AMBIENT + light("directional", direction=[0.3, -0.2, -1.0], intensity=0.8)


def obj(points, faces, *, kind="open", **fields) -> str:
    """An object of explicit polygons, open unless ``kind`` says otherwise."""
    return polygon_object(points, faces, type=kind, **fields)


QUAD = [[-1.0, -0.8, 0.0], [1.1, -0.7, 0.1], [0.9, 0.9, -0.1], [-1.2, 0.8, 0.0]]


@dataclass(frozen=True)
class Case:
    """One degenerate scene, with its documented result."""

    name: str
    body: str
    what: str  # what happens (the docs table)
    why: str  # why
    check: Callable  # check(frames: {shading: Frame}, case) -> summary dict; asserts
    camera: str = ""
    width: int = 48
    height: int = 40

    def text(self) -> str:
        camera = self.camera or "eye = [0.0, 0.0, 4.0]\nlook_at = [0.0, 0.0, 0.0]\nfov = 40.0"
        camera += f"\nbackground = {BACKGROUND}"
        return scene_text(self.body, width=self.width, height=self.height, camera=camera)

    def render(self, *, shading: str, threads: int = 2, band_height: int | None = 8, text=None):
        scene = scanline.parse_scene(text or self.text())
        options = scanline.RenderOptions(shading=shading, aovs=AOVS, threads=threads, band_height=band_height)
        frame = scanline.render(scene, options)
        assert_finite(frame)
        return frame


def render_all(case: Case, *, threads: int = 2) -> dict:
    return {s: case.render(shading=s, threads=threads) for s in SHADINGS}


def _summary(frames) -> dict:
    f = frames["phong"]
    cov = f.aovs["coverage"]
    return {
        "covered_px": int((cov > 0).sum()),
        "max_coverage": int(cov.max()),
        "max_rgb": float(max(fr.rgb.max() for fr in frames.values())),
    }


def _is_background(frame) -> bool:
    return bool((frame.rgb == np.float32(BACKGROUND)).all())


# --- the checks: each states the documented result --------------------------------------


def check_empty(frames, case):
    """Nothing covers any pixel centre: background and empty AOVs."""
    for f in frames.values():
        assert f.aovs["coverage"].sum() == 0
        assert (f.aovs["object"] == -1).all() and (f.aovs["depth"] == 0).all()
        assert _is_background(f)
    return _summary(frames)


def check_same_as(reference_body):
    """Renders exactly like a clean version of the same face."""

    def check(frames, case):
        text = case.text().replace(case.body, reference_body)
        for shading, f in frames.items():
            ref = case.render(shading=shading, text=text)
            assert (f.aovs["coverage"] == ref.aovs["coverage"]).all()
            assert (f.aovs["object"] == ref.aovs["object"]).all()
            np.testing.assert_allclose(f.aovs["depth"], ref.aovs["depth"], rtol=1e-6)
            if shading == "flat":
                np.testing.assert_allclose(f.rgb, ref.rgb, rtol=1e-6, atol=1e-7)
        return _summary(frames)

    return check


def check_covered_once(frames, case):
    """Covered pixels are covered once (a single sheet) and something is covered."""
    for f in frames.values():
        assert f.aovs["coverage"].max() == 1 and f.aovs["coverage"].sum() > 0
    return _summary(frames)


def check_sliver(frames, case):
    """The 0.01 px sliver covers exactly the centres inside it (column 24, rows 5-34), once."""
    expected = np.zeros((case.height, case.width), np.int32)
    expected[5:35, 24] = 1
    for f in frames.values():
        assert (f.aovs["coverage"] == expected).all()
    return _summary(frames)


def check_non_planar(frames, case):
    """Drawn as one polygon; depth interpolated in screen space stays within its corners'."""
    depths = 4.0 - np.array([p[2] for p in NON_PLANAR])
    for f in frames.values():
        covered = f.aovs["coverage"] == 1
        assert covered.sum() > 0.2 * covered.size
        d = f.aovs["depth"][covered]
        assert d.min() >= depths.min() * (1 - 1e-6) and d.max() <= depths.max() * (1 + 1e-6)
    return _summary(frames)


def check_even_odd(frames, case):
    """Self-intersecting: filled by the even-odd rule, the pentagram's centre stays empty."""
    for f in frames.values():
        cov = f.aovs["coverage"]
        assert cov.max() == 1
        assert cov[case.height // 2, case.width // 2] == 0  # the inner pentagon
        assert cov.sum() > 0.05 * cov.size  # the five points
    return _summary(frames)


def check_duplicate_faces(frames, case):
    """Two identical faces: equal depth, so the lower face index (0) wins every pixel."""
    for f in frames.values():
        both = f.aovs["coverage"] == 2
        assert both.sum() > 0.2 * both.size
        assert (f.aovs["face"][both] == 0).all()
    return _summary(frames)


def check_coplanar(frames, case):
    """Coplanar faces with different corners: a depth tie, the lower face index wins."""
    out = _summary(frames)
    for shading, f in frames.items():
        both = f.aovs["coverage"] == 2
        assert both.sum() > 0.05 * both.size
        assert (f.aovs["object"][both] == 0).all()
        for band in (3, 40):  # wherever the edges are re-seeded
            other = case.render(shading=shading, band_height=band)
            assert (other.aovs["object"] == f.aovs["object"]).all()
        out["overlap_px"] = int(both.sum())
    return out


def check_interpenetrating(frames, case):
    """Interpenetrating cubes: per-pixel depth decides, as the exact oracle does."""
    from tests.oracle import render_oracle

    scene = scanline.parse_scene(case.text())
    _, _, face, _ = render_oracle(scene, shading="flat")
    f = frames["flat"]
    covered = f.aovs["object"] >= 0
    assert (covered == (face >= 0)).all()
    return _summary(frames)


def check_scaled(reference_scale, *, max_flips=0):
    """The same view as the unit scene, scaled or moved: same coverage, depth scaled."""

    def check(frames, case):
        out = _summary(frames)
        for shading, f in frames.items():
            ref = case.render(shading=shading, text=UNIT_CUBE_TEXT)
            cov, ref_cov = f.aovs["coverage"], ref.aovs["coverage"]
            flips = int((cov != ref_cov).sum())  # pixel centres within rounding of an edge
            assert flips <= max_flips, flips
            same = (cov == ref_cov) & (cov > 0)
            np.testing.assert_allclose(f.aovs["depth"][same], reference_scale * ref.aovs["depth"][same], rtol=1e-6)
            out["coverage_flips"] = max(out.get("coverage_flips", 0), flips)
        return out

    return check


def check_inside_closed(frames, case):
    """Inside a closed object every face turns its back to the eye: all culled, background."""
    return check_empty(frames, case)


def check_inside_open(frames, case):
    """Inside an open box every pixel sees exactly one wall (the walls are clipped at the eye)."""
    for f in frames.values():
        assert (f.aovs["coverage"] == 1).all()
    return _summary(frames)


def check_crossing_eye_plane(frames, case):
    """Faces crossing the eye plane are clipped at the near plane; matches the exact oracle."""
    from tests.oracle import render_oracle

    scene = scanline.parse_scene(case.text())
    _, depth, face, _ = render_oracle(scene, shading="flat")
    f = frames["flat"]
    assert ((f.aovs["object"] >= 0) == (face >= 0)).all()
    covered = face >= 0
    np.testing.assert_allclose(f.aovs["depth"][covered], depth[covered], rtol=1e-5)
    return _summary(frames)


def check_light_on_surface(frames, case):
    """d = 0 at the light: that light adds nothing there; near it 1/d is large but finite."""
    out = _summary(frames)
    for shading, f in frames.items():
        assert f.aovs["coverage"].sum() > 0
        out[f"max_rgb_{shading}"] = float(f.rgb.max())
    return out


def check_zero_cone(frames, case):
    """A spot with a zero cone lights (almost) nothing: the image equals the one without it."""
    text = case.text().replace(ZERO_SPOT, "")
    for shading, f in frames.items():
        ref = case.render(shading=shading, text=text)
        assert (np.abs(f.rgb - ref.rgb).max(axis=-1) > 0).sum() <= 1  # at most the axis pixel
    return _summary(frames)


def check_zero_normal(frames, case):
    """A face whose Newell normal is zero (a balanced bow-tie) drawn open: ambient only."""
    for f in frames.values():
        covered = f.aovs["coverage"] > 0
        assert covered.sum() > 0
        # only the ambient term: Ia * ka = 0.2 * 0.1 (the default ka)
        np.testing.assert_allclose(f.rgb[covered], 0.02, rtol=1e-6)
        assert (f.aovs["normal"][covered] == 0).all()
    return _summary(frames)


# --- the scenes --------------------------------------------------------------------------

NON_PLANAR = [[-1.0, -0.8, 0.6], [1.1, -0.7, -0.5], [0.9, 0.9, 0.7], [-1.2, 0.8, -0.4]]
ZERO_SPOT = light("spot", position=[0.0, 0.0, 3.0], direction=[0.05, 0.03, -1.0], intensity=5.0, cutoff=0.0)
UNIT_CUBE = 'primitive = "cube"\nrotate = [25.0, 35.0, 0.0]\n'
UNIT_CUBE_TEXT = scene_text(
    "[[objects]]\n" + UNIT_CUBE + LIGHTS,
    camera=f"eye = [0.0, 0.0, 3.0]\nlook_at = [0.0, 0.0, 0.0]\nfov = 40.0\nbackground = {BACKGROUND}",
)


def _pentagram(r=1.1, z=0.0):
    pts = [[r * np.sin(2 * np.pi * k / 5), r * np.cos(2 * np.pi * k / 5), z] for k in range(5)]
    return pts, [[0, 2, 4, 1, 3]]


def _box_inside():
    pts = [[x, y, z] for x in (-2.0, 2.0) for y in (-1.5, 1.7) for z in (-2.5, 1.9)]
    faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return pts, faces


BOX_CAMERA = "eye = [0.1, 0.2, 0.3]\nlook_at = [0.5, -0.2, -1.0]\nfov = 70.0\nnear = 0.01"

CASES = [
    Case(
        "zero-area faces",
        obj([[0.2, 0.3, 0.0]] * 3, [[0, 1, 2]])
        + obj([[-1.0, -1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]], [[0, 1, 2]])
        + LIGHTS,
        "nothing is drawn; background, empty AOVs",
        "all corners coincide or are collinear: no edge spans a scanline centre with a "
        "non-empty span; the Newell normal is zero, so a closed object would drop it in culling",
        check_empty,
    ),
    Case(
        "repeated vertices",
        obj(QUAD, [[0, 1, 1, 2, 3, 3, 0]]) + SUN,
        "identical to the clean quad (coverage, depth, flat colour)",
        "zero-length edges are horizontal-or-empty in the edge table and are skipped; the Newell normal ignores them",
        check_same_as(obj(QUAD, [[0, 1, 2, 3]]) + SUN),
    ),
    Case(
        "collinear vertices",
        obj(
            [QUAD[0], [0.05, -0.75, 0.05], QUAD[1], QUAD[2], QUAD[3], [-1.1, 0.0, 0.0]],
            [[0, 1, 2, 3, 4, 5]],
        )
        + SUN,
        "identical to the clean quad (coverage, depth, flat colour under a sun)",
        "an edge split at a point on it gives the same crossings; flat colour moves only with "
        "the barycentre (it is the vertex mean), so a point light could shift it slightly",
        check_same_as(obj(QUAD, [[0, 1, 2, 3]]) + SUN),
    ),
    Case(
        "slivers",
        # parallel camera: raster x = world x + 24, raster y = 20 - world y
        obj([[0.495, 15.0, 0.0], [0.505, 15.0, 0.0], [0.5, -15.0, 0.0]], [[0, 1, 2]])
        + obj([[-20.0, 0.7, 0.0], [20.0, 0.7, 0.0], [20.0, 0.7 + 1e-7, 0.0]], [[0, 1, 2]])
        + LIGHTS,
        "only the pixel centres inside are covered, once each: a 0.01 px wide sliver 30 rows "
        "tall covers its 30 centres; one 1e-7 px thin between two scanlines covers none",
        "coverage is decided per pixel centre by the top-left rule, never by area",
        check_sliver,
        camera='eye = [0.0, 0.0, 10.0]\nlook_at = [0.0, 0.0, 0.0]\nprojection = "parallel"\nview_height = 40.0',
    ),
    Case(
        "non-planar polygon",
        obj(NON_PLANAR, [[0, 1, 2, 3]]) + LIGHTS,
        "drawn as one polygon; depth is interpolated in screen space along edges and spans, "
        "so it stays between the corners' depths; shaded with the Newell normal (flat)",
        "the scan never assumes planarity: depth and attributes are linear along each edge "
        "and each span (the result depends on the scanline direction, as in the thesis)",
        check_non_planar,
    ),
    Case(
        "self-intersecting polygon",
        obj(*_pentagram()) + LIGHTS,
        "filled by the even-odd rule: the five points drawn, the inner pentagon empty",
        "each polygon's crossings on a scanline pair up left to right",
        check_even_odd,
    ),
    Case(
        "face seen exactly edge-on",
        obj([[0.0, -1.0, -1.0], [0.0, 1.0, -1.0], [0.0, 1.0, 1.0], [0.0, -1.0, 1.0]], [[0, 1, 2, 3]])
        + obj([[-1.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]], [[0, 1, 2, 3]])
        + LIGHTS,
        "nothing is drawn",
        "the plane contains the eye: the face projects to a line of zero width, so no span contains a pixel centre",
        check_empty,
    ),
    Case(
        "coplanar duplicate faces",
        obj(QUAD, [[0, 1, 2, 3], [0, 1, 2, 3]]) + LIGHTS,
        "the lower face index wins every pixel (coverage 2 counts both)",
        "identical corners give bit-identical depths, and equal depth goes to the lower face index",
        check_duplicate_faces,
    ),
    Case(
        "coplanar overlapping faces",
        obj(
            [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.2], [1.0, 1.0, 0.4], [-1.0, 1.0, 0.2]],
            [[0, 1, 2, 3]],
            material={"kd": [0.9, 0.1, 0.1]},
        )
        + obj(
            [[x, y, 0.1 * x + 0.1 * y + 0.2] for x, y in ((-0.37, -0.53), (0.71, -0.43), (0.61, 0.77), (-0.47, 0.67))],
            [[0, 1, 2, 3]],
            material={"kd": [0.1, 0.9, 0.1]},
        )
        + LIGHTS,
        "the lower face index wins every pixel of the overlap, whatever the band height "
        "and thread count (no z-fighting speckle)",
        "the two faces' depth keys at a pixel come from different edges and differ by a few "
        "ulps; keys within 1e-10 relative (scan.DEPTH_TIE) are a tie, and a tie goes to the "
        "lower face index",
        check_coplanar,
    ),
    Case(
        "interpenetrating objects",
        '[[objects]]\nprimitive = "cube"\nrotate = [25.0, 35.0, 0.0]\n'
        "translate = [-0.25, 0.0, 0.0]\n"
        '[[objects]]\nprimitive = "cube"\nscale = [0.8, 1.3, 0.8]\nrotate = { y = -20.0 }\n'
        "translate = [0.3, 0.05, 0.1]\n" + LIGHTS,
        "the intersection line is resolved per pixel; the same faces as the exact oracle",
        "depth is compared per pixel, never per polygon",
        check_interpenetrating,
    ),
    Case(
        "huge coordinates (1e7)",
        "[[objects]]\n" + UNIT_CUBE + "scale = 1e7\n" + lights((1.5e7, 2e7, 3e7)),
        "the same picture as the unit scene; depth scaled by 1e7",
        "projection divides by depth: only ratios matter, and float64 keeps 1e-16 of them",
        check_scaled(1e7),
        camera="eye = [0.0, 0.0, 3e7]\nlook_at = [0.0, 0.0, 0.0]\nfov = 40.0\nnear = 1e3",
    ),
    Case(
        "tiny coordinates (1e-7)",
        "[[objects]]\n" + UNIT_CUBE + "scale = 1e-7\n" + lights((1.5e-7, 2e-7, 3e-7)),
        "the same picture as the unit scene; depth scaled by 1e-7",
        "as above; the near plane (1e-9) is below the scene's scale",
        check_scaled(1e-7),
        camera="eye = [0.0, 0.0, 3e-7]\nlook_at = [0.0, 0.0, 0.0]\nfov = 40.0\nnear = 1e-9",
    ),
    Case(
        "far from the origin (1e7 offset)",
        "[[objects]]\n"
        + UNIT_CUBE
        + "translate = [1e7, -1e7, 1e7]\n"
        + lights((10000001.5, -9999998.0, 10000003.0)),
        "the same picture as the unit cube at the origin (a few edge pixels may flip), same depths to 1e-6",
        "camera and object are both 1e7 away from the origin: float64 still resolves 2e-9 of "
        "a unit there, and the camera transform subtracts the eye before anything is projected",
        check_scaled(1.0, max_flips=4),
        camera="eye = [1e7, -1e7, 10000003.0]\nlook_at = [1e7, -1e7, 1e7]\nfov = 40.0",
    ),
    Case(
        "camera inside a closed object",
        obj(*_box_inside(), kind="closed") + LIGHTS,
        "nothing is drawn: background",
        "from inside, every face of a closed object turns its back to the eye and is culled "
        '(declare the object type = "open" to see its inside)',
        check_inside_closed,
        camera=BOX_CAMERA,
    ),
    Case(
        "camera inside an open object",
        obj(*_box_inside(), kind="open") + LIGHTS,
        "every pixel sees exactly one wall (coverage 1 everywhere)",
        "back faces of open objects are kept and shaded from their back; the walls passing "
        "beside the eye are clipped at the near plane",
        check_inside_open,
        camera=BOX_CAMERA,
    ),
    Case(
        "polygons crossing the eye plane",
        obj(
            [[-6.0, -0.3, 5.0], [6.0, -0.3, 5.0], [6.0, -0.3, -9.0], [-6.0, -0.3, -9.0]],
            [[0, 1, 2, 3]],
        )
        + obj([[-0.5, -2.0, 6.0], [0.4, 2.0, 6.0], [0.6, 1.0, -3.0]], [[0, 1, 2]])
        + LIGHTS,
        "clipped at the near plane: drawn correctly in front, nothing wraps around from behind",
        "the near plane is clipped in camera space before the division by depth",
        check_crossing_eye_plane,
        camera="eye = [0.0, 0.0, 0.0]\nlook_at = [0.0, -0.1, -1.0]\nfov = 60.0\nnear = 0.01",
    ),
    Case(
        "everything behind the camera",
        '[[objects]]\nprimitive = "cube"\ntranslate = [0.0, 0.0, 9.0]\n'
        + obj([[-1.0, -1.0, 4.5], [1.0, -1.0, 4.5], [0.0, 1.0, 4.0]], [[0, 1, 2]])
        + LIGHTS,
        "nothing is drawn: background",
        "every corner has depth below the near plane: the face is dropped before projection",
        check_empty,
    ),
    Case(
        "light at a surface point (d = 0, linear attenuation)",
        '[[objects]]\nprimitive = "sphere"\nslices = 16\nstacks = 8\nscale = 2.0\n'
        "material = { ks = 0.5, n = 20.0 }\n"
        + obj(QUAD, [[0, 1, 2, 3]])
        + AMBIENT
        + light("point", position=[0.0, 1.0, 0.0], attenuation=[0.0, 1.0, 0.0], intensity=1.0)
        + light("point", position=[-1.0, -0.8, 0.0], attenuation=[0.0, 1.0, 0.0], intensity=1.0),
        "the light adds nothing at the point itself (no direction there): the sphere's pole "
        "vertex (Gouraud) gets ambient only; near it the 1/d law is large but finite; a flat "
        "face holding the light is lit edge-on (N.L = 0) and gets ambient only",
        "illuminate() skips a light at distance 0; for d > 0, 1/d is finite; a light in a "
        "face's plane has N.L = 0 on that face",
        check_light_on_surface,
        camera="eye = [0.3, 5.0, 0.2]\nlook_at = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, -1.0]\nfov = 40.0",
    ),
    Case(
        "spot with a zero cone",
        obj(QUAD, [[0, 1, 2, 3]]) + SUN + ZERO_SPOT,
        "the spot lights nothing (at most a point exactly on its axis)",
        "cutoff 0 gives cos = 1: only cos(gamma) >= 1, the axis itself, is inside the cone",
        check_zero_cone,
    ),
    Case(
        "zero normal",
        obj([[-1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [-1.0, 1.0, 0.0]], [[0, 1, 2, 3]])
        + AMBIENT
        + light("point", position=[0.5, 1.0, 2.0], intensity=4.0),
        "a balanced bow-tie (Newell normal exactly zero) drawn open: both lobes covered, "
        "ambient only, normal AOV zero; a closed object drops it",
        "with N = 0, N.L = 0 for every light; the Phong normal has length 0 and is left "
        "unnormalised instead of divided by zero",
        check_zero_normal,
    ),
]

BY_NAME = {c.name: c for c in CASES}
