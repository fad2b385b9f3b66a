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

# The columns of an edge's int record (``EdgeTable.ints``)
EDGE_POLY = 0  # its polygon
EDGE_FIRST = 1  # first scanline it is active on
EDGE_LAST = 2  # last scanline it is active on (inclusive)
EDGE_RANK = 3  # its rank in polygon order (the build's; the Y-bucket's ties)


class EdgeTable(NamedTuple):
    """Edges and their Y-bucket (plain data between the edge and scan stages).

    The edges are stored by first line, and within a line in the polygons' order: the scan
    enters each line's edges from one stretch of the rows, not from all over them (on a
    million faces, a line's few thousand entering edges were scattered over 200 MB).

    Each edge is two records: a float row, its ``start`` and ``step`` side by side, and an int
    row. An edge is written at its first line's place, far from the previous edge's, so that is
    two scattered writes per edge, where six arrays made six (docs/design.md has the measure).
    The scan reads an edge's start and step together when it enters, and its last line, step
    and polygon each line after.

    Attributes
    ----------
    rows : (E, 2 (2 + A)) float64
        ``start`` (columns ``:2 + A``) and ``step`` (the rest): at the centre of the edge's first
        line, x (column ``EDGE_X``), depth key (``EDGE_Z``) and the ``A`` attributes (from
        ``EDGE_ATTR``); then their increments per scanline.
    ints : (E, 4) int64
        Polygon (column ``EDGE_POLY``), first and last scanline the edge is active on
        (``EDGE_FIRST``, ``EDGE_LAST``, inclusive), and its rank in polygon order (``EDGE_RANK``).
    line_start : (H + 1,) int64, line_edge : (K,) int64
        The Y-bucket: edges entering scanline ``j`` (started there, or re-seeded at a band
        start) are ``line_edge[line_start[j]:line_start[j + 1]]``, sorted by the x at which
        they enter.

    ``poly``, ``first_line``, ``last_line``, ``start`` and ``step`` are views of those columns
    (in Python; a kernel reads the records). :func:`edge_table` builds one from such fields.
    """

    rows: np.ndarray
    ints: np.ndarray
    line_start: np.ndarray
    line_edge: np.ndarray

    @property
    def count(self) -> int:
        return len(self.ints)

    @property
    def n_columns(self) -> int:
        """Width of ``start`` and ``step``: 2 + the attributes."""
        return self.rows.shape[1] // 2

    @property
    def start(self) -> np.ndarray:
        return self.rows[:, : self.n_columns]

    @property
    def step(self) -> np.ndarray:
        return self.rows[:, self.n_columns :]

    @property
    def poly(self) -> np.ndarray:
        return self.ints[:, EDGE_POLY]

    @property
    def first_line(self) -> np.ndarray:
        return self.ints[:, EDGE_FIRST]

    @property
    def last_line(self) -> np.ndarray:
        return self.ints[:, EDGE_LAST]


def edge_table(poly, first_line, last_line, start, step, line_start, line_edge) -> EdgeTable:
    """An :class:`EdgeTable` of the given fields (its ``rank`` column: the edges' order)."""
    start = np.asarray(start, np.float64)
    ints = np.stack([poly, first_line, last_line, np.arange(len(start))], axis=1).astype(np.int64)
    rows = np.ascontiguousarray(np.concatenate([start, np.asarray(step, np.float64)], axis=1))
    return EdgeTable(rows, ints, np.asarray(line_start, np.int64), np.asarray(line_edge, np.int64))


def build_edge_table(
    polygons: RasterPolygons, *, height_px: int, band_height: int, edge_flag: np.ndarray | None = None
) -> EdgeTable:
    """Build the edges of every raster polygon and bucket them by entering scanline.

    ``edge_flag`` (N,) float64, per polygon vertex, is a value of the polygon's edge from that
    vertex to the next: carried as one more column after the attributes, constant along the
    edge (antialiasing's smooth edges: ``scan._mark_and_represent``). None: no such column.

    An edge reaching into a later band is bucketed again at that band's first scanline
    (``band_height`` scanlines per band), where the scan re-seeds it exactly. Large tables
    are built on every thread (:func:`_build_parallel`), with the same result bit for bit.
    """
    flag = np.zeros(0) if edge_flag is None else np.ascontiguousarray(edge_flag, np.float64)
    args = (
        polygons.poly_start, polygons.x_raster, polygons.y_raster, polygons.z_key, polygons.attr, flag,
        height_px, band_height,
    )  # fmt: skip
    if polygons.count < PARALLEL_MIN_ITEMS:
        arrays = _build(*args)
    else:
        arrays = _build_parallel(*args, CHUNK)
    return EdgeTable(*arrays)


@nb.njit(cache=True, error_model="numpy")
def _build(poly_start, xs, ys, zs, attr, flag, height, band_height):
    """Every polygon's edges and their Y-bucket, on one thread."""
    n_polys = len(poly_start) - 1
    places = np.zeros((1, height), np.int64)
    _count_lines(0, n_polys, poly_start, ys, height, places[0])
    line_first = _first_places(places)
    rows, ints = _edge_arrays(line_first[height], attr.shape[1] + (len(flag) > 0))
    poly, first, last, start, step, order = _edge_fields(rows, ints)
    _edge_range(
        0, n_polys, poly_start, xs, ys, zs, attr, flag, height, poly, first, last, start, step, places[0], 0, order
    )  # fmt: skip
    count, line_edge = _bucket(line_first, last, order, height, band_height)
    _sort_lines(0, height, count, line_edge, first, start, step)
    return rows, ints, count, line_edge


@nb.njit(cache=True, error_model="numpy", parallel=True)
def _build_parallel(poly_start, xs, ys, zs, attr, flag, height, band_height, chunk):
    """:func:`_build` on every thread: chunks of ``chunk`` polygons count their edges per first
    line, then write them straight into their places (each chunk's after the earlier chunks' on
    every line); the buckets are sorted line by line in parallel. The serial kernel's result,
    bit for bit."""
    n_polys = len(poly_start) - 1
    n_chunks = (n_polys + chunk - 1) // chunk
    places = np.zeros((n_chunks, height), np.int64)
    for c in nb.prange(n_chunks):
        _count_lines(c * chunk, min(n_polys, (c + 1) * chunk), poly_start, ys, height, places[c])
    before = np.zeros(n_chunks + 1, np.int64)  # edges of the earlier chunks: the original order
    for c in range(n_chunks):
        before[c + 1] = before[c] + places[c].sum()
    line_first = _first_places(places)
    rows, ints = _edge_arrays(line_first[height], attr.shape[1] + (len(flag) > 0))
    poly, first, last, start, step, order = _edge_fields(rows, ints)
    for c in nb.prange(n_chunks):
        _edge_range(c * chunk, min(n_polys, (c + 1) * chunk), poly_start, xs, ys, zs, attr, flag, height, poly, first,
                    last, start, step, places[c], before[c], order)  # fmt: skip
    count, line_edge = _bucket(line_first, last, order, height, band_height)
    line_chunk = 64
    for c in nb.prange((height + line_chunk - 1) // line_chunk):
        _sort_lines(c * line_chunk, min(height, (c + 1) * line_chunk), count, line_edge, first, start, step)
    return rows, ints, count, line_edge


@nb.njit(cache=True, error_model="numpy")
def _edge_arrays(n, n_attr):
    """The two records of ``n`` edges with ``n_attr`` attributes (:class:`EdgeTable`)."""
    return np.empty((n, 2 * (EDGE_ATTR + n_attr))), np.empty((n, 4), np.int64)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _edge_fields(rows, ints):
    """Views of the records' columns: (poly, first, last, start, step, rank)."""
    n_columns = rows.shape[1] // 2
    return (
        ints[:, EDGE_POLY], ints[:, EDGE_FIRST], ints[:, EDGE_LAST], rows[:, :n_columns], rows[:, n_columns:],
        ints[:, EDGE_RANK],
    )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _first_places(places):
    """Edges are stored by first line, and within a line in the polygons' order (chunk by
    chunk): ``places[c, j]`` in, chunk ``c``'s edge count on line ``j``; out, the place of its
    first such edge. Returns ``line_first`` (H + 1,): line ``j``'s edges are
    ``line_first[j]:line_first[j + 1]``."""
    n_chunks, height = places.shape
    line_first = np.zeros(height + 1, np.int64)
    total = 0
    for j in range(height):
        for c in range(n_chunks):
            entries = places[c, j]
            places[c, j] = total
            total += entries
        line_first[j + 1] = total
    return line_first


@nb.njit(cache=True, error_model="numpy", inline="always")
def _edge_lines(y_top, y_bottom, height):
    """The first and last scanline (centres at ``j + 0.5``) an edge from ``y_top`` down to
    ``y_bottom`` crosses, clamped to the image; ``last < first``: it crosses none."""
    return max(math.ceil(y_top - 0.5), 0), min(math.ceil(y_bottom - 0.5) - 1, height - 1)


@nb.njit(cache=True, error_model="numpy")
def _count_lines(p0, p1, poly_start, ys, height, per_line):
    """Add to ``per_line[j]`` the edges of polygons ``[p0, p1)`` that :func:`_edge_range` makes
    with first line ``j`` (the same test)."""
    for p in range(p0, p1):
        s, e = poly_start[p], poly_start[p + 1]
        for v in range(s, e):
            w = v + 1 if v + 1 < e else s
            y_top, y_bottom = min(ys[v], ys[w]), max(ys[v], ys[w])
            j0, j1 = _edge_lines(y_top, y_bottom, height)
            if j1 >= j0:
                per_line[j0] += 1


@nb.njit(cache=True, error_model="numpy")
def _edge_range(p0, p1, poly_start, xs, ys, zs, attr, flag, height, poly, first, last, start, step, place, rank, order):
    """The edges of polygons ``[p0, p1)``, each written at ``place[its first line]`` (which it
    advances); ``order`` gets each edge's rank in polygon order, from ``rank`` on. ``flag``
    (empty: none) is the per-edge column after the attributes (:func:`build_edge_table`)."""
    n_attr = attr.shape[1]
    flagged = len(flag) > 0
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
                n = place[j0]
                place[j0] += 1
                inv_dy = 1.0 / (ys[b] - ys[t])
                dy = (j0 + 0.5) - ys[t]  # from the top end to the first scanline centre
                poly[n] = p
                first[n] = j0
                last[n] = j1
                order[n] = rank
                rank += 1
                step[n, EDGE_X] = (xs[b] - xs[t]) * inv_dy
                step[n, EDGE_Z] = (zs[b] - zs[t]) * inv_dy
                start[n, EDGE_X] = xs[t] + dy * step[n, EDGE_X]
                start[n, EDGE_Z] = zs[t] + dy * step[n, EDGE_Z]
                for k in range(n_attr):
                    step[n, EDGE_ATTR + k] = (attr[b, k] - attr[t, k]) * inv_dy
                    start[n, EDGE_ATTR + k] = attr[t, k] + dy * step[n, EDGE_ATTR + k]
                if flagged:  # the edge from v to w, whichever end is on top
                    start[n, EDGE_ATTR + n_attr] = flag[v]
                    step[n, EDGE_ATTR + n_attr] = 0.0


@nb.njit(cache=True, error_model="numpy")
def _bucket(line_first, last, order, height, band_height):
    """The Y-bucket of edges stored by first line (:func:`_first_places`): each line's own
    edges, plus, at each band's first line, the earlier edges reaching into it; unsorted by x,
    but in polygon order (``order``) within a line, as the x sort's ties need."""
    # (a line's edges are one stretch of the rows: the band arithmetic once per line, not per edge)
    reentries = np.zeros(height + 1, np.int64)
    for j in range(height):
        next_band = (j // band_height + 1) * band_height
        for k in range(line_first[j], line_first[j + 1]):
            if last[k] >= next_band:  # (a stepped range divides: only for the few that reach on)
                for band_line in range(next_band, last[k] + 1, band_height):
                    reentries[band_line] += 1
    count = np.zeros(height + 1, np.int64)
    for j in range(height):
        count[j + 1] = count[j] + line_first[j + 1] - line_first[j] + reentries[j]
    line_edge = np.empty(count[height], np.int64)
    fill = np.empty(height, np.int64)
    for j in range(height):
        b = count[j]
        for k in range(line_first[j], line_first[j + 1]):
            line_edge[b] = k
            b += 1
        fill[j] = b
    for j in range(height):
        next_band = (j // band_height + 1) * band_height
        for k in range(line_first[j], line_first[j + 1]):
            if last[k] >= next_band:
                for band_line in range(next_band, last[k] + 1, band_height):
                    line_edge[fill[band_line]] = k
                    fill[band_line] += 1
    for j in range(0, height, band_height):  # a band's first line: its own and the re-seeded ones, merged
        if reentries[j] > 0:
            bucket = line_edge[count[j] : count[j + 1]]
            line_edge[count[j] : count[j + 1]] = bucket[np.argsort(order[bucket], kind="mergesort")]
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
