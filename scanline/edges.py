"""Edge table stage: the thesis' Y-bucket, split into bands of scanlines.

Every non-horizontal polygon edge that crosses at least one scanline centre becomes an entry
with its first and last scanline and, at its first scanline centre, its x, depth key and
attributes with their increments per scanline (thesis fig. 3.4). An edge is active on
scanline ``j`` when its top ``y_t`` and bottom ``y_b`` satisfy ``y_t <= j + 0.5 < y_b``:
the top end is inside and the bottom end is not (the top half of the top-left fill rule).

The image is cut into bands of ``band_height`` scanlines that the scan kernel processes in
parallel. An edge that starts above a band and reaches into it is bucketed again at the
band's first scanline and re-seeded there from its exact start values, so no band depends on
another and incremental error is bounded by the band height.

References
----------
Myers, A. J. (1975). An efficient visible surface program. Ohio State University, CGRG.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from . import kernel_cache  # noqa: F401  (first: the kernels' cache stamp, scanline/kernel_cache.py)
from .clip import CHUNK, PARALLEL_MIN_ITEMS, RasterPolygons

# The columns of an edge's ``start`` and ``step`` rows: one row type for entering, sorting and
# stepping, whatever the edge carries.
EDGE_X = 0  # raster x
EDGE_Z = 1  # depth key (affine in screen space)
EDGE_ATTR = 2  # first attribute column; the plan's AttributeLayout names the attributes


class EdgeTable(NamedTuple):
    """Edges and their Y-bucket (plain data between the edge and scan stages).

    Attributes
    ----------
    poly : (E,) int64
        Polygon of every edge.
    first_line, last_line : (E,) int64
        First and last scanline the edge is active on (inclusive).
    start : (E, 2 + A) float64
        At the centre of ``first_line``: x (column ``EDGE_X``), depth key (``EDGE_Z``) and the
        ``A`` attributes (from ``EDGE_ATTR``).
    step : (E, 2 + A) float64
        Their increments per scanline.
    line_start : (H + 1,) int64, line_edge : (K,) int64
        The Y-bucket: edges entering scanline ``j`` (started there, or re-seeded at a band
        start) are ``line_edge[line_start[j]:line_start[j + 1]]``, sorted by the x at which
        they enter.
    """

    poly: np.ndarray
    first_line: np.ndarray
    last_line: np.ndarray
    start: np.ndarray
    step: np.ndarray
    line_start: np.ndarray
    line_edge: np.ndarray

    @property
    def count(self) -> int:
        return len(self.poly)


def build_edge_table(polygons: RasterPolygons, *, height_px: int, band_height: int) -> EdgeTable:
    """Build the edges of every raster polygon and bucket them by entering scanline.

    An edge reaching into a later band is bucketed again at that band's first scanline
    (``band_height`` scanlines per band), where the scan re-seeds it exactly. Large tables
    are built on every thread (:func:`_build_parallel`), with the same result bit for bit.
    """
    args = (
        polygons.poly_start, polygons.x_raster, polygons.y_raster, polygons.z_key, polygons.attr,
        height_px, band_height,
    )  # fmt: skip
    if polygons.count < PARALLEL_MIN_ITEMS:
        arrays = _build(*args)
    else:
        arrays = _build_parallel(*args, CHUNK)
    return EdgeTable(*arrays)


@nb.njit(cache=True, error_model="numpy")
def _build(poly_start, xs, ys, zs, attr, height, band_height):
    """Every polygon's edges and their Y-bucket, on one thread."""
    n_attr = attr.shape[1]
    cap = len(xs)  # a polygon has at most as many edges as vertices
    poly = np.empty(cap, np.int64)
    first = np.empty(cap, np.int64)
    last = np.empty(cap, np.int64)
    start = np.empty((cap, EDGE_ATTR + n_attr))
    step = np.empty((cap, EDGE_ATTR + n_attr))
    n = _edge_range(0, len(poly_start) - 1, poly_start, xs, ys, zs, attr, height, poly, first, last, start, step, 0)
    first, start, step = first[:n].copy(), start[:n].copy(), step[:n].copy()
    count, line_edge = _bucket(first, last[:n], height, band_height)
    _sort_lines(0, height, count, line_edge, first, start, step)
    return poly[:n].copy(), first, last[:n].copy(), start, step, count, line_edge


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _build_parallel(poly_start, xs, ys, zs, attr, height, band_height, chunk):
    """:func:`_build` on every thread: chunks of ``chunk`` polygons count their edges, then write
    them straight into their own stretch of the arrays, in chunk order (no packing copy: on a
    million faces the edge rows are a few hundred megabytes); the buckets are sorted line by
    line in parallel. The serial kernel's result, bit for bit."""
    n_polys = len(poly_start) - 1
    n_attr = attr.shape[1]
    n_chunks = (n_polys + chunk - 1) // chunk
    made = np.zeros(n_chunks, np.int64)
    for c in nb.prange(n_chunks):
        made[c] = _edge_count(c * chunk, min(n_polys, (c + 1) * chunk), poly_start, ys, height)
    before = np.zeros(n_chunks + 1, np.int64)
    for c in range(n_chunks):
        before[c + 1] = before[c] + made[c]
    n = before[n_chunks]
    poly_out = np.empty(n, np.int64)
    first_out = np.empty(n, np.int64)
    last_out = np.empty(n, np.int64)
    start_out = np.empty((n, EDGE_ATTR + n_attr))
    step_out = np.empty((n, EDGE_ATTR + n_attr))
    for c in nb.prange(n_chunks):
        p0, p1 = c * chunk, min(n_polys, (c + 1) * chunk)
        _edge_range(p0, p1, poly_start, xs, ys, zs, attr, height, poly_out, first_out, last_out, start_out, step_out,
                    before[c])  # fmt: skip
    count, line_edge = _bucket_parallel(first_out, last_out, height, band_height, chunk)
    line_chunk = 64
    for c in nb.prange((height + line_chunk - 1) // line_chunk):
        _sort_lines(c * line_chunk, min(height, (c + 1) * line_chunk), count, line_edge, first_out, start_out, step_out)
    return poly_out, first_out, last_out, start_out, step_out, count, line_edge


@nb.njit(cache=True, error_model="numpy", inline="always")
def _edge_lines(y_top, y_bottom, height):
    """The first and last scanline (centres at ``j + 0.5``) an edge from ``y_top`` down to
    ``y_bottom`` crosses, clamped to the image; ``last < first``: it crosses none."""
    return max(math.ceil(y_top - 0.5), 0), min(math.ceil(y_bottom - 0.5) - 1, height - 1)


@nb.njit(cache=True, error_model="numpy")
def _edge_count(p0, p1, poly_start, ys, height):
    """How many edges :func:`_edge_range` makes of polygons ``[p0, p1)`` (the same test)."""
    n = 0
    for p in range(p0, p1):
        s, e = poly_start[p], poly_start[p + 1]
        for v in range(s, e):
            w = v + 1 if v + 1 < e else s
            y_top, y_bottom = min(ys[v], ys[w]), max(ys[v], ys[w])
            j0, j1 = _edge_lines(y_top, y_bottom, height)
            n += j1 >= j0
    return n


@nb.njit(cache=True, error_model="numpy")
def _edge_range(p0, p1, poly_start, xs, ys, zs, attr, height, poly, first, last, start, step, base):
    """The edges of polygons ``[p0, p1)``, written from entry ``base`` on; returns how many."""
    n_attr = attr.shape[1]
    n = base
    for p in range(p0, p1):
        s, e = poly_start[p], poly_start[p + 1]
        for v in range(s, e):
            w = v + 1 if v + 1 < e else s
            if ys[v] <= ys[w]:
                t, b = v, w
            else:
                t, b = w, v
            j0, j1 = _edge_lines(ys[t], ys[b], height)
            if j1 >= j0:  # else horizontal, or between two scanline centres
                inv_dy = 1.0 / (ys[b] - ys[t])
                dy = (j0 + 0.5) - ys[t]  # from the top end to the first scanline centre
                poly[n] = p
                first[n] = j0
                last[n] = j1
                step[n, EDGE_X] = (xs[b] - xs[t]) * inv_dy
                step[n, EDGE_Z] = (zs[b] - zs[t]) * inv_dy
                start[n, EDGE_X] = xs[t] + dy * step[n, EDGE_X]
                start[n, EDGE_Z] = zs[t] + dy * step[n, EDGE_Z]
                for k in range(n_attr):
                    step[n, EDGE_ATTR + k] = (attr[b, k] - attr[t, k]) * inv_dy
                    start[n, EDGE_ATTR + k] = attr[t, k] + dy * step[n, EDGE_ATTR + k]
                n += 1
    return n - base


@nb.njit(cache=True, error_model="numpy")
def _bucket(first, last, height, band_height):
    """The Y-bucket of edges (their first and last scanlines): an entry where each edge
    starts, plus one at each later band it reaches; unsorted within a line."""
    n = len(first)
    count = np.zeros(height + 1, np.int64)
    for k in range(n):
        count[first[k] + 1] += 1
        for band in range(first[k] // band_height + 1, last[k] // band_height + 1):
            count[band * band_height + 1] += 1
    for j in range(height):
        count[j + 1] += count[j]
    line_edge = np.empty(count[height], np.int64)
    fill = count[:-1].copy()
    for k in range(n):
        line_edge[fill[first[k]]] = k
        fill[first[k]] += 1
        for band in range(first[k] // band_height + 1, last[k] // band_height + 1):
            j = band * band_height
            line_edge[fill[j]] = k
            fill[j] += 1
    return count, line_edge


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _bucket_parallel(first, last, height, band_height, chunk):
    """:func:`_bucket` on every thread: chunks of ``chunk`` edges count their entries per line,
    each chunk then fills its own places of every line, after the earlier chunks' (the serial
    kernel's order: within a line, by edge)."""
    n = len(first)
    n_chunks = (n + chunk - 1) // chunk
    per_chunk = np.zeros((n_chunks, height), np.int64)  # entries of chunk c on line j
    for c in nb.prange(n_chunks):
        for k in range(c * chunk, min(n, (c + 1) * chunk)):
            per_chunk[c, first[k]] += 1
            for band in range(first[k] // band_height + 1, last[k] // band_height + 1):
                per_chunk[c, band * band_height] += 1
    count = np.zeros(height + 1, np.int64)
    for j in range(height):
        total = count[j]
        for c in range(n_chunks):  # each chunk's first place on line j
            entries = per_chunk[c, j]
            per_chunk[c, j] = total
            total += entries
        count[j + 1] = total
    line_edge = np.empty(count[height], np.int64)
    for c in nb.prange(n_chunks):
        fill = per_chunk[c]
        for k in range(c * chunk, min(n, (c + 1) * chunk)):
            line_edge[fill[first[k]]] = k
            fill[first[k]] += 1
            for band in range(first[k] // band_height + 1, last[k] // band_height + 1):
                j = band * band_height
                line_edge[fill[j]] = k
                fill[j] += 1
    return count, line_edge


@nb.njit(cache=True, error_model="numpy")
def _sort_lines(j0, j1, count, line_edge, first, start, step):
    """Sort the buckets of lines ``[j0, j1)`` by the x their edges enter at (stable), so the
    scan merges them in one pass."""
    x_enter = np.empty(0)
    for j in range(j0, j1):
        b0, b1 = count[j], count[j + 1]
        if b1 - b0 > 1:
            if len(x_enter) < b1 - b0:
                x_enter = np.empty(max(b1 - b0, 2 * len(x_enter)))
            for k in range(b1 - b0):
                e = line_edge[b0 + k]
                x_enter[k] = start[e, EDGE_X] + (j - first[e]) * step[e, EDGE_X]
            _sort_bucket(x_enter, line_edge, b0, b1)


@nb.njit(cache=True, error_model="numpy")
def _sort_bucket(x_enter, line_edge, b0, b1):
    """Stable sort of ``line_edge[b0:b1]`` by ``x_enter[:b1 - b0]``.

    A mesh's faces come in surface order, so a bucket is nearly sorted: each face's edges out
    of order with each other, few far moves (the million-face terrain: 18% of neighbours out of
    order, none more than a few places). Insertion sort does that in one pass; past a budget of
    moves it hands the rest to a merge sort. Both are stable, and insertion never moves an
    equal key past another, so the result is the one stable order whichever finishes.
    """
    n = b1 - b0
    budget = 8 * n
    for k in range(1, n):
        x, e = x_enter[k], line_edge[b0 + k]
        i = k
        while i > 0 and x_enter[i - 1] > x:
            x_enter[i] = x_enter[i - 1]
            line_edge[b0 + i] = line_edge[b0 + i - 1]
            i -= 1
        x_enter[i] = x
        line_edge[b0 + i] = e
        budget -= k - i
        if budget < 0:
            order = np.argsort(x_enter[:n], kind="mergesort")
            line_edge[b0:b1] = line_edge[b0:b1][order]
            return
