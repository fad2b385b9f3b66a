"""Watertightness (issue 5, part 2): every pixel centre inside a mesh is covered exactly once.

Property-based (hypothesis): random triangle fans, grids of quads (some split into triangles),
random ear-clipping triangulations of random polygons. Vertices sit on a quarter-pixel grid, so
they often fall exactly on pixel centres and on scanlines, and some are nudged by 2^-20 px to
make nearly horizontal and nearly vertical edges; meshes may reach past the image border (then
the clipper cuts them). The camera is parallel and maps world x, y to raster x, y exactly.

The expected coverage is computed in exact rational arithmetic with the top-left fill rule of
CONVENTIONS.md (a sample on a left or top edge is inside), face by face; a valid tessellation
sums to exactly 1 inside and 0 outside. The renderer's ``coverage`` AOV (spans covering each
pixel centre, at any depth) must equal it everywhere: a crack shows as 0, a double hit as 2.

Render modes: the suite is parametrised over :data:`RENDER_MODES`. The opaque kernel reads the
coverage AOV (spans per pixel centre); the layers kernel renders the mesh transparent
(``kt = 1/2``, colour 1, on a black background) and reads the coverage back from the image, so
a pixel the layer list holds twice (a seam: ``0.75`` instead of ``0.5``) or never counts as
such. The antialiased modes (``antialias = (m, n)``) read the coverage AOV, which then sums
the spans covering each of a pixel's ``m * n`` samples, against the exact coverage of the
samples summed the same way: every strategy runs through them unchanged. The shadow mode
(issue 9) makes the mesh a transparent black caster (``kt = 1/2``) of its shadow on a floor
behind it, under a sun shining along the view: each floor pixel is seen through the mesh's
layers and lit through its shadow volumes, ``2^-(layers + volumes)``, so a silhouette edge
counted twice or a crack between two faces' volumes shows as a wrong power of two.
"""

from __future__ import annotations

import math
import os
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import scanline
from tests.conftest import assert_finite

FULL = os.environ.get("STRESS_FULL") == "1"
EXAMPLES = 400 if FULL else 25
SIZE = 32  # a power of two: the parallel camera maps world to raster without rounding
Q = 4  # vertices on a 1/Q pixel grid
NUDGE = Fraction(1, 2**20)
HALF = Fraction(1, 2)

settings.register_profile(
    "watertight",
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=not FULL,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

CAMERA = f"""[camera]
eye = [0.0, 0.0, 10.0]
look_at = [0.0, 0.0, 0.0]
projection = "parallel"
view_height = {float(SIZE)}
width = {SIZE}
height = {SIZE}
"""

# (id, RenderOptions keywords, how to read the per-pixel coverage from a frame)
RENDER_MODES = [
    pytest.param({"band_height": 5, "threads": 2}, id="opaque-1x1-bands5"),
    pytest.param({"threads": 1}, id="opaque-1x1-default-bands"),
    pytest.param({"band_height": 5, "threads": 2, "layers": True}, id="layers-1x1-bands5"),
    pytest.param({"band_height": 5, "threads": 2, "antialias": (2, 2)}, id="opaque-2x2-bands5"),
    pytest.param({"threads": 1, "antialias": (3, 2)}, id="opaque-3x2"),
    pytest.param({"band_height": 5, "threads": 2, "shadow": True}, id="shadow-volumes-bands5"),
]


def _samples(options) -> tuple[int, int]:
    return tuple(options.get("antialias", (1, 1)))


# --- exact coverage ----------------------------------------------------------------------


def exact_coverage(points, faces, m: int = 1, rows: int = 1) -> np.ndarray:
    """Samples covered by each face, summed per pixel: rational arithmetic, top-left rule.

    ``m`` x ``rows`` samples per pixel at ``(i + (a + 1/2)/m, j + (b + 1/2)/rows)``: the pixel
    centres of the image ``m`` x ``rows`` times finer, summed back over each pixel's block.
    """
    cover = np.zeros((SIZE * rows, SIZE * m), np.int64)
    for face in faces:
        poly = [(points[v][0] * m, points[v][1] * rows) for v in face]
        n = len(poly)
        for j in range(SIZE * rows):
            y = j + HALF
            xs = []
            for k in range(n):
                (x0, y0), (x1, y1) = poly[k], poly[(k + 1) % n]
                if y0 > y1:
                    x0, y0, x1, y1 = x1, y1, x0, y0
                if y0 <= y < y1:  # top end in, bottom end out
                    xs.append(x0 + (y - y0) * (x1 - x0) / (y1 - y0))
            xs.sort()
            for xl, xr in zip(xs[0::2], xs[1::2], strict=True):
                # pixel i is in [xl, xr) when xl <= i + 1/2 < xr
                i0, i1 = max(math.ceil(xl - HALF), 0), min(math.ceil(xr - HALF), SIZE * m)
                if i1 > i0:
                    cover[j, i0:i1] += 1
    return cover.reshape(SIZE, rows, SIZE, m).sum(axis=(1, 3))


def outline_samples(points, faces, m: int = 1, rows: int = 1) -> np.ndarray:
    """Pixels with a sample (their centre when ``m = n = 1``) exactly on the mesh's outline (edges
    used by one face only).

    There the top-left rule decides, and the scan decides it on rounded values (an edge's
    ``dx`` is a rounded quotient, a clipped vertex an interpolated one): such a sample may go
    either way, but never to two faces, since no other face shares the edge.
    """
    count = {}
    for face in faces:
        for k in range(len(face)):
            key = frozenset((face[k], face[(k + 1) % len(face)]))
            count[key] = count.get(key, 0) + 1
    on = np.zeros((SIZE * rows, SIZE * m), bool)
    for key, n in count.items():
        if n != 1:
            continue
        (x0, y0), (x1, y1) = ((points[v][0] * m, points[v][1] * rows) for v in key)
        for j in range(SIZE * rows):
            y = j + HALF
            if not min(y0, y1) <= y <= max(y0, y1):
                continue
            if y0 == y1:  # horizontal, on this scanline: every centre between its ends
                for i in range(SIZE * m):
                    on[j, i] |= min(x0, x1) <= i + HALF <= max(x0, x1)
                continue
            x = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            i = x - HALF
            if i.denominator == 1 and 0 <= i < SIZE * m:
                on[j, int(i)] = True
    return on.reshape(SIZE, rows, SIZE, m).any(axis=(1, 3))


def cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


# --- strategies (raster coordinates as Fractions; y down) ------------------------------


@st.composite
def nudged(draw, q):
    """A quarter-grid coordinate, sometimes moved by 2^-20 px (nearly axis-parallel edges)."""
    value = Fraction(q, Q)
    return value + draw(st.sampled_from([0, 0, 0, NUDGE, -NUDGE]))


@st.composite
def star_polygon(draw, *, radius_max=16 * Q):
    """A polygon star-shaped about its centre ``c``, counter-clockwise on screen, and ``c``."""
    cx, cy = draw(st.integers(4 * Q, 28 * Q)), draw(st.integers(4 * Q, 28 * Q))
    count = draw(st.integers(3, 12))
    angles = sorted(
        draw(st.lists(st.integers(0, 359), min_size=count, max_size=count, unique=True))
    )
    rim = []
    for angle in angles:
        r = draw(st.integers(Q, radius_max))
        rim.append(
            (
                cx + round(r * math.cos(math.radians(angle))),
                cy + round(r * math.sin(math.radians(angle))),
            )
        )
    centre = (cx, cy)
    # star-shaped about the centre: every consecutive pair turns the same way by less than pi
    assume(len(set(rim)) == len(rim) and centre not in rim)
    assume(all(cross(centre, rim[k], rim[(k + 1) % len(rim)]) > 0 for k in range(len(rim))))
    return centre, rim


def _to_points(grid_points, draw):
    return [(draw(nudged(x)), draw(nudged(y))) for x, y in grid_points]


@st.composite
def triangle_fan(draw):
    centre, rim = draw(star_polygon())
    points = _to_points([centre, *rim], draw)
    n = len(rim)
    faces = [[0, 1 + k, 1 + (k + 1) % n] for k in range(n)]
    return points, faces


@st.composite
def quad_grid(draw):
    cols, rows = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    cell = draw(st.integers(2 * Q, 8 * Q))
    jitter = cell // 5
    x0, y0 = draw(st.integers(-4 * Q, 20 * Q)), draw(st.integers(-4 * Q, 20 * Q))
    grid = []
    for r in range(rows + 1):
        for c in range(cols + 1):
            dx, dy = draw(st.integers(-jitter, jitter)), draw(st.integers(-jitter, jitter))
            grid.append((x0 + c * cell + dx, y0 + r * cell + dy))
    points = _to_points(grid, draw)
    faces = []
    for r in range(rows):
        for c in range(cols):
            a, b = r * (cols + 1) + c, r * (cols + 1) + c + 1
            d, e = a + cols + 1, b + cols + 1
            split = draw(st.sampled_from(["quad", "quad", "diag", "anti"]))
            if split == "quad":
                faces.append([a, b, e, d])
            elif split == "diag":
                faces += [[a, b, e], [a, e, d]]
            else:
                faces += [[a, b, d], [b, e, d]]
    return points, faces


@st.composite
def triangulated_polygon(draw):
    """A random polygon cut into triangles by ear clipping, the ear chosen at random."""
    _, rim = draw(star_polygon())
    remaining = list(range(len(rim)))
    faces = []
    while len(remaining) > 3:
        ears = []
        for k in range(len(remaining)):
            a, b, c = (remaining[k - 1], remaining[k], remaining[(k + 1) % len(remaining)])
            if cross(rim[a], rim[b], rim[c]) <= 0:
                continue  # reflex or flat corner
            others = [rim[v] for v in remaining if v not in (a, b, c)]
            if any(
                cross(rim[a], rim[b], p) >= 0
                and cross(rim[b], rim[c], p) >= 0
                and cross(rim[c], rim[a], p) >= 0
                for p in others
            ):
                continue  # another vertex inside or on the ear
            ears.append(k)
        assume(ears)
        k = draw(st.sampled_from(ears))
        faces.append([remaining[k - 1], remaining[k], remaining[(k + 1) % len(remaining)]])
        del remaining[k]
    faces.append(remaining)
    return _to_points(rim, draw), faces


MESHES = {"fan": triangle_fan(), "grid": quad_grid(), "triangulation": triangulated_polygon()}


# --- the property ----------------------------------------------------------------------


def render_coverage(points, faces, options):
    """Render the mesh (flat, open, z varying per vertex) and return its per-pixel coverage.

    ``options["layers"]``: render it transparent and count the layers from the image instead
    of the coverage AOV (see the module docstring).
    """
    options = dict(options)
    layers = options.pop("layers", False)
    shadow = options.pop("shadow", False)
    material = '\nmaterial = { ka = 1.0, kd = 0.0, ks = 0.0, kt = 0.5 }\n[[lights]]\ntype = "ambient"\n' if layers else ""
    if shadow:  # a black see-through caster, a white floor behind it, a sun along the view
        material = (
            '\nmaterial = { ka = 0.0, kd = 0.0, ks = 0.0, kt = 0.5 }\n[render]\nshadows = "volumes"\n'
            "[[objects]]\npoints = [[-64.0, -64.0, -5.0], [64.0, -64.0, -5.0], [64.0, 64.0, -5.0], [-64.0, 64.0, -5.0]]\n"
            'faces = [[0, 1, 2, 3]]\nshading = "flat"\nmaterial = { ka = 0.0, kd = 1.0, ks = 0.0 }\n'
            '[[lights]]\ntype = "directional"\ndirection = [0.0, 0.0, -1.0]\n'
        )
    half = SIZE // 2
    world = [(float(x) - half, half - float(y), 0.125 * (k % 5)) for k, (x, y) in enumerate(points)]
    text = (
        CAMERA
        + "\n[[objects]]\npoints = ["
        + ", ".join(f"[{x!r}, {y!r}, {z!r}]" for x, y, z in world)
        + "]\nfaces = ["
        + ", ".join("[" + ", ".join(map(str, f)) + "]" for f in faces)
        + ']\ntype = "open"\nshading = "flat"\n'
        + material
    )
    # the mapping must be exact, or the comparison would test rounding, not the fill rule
    for (x, y), (wx, wy, _) in zip(points, world, strict=True):
        assert Fraction(wx + half) == x and Fraction(half - wy) == y
    scene = scanline.parse_scene(text)
    frame = scanline.render(scene, scanline.RenderOptions(aovs=("coverage",), **options))
    assert_finite(frame)
    if shadow:
        assert frame.plan.shadows == "volumes"
        halves = -np.log2(np.maximum(frame.rgb[..., 0].astype(np.float64), 2.0**-60))
        assert np.allclose(halves, np.rint(halves), atol=1e-4), "a shadow that is not a power of two"
        return np.rint(halves) / 2.0  # as many volumes crossed as layers seen: a whole number
    if not layers:
        return frame.aovs["coverage"]
    assert frame.plan.kernel == "layers"
    # n layers of kt = 1/2 over black: 1 - 2^-n (exact in float32 for the few n that occur)
    left = 1.0 - frame.rgb[..., 0].astype(np.float64)
    return np.rint(-np.log2(np.maximum(left, 2.0**-30))).astype(np.int64)


@pytest.mark.parametrize("options", RENDER_MODES)
@pytest.mark.parametrize("kind", list(MESHES))
def test_every_pixel_inside_is_covered_exactly_once(kind, options):
    @settings(settings.get_profile("watertight"))
    @given(mesh=MESHES[kind])
    def check(mesh):
        points, faces = mesh
        m, n = _samples(options)
        expected = exact_coverage(points, faces, m, n)
        assert expected.max() <= m * n, "the generator made overlapping faces"  # a test bug
        got = render_coverage(points, faces, options)
        outline = outline_samples(points, faces, m, n)
        # no double hit anywhere, no crack and the exact fill rule everywhere else: inside,
        # on shared edges (even exactly through pixel centres and samples) and outside
        doubles = np.argwhere(got > m * n)
        cracks = np.argwhere((expected == m * n) & (got < m * n) & ~outline)
        wrong = np.argwhere((got != expected) & ~outline)
        assert len(doubles) == 0, f"double hits at (row, col) {doubles[:5].tolist()}"
        assert len(cracks) == 0, f"cracks at (row, col) {cracks[:5].tolist()}"
        assert len(wrong) == 0, f"fill rule broken at (row, col) {wrong[:5].tolist()}"

    check()


def test_shared_vertex_on_a_pixel_centre_is_covered_once():
    """Eight triangles around a vertex exactly on the pixel centre (16.5, 16.5)."""
    centre = (Fraction(33, 2), Fraction(33, 2))
    rim = [(centre[0] + dx, centre[1] + dy) for dx, dy in
           [(5, 0), (5, 5), (0, 5), (-5, 5), (-5, 0), (-5, -5), (0, -5), (5, -5)]]  # fmt: skip
    points = [centre, *rim]
    faces = [[0, 1 + k, 1 + (k + 1) % 8] for k in range(8)]
    expected = exact_coverage(points, faces)
    assert expected[16, 16] == 1 and expected.sum() == 100
    for mode in RENDER_MODES:
        m, n = _samples(mode.values[0])
        assert (render_coverage(points, faces, mode.values[0]) == exact_coverage(points, faces, m, n)).all()


def test_shared_edge_clipped_at_the_border_stays_watertight():
    """Regression (found by the fan/triangulation strategies): two faces share an edge that
    leaves the image, and the centre (2.5, 0.5) lies exactly on it. The border clipper used to
    interpolate the new vertex from whichever end it met first, so the two faces got vertices
    an ulp apart and neither covered that centre; it now interpolates from the inside end."""
    big = 2**20
    points = [
        (Fraction(25, 4), Fraction(4)), (Fraction(31, 4), Fraction(17, 4)),
        (Fraction(19, 4), Fraction(9, 2)), (Fraction(13, 2), Fraction(6029311, big)),
        (Fraction(5), Fraction(4980735, big)), (Fraction(6553599, big), Fraction(6029311, big)),
        (Fraction(4718591, big), Fraction(5242879, big)), (Fraction(-2), Fraction(-15, 2)),
    ]  # fmt: skip
    faces = [[0, 1, 2], [7, 0, 2], [6, 7, 2], [4, 5, 6], [4, 6, 2], [2, 3, 4]]
    expected = exact_coverage(points, faces)
    assert expected[0, 2] == 1 and expected.max() == 1
    for mode in RENDER_MODES:
        m, n = _samples(mode.values[0])
        got = render_coverage(points, faces, mode.values[0])
        assert got[0, 2] == exact_coverage(points, faces, m, n)[0, 2]
        assert (got <= m * n).all()
