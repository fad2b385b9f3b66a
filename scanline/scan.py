"""Scan stage: Myers' scanline Z-buffer over bands of scanlines, with per-pixel shading.

For every scanline of a band (thesis figs. 3.6, 5.9, 5.12):

1. edges entering the line are added to the active edge list (LAA), seeded exactly, in the
   x order their bucket was sorted in;
2. the list is kept sorted by x: the carried-over edges by insertion sort (one pass when
   coherence holds; only edges that crossed move), then the entering ones merged in;
3. walking the list, each polygon's crossings pair up into spans (even-odd: concave
   polygons give several spans on one line);
4. the line buffer keeps, per pixel, the nearest span (the Z-buffer test on one line);
   pixel ``i`` belongs to a span ``[x_l, x_r)`` when ``x_l <= i + 0.5 < x_r`` (the left half
   of the top-left fill rule). Depths equal to within ``DEPTH_TIE`` (relative) go to the lower
   face index, so z-fighting of coplanar faces is deterministic and independent of thread
   count and band height;
5. each visible pixel is shaded once: flat colour, Gouraud colour interpolated along the
   span, or the Phong normal interpolated and the model evaluated at the pixel's exact
   surface point (on the pixel's camera ray, at its depth);
6. active edges step to the next line by their increments (coherence), and ended edges drop.

The per-pixel visibility record is a span index, so the layer lists of transparency, the
subpixel coverage of antialiasing and the shadow spans of shadow volumes attach to step 4
without touching the others; an opaque scene runs exactly these six steps.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .illumination import illuminate

DEPTH_TIE = 1e-10  # relative depth-key difference below which two surfaces tie

# view packing (see View.as_array): world_from_camera[:3, :] in 0-11, then the rest
_PERSPECTIVE, _X_SCALE, _Y_SCALE, _WIDTH, _HEIGHT, _NEAR = 12, 13, 14, 15, 16, 17
_EYE, _FORWARD = 18, 21
_INV_X_SCALE, _INV_Y_SCALE = 24, 25


@nb.njit(cache=True, error_model="numpy", parallel=True)
def scan_bands(
    e_poly, e_first, e_last, e_x0, e_z0, e_dx, e_dz, e_a0, e_da, line_start, line_edge,
    band_height, n_threads, n_polys, poly_face, face_object, face_side, object_shading, face_rgb,
    n_face, lights, view, camera_from_world, normal_slot, background,
    out_rgb, out_depth, out_normal, out_object, out_face, out_coverage,
):  # fmt: skip
    """Resolve visibility and shade every pixel of the image, band by band.

    Every pixel of ``out_rgb`` (H, W, 3) and of the AOVs asked for is written (the background
    (3,), depth 0, normal 0, ids -1 where nothing is seen), so they may come uninitialised or
    hold a previous frame; ``out_coverage`` accumulates and must come zeroed. The AOV outputs
    ``out_depth`` (H, W), ``out_normal`` (H, W, 3), ``out_object`` and ``out_face`` (H, W) are
    written only when their first dimension is not zero (pass ``(0, 0)`` arrays to skip them),
    and so is the diagnostic ``out_coverage`` (H, W): how many spans cover each pixel centre,
    whatever their depth (1 everywhere inside a watertight mesh seen from outside).
    ``normal_slot`` is the attribute column of the interpolated normal of Gouraud polygons
    (-1 when not carried).
    """
    n_bands = (out_rgb.shape[0] + band_height - 1) // band_height
    n_workers = min(n_threads, n_bands)
    for worker in nb.prange(n_workers):
        _scan_worker(
            worker, n_workers, e_poly, e_first, e_last, e_x0, e_z0, e_dx, e_dz, e_a0, e_da,
            line_start, line_edge, band_height, n_polys, poly_face, face_object, face_side,
            object_shading, face_rgb, n_face, lights, view, camera_from_world, normal_slot,
            background, out_rgb, out_depth, out_normal, out_object, out_face, out_coverage,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def scan_bands_serial(
    e_poly, e_first, e_last, e_x0, e_z0, e_dx, e_dz, e_a0, e_da, line_start, line_edge,
    band_height, n_threads, n_polys, poly_face, face_object, face_side, object_shading, face_rgb,
    n_face, lights, view, camera_from_world, normal_slot, background,
    out_rgb, out_depth, out_normal, out_object, out_face, out_coverage,
):  # fmt: skip
    """:func:`scan_bands` on the calling thread alone (small images: no thread wake-up)."""
    n_bands = (out_rgb.shape[0] + band_height - 1) // band_height
    n_workers = min(n_threads, n_bands)
    for worker in range(n_workers):
        _scan_worker(
            worker, n_workers, e_poly, e_first, e_last, e_x0, e_z0, e_dx, e_dz, e_a0, e_da,
            line_start, line_edge, band_height, n_polys, poly_face, face_object, face_side,
            object_shading, face_rgb, n_face, lights, view, camera_from_world, normal_slot,
            background, out_rgb, out_depth, out_normal, out_object, out_face, out_coverage,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _scan_worker(
    worker, n_workers, e_poly, e_first, e_last, e_x0, e_z0, e_dx, e_dz, e_a0, e_da,
    line_start, line_edge, band_height, n_polys, poly_face, face_object, face_side,
    object_shading, face_rgb, n_face, lights, view, camera_from_world, normal_slot,
    background, out_rgb, out_depth, out_normal, out_object, out_face, out_coverage,
):  # fmt: skip
    """Worker ``worker`` of ``n_workers`` scans every ``n_workers``-th band."""
    height, width = out_rgb.shape[0], out_rgb.shape[1]
    n_bands = (height + band_height - 1) // band_height
    # the open-crossing table is reused from band to band: every line closes all it opens
    open_slot = np.full(n_polys, -1, np.int64)
    for band in range(worker, n_bands, n_workers):
        _scan_band(
            open_slot, band * band_height, min(height, (band + 1) * band_height),
            e_poly, e_first, e_last, e_x0, e_z0, e_dx, e_dz, e_a0, e_da, line_start,
            line_edge, poly_face, face_object, face_side, object_shading, face_rgb, n_face,
            lights, view, camera_from_world, normal_slot, background,
            out_rgb, out_depth, out_normal, out_object, out_face, out_coverage, width,
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _scan_band(
    open_slot, line_begin, line_end, e_poly, e_first, e_last, e_x0, e_z0, e_dx, e_dz, e_a0,
    e_da, line_start, line_edge, poly_face, face_object, face_side, object_shading,
    face_rgb, n_face, lights, view, camera_from_world, normal_slot, background,
    out_rgb, out_depth, out_normal, out_object, out_face, out_coverage, width,
):  # fmt: skip
    n_attr = e_a0.shape[1]
    (
        kind_of, position, direction, intensity, attenuation, exponent, cos_cutoff, flaps,
        ambient, object_light_start, object_light, ka, kd, ks, shininess_of, specular_phong,
    ) = lights  # once, outside the loops (see illuminate)
    capacity = line_start[line_end] - line_start[line_begin]
    # the active edge list, kept sorted by x
    act_edge = np.empty(capacity, np.int64)
    act_x = np.empty(capacity)
    act_z = np.empty(capacity)
    act_a = np.empty((capacity, n_attr))
    tmp_edge = np.empty(capacity, np.int64)  # scratch for merging entering edges in
    tmp_x = np.empty(capacity)
    tmp_z = np.empty(capacity)
    tmp_a = np.empty((capacity, n_attr))
    n_active = 0
    # spans of the current line
    span_cap = capacity // 2 + 1
    span_poly = np.empty(span_cap, np.int64)
    span_xl = np.empty(span_cap)
    span_xr = np.empty(span_cap)
    span_inv_width = np.empty(span_cap)
    span_zl = np.empty(span_cap)
    span_zr = np.empty(span_cap)
    span_al = np.empty((span_cap, n_attr))
    span_ar = np.empty((span_cap, n_attr))
    # the line buffer
    line_z = np.empty(width)
    line_span = np.empty(width, np.int64)
    want_depth = out_depth.shape[0] > 0
    want_normal = out_normal.shape[0] > 0
    want_ids = out_object.shape[0] > 0
    want_coverage = out_coverage.shape[0] > 0
    bg_r, bg_g, bg_b = background[0], background[1], background[2]
    # the view as scalars, once: an array handed to an inlined helper inside the pixel loop
    # costs reference counting per pixel (10x on a Gouraud frame)
    perspective = view[_PERSPECTIVE] != 0.0
    two_over_width, two_over_height = 2.0 / view[_WIDTH], 2.0 / view[_HEIGHT]
    inv_x_scale, inv_y_scale = view[_INV_X_SCALE], view[_INV_Y_SCALE]
    w00, w01, w02, w03 = view[0], view[1], view[2], view[3]
    w10, w11, w12, w13 = view[4], view[5], view[6], view[7]
    w20, w21, w22, w23 = view[8], view[9], view[10], view[11]
    ex, ey, ez = view[_EYE], view[_EYE + 1], view[_EYE + 2]
    fx, fy, fz = view[_FORWARD], view[_FORWARD + 1], view[_FORWARD + 2]
    c00, c01, c02 = camera_from_world[0, 0], camera_from_world[0, 1], camera_from_world[0, 2]
    c10, c11, c12 = camera_from_world[1, 0], camera_from_world[1, 1], camera_from_world[1, 2]
    c20, c21, c22 = camera_from_world[2, 0], camera_from_world[2, 1], camera_from_world[2, 2]

    for j in range(line_begin, line_end):
        # 1. add the edges entering this line, seeded from their exact start values
        n_old = n_active
        n_active = enter_edges(
            j, line_start, line_edge, e_first, e_x0, e_z0, e_dx, e_dz, e_a0, e_da,
            act_edge, act_x, act_z, act_a, n_active,
        )  # fmt: skip
        if n_active == 0:
            # nothing on this line: background colour, depth 0, normal 0, ids -1
            out_rgb[j, :, 0], out_rgb[j, :, 1], out_rgb[j, :, 2] = bg_r, bg_g, bg_b
            if want_depth:
                out_depth[j, :] = 0.0
            if want_ids:
                out_object[j, :] = -1
                out_face[j, :] = -1
            if want_normal:
                out_normal[j, :, :] = 0.0
            continue

        # 2. keep the list sorted by x (insertion sort: one pass when nothing crossed)
        sort_active(act_edge, act_x, act_z, act_a, n_old, n_active, tmp_edge, tmp_x, tmp_z, tmp_a)

        # 3. pair each polygon's crossings into spans (even-odd rule)
        n_spans = 0
        for a in range(n_active):
            p = e_poly[act_edge[a]]
            o = open_slot[p]
            open_slot[p] = a if o < 0 else -1
            if o >= 0:  # the span of polygon p between active slots o and a
                span_poly[n_spans] = p
                span_xl[n_spans], span_xr[n_spans] = act_x[o], act_x[a]
                width_x = act_x[a] - act_x[o]
                span_inv_width[n_spans] = 1.0 / width_x if width_x > 0.0 else 0.0
                span_zl[n_spans], span_zr[n_spans] = act_z[o], act_z[a]
                for q in range(n_attr):
                    span_al[n_spans, q] = act_a[o, q]
                    span_ar[n_spans, q] = act_a[a, q]
                n_spans += 1
        for a in range(n_active):  # an odd crossing count cannot happen; never carry one over
            open_slot[e_poly[act_edge[a]]] = -1

        # 4. depth-resolve the spans into the line buffer: the nearest wins
        line_z[:] = np.inf
        line_span[:] = -1
        for s in range(n_spans):
            xl, xr = span_xl[s], span_xr[s]
            i0 = max(math.ceil(xl - 0.5), 0)
            i1 = min(math.ceil(xr - 0.5), width)
            # (an empty span runs the loops below zero times: no early exit needed)
            dzdx = (span_zr[s] - span_zl[s]) * span_inv_width[s]
            face = poly_face[span_poly[s]]
            if want_coverage:
                for i in range(i0, i1):
                    out_coverage[j, i] += 1
            for i in range(i0, i1):
                z = span_zl[s] + (i + 0.5 - xl) * dzdx
                current = line_span[i]
                nearer = current < 0
                if not nearer:
                    # depths within DEPTH_TIE of each other are a tie: coplanar faces reach the
                    # same plane through different edges, a few ulps apart
                    tie = DEPTH_TIE * abs(line_z[i])
                    nearer = z < line_z[i] - tie or (
                        z <= line_z[i] + tie and face < poly_face[span_poly[current]]
                    )
                if nearer:
                    line_z[i] = z
                    line_span[i] = s

        # 5. shade every visible pixel once
        # (no `continue` in the per-pixel loops: an early exit makes Numba keep reference
        # counting of the kernel's arrays inside the loop)
        for i in range(width):
            s = line_span[i]
            if s >= 0:
                face = poly_face[span_poly[s]]
                obj = face_object[face]
                technique = object_shading[obj]
                z_key = line_z[i]
                depth = -1.0 / z_key if perspective else z_key
                # where the pixel centre lies along its span: screen-space interpolation
                xl = span_xl[s]
                t = (i + 0.5 - xl) * span_inv_width[s]
                nx = ny = nz = 0.0
                if technique == 0:
                    r, g, b = face_rgb[face, 0], face_rgb[face, 1], face_rgb[face, 2]
                    side = face_side[face]
                    nx, ny, nz = side * n_face[face, 0], side * n_face[face, 1], side * n_face[face, 2]
                elif technique == 1:
                    r = span_al[s, 0] + t * (span_ar[s, 0] - span_al[s, 0])
                    g = span_al[s, 1] + t * (span_ar[s, 1] - span_al[s, 1])
                    b = span_al[s, 2] + t * (span_ar[s, 2] - span_al[s, 2])
                    if normal_slot >= 0:
                        q = normal_slot
                        nx = span_al[s, q] + t * (span_ar[s, q] - span_al[s, q])
                        ny = span_al[s, q + 1] + t * (span_ar[s, q + 1] - span_al[s, q + 1])
                        nz = span_al[s, q + 2] + t * (span_ar[s, q + 2] - span_al[s, q + 2])
                else:
                    nx = span_al[s, 0] + t * (span_ar[s, 0] - span_al[s, 0])
                    ny = span_al[s, 1] + t * (span_ar[s, 1] - span_al[s, 1])
                    nz = span_al[s, 2] + t * (span_ar[s, 2] - span_al[s, 2])
                    length2 = nx * nx + ny * ny + nz * nz
                    if length2 > 0.0:
                        inv = 1.0 / math.sqrt(length2)
                        nx, ny, nz = nx * inv, ny * inv, nz * inv
                    # the pixel's camera ray (z = -1) and its surface point at the pixel's depth
                    rx = ((i + 0.5) * two_over_width - 1.0) * inv_x_scale
                    ry = (1.0 - (j + 0.5) * two_over_height) * inv_y_scale
                    if perspective:
                        # world ray direction; the viewer lies straight back along it
                        dx = w00 * rx + w01 * ry - w02
                        dy = w10 * rx + w11 * ry - w12
                        dz = w20 * rx + w21 * ry - w22
                        px, py, pz = ex + depth * dx, ey + depth * dy, ez + depth * dz
                        inv = -1.0 / math.sqrt(rx * rx + ry * ry + 1.0)  # |R d| = |d|
                        vx, vy, vz = dx * inv, dy * inv, dz * inv
                    else:
                        px = w00 * rx + w01 * ry - w02 * depth + w03
                        py = w10 * rx + w11 * ry - w12 * depth + w13
                        pz = w20 * rx + w21 * ry - w22 * depth + w23
                        vx, vy, vz = -fx, -fy, -fz
                    r, g, b = illuminate(
                        px, py, pz, nx, ny, nz, vx, vy, vz, obj, kind_of, position, direction,
                        intensity, attenuation, exponent, cos_cutoff, flaps, ambient,
                        object_light_start, object_light, ka, kd, ks, shininess_of, specular_phong,
                    )  # fmt: skip
                out_rgb[j, i, 0], out_rgb[j, i, 1], out_rgb[j, i, 2] = r, g, b
                if want_depth:
                    out_depth[j, i] = depth
                if want_ids:
                    out_object[j, i] = obj
                    out_face[j, i] = face
                if want_normal:
                    # the shading normal in camera space
                    vnx = c00 * nx + c01 * ny + c02 * nz
                    vny = c10 * nx + c11 * ny + c12 * nz
                    vnz = c20 * nx + c21 * ny + c22 * nz
                    length2 = vnx * vnx + vny * vny + vnz * vnz
                    inv = 1.0 / math.sqrt(length2) if length2 > 0.0 else 0.0
                    out_normal[j, i, 0], out_normal[j, i, 1], out_normal[j, i, 2] = vnx * inv, vny * inv, vnz * inv
            else:
                # nothing seen: background colour, depth 0, normal 0, ids -1
                out_rgb[j, i, 0], out_rgb[j, i, 1], out_rgb[j, i, 2] = bg_r, bg_g, bg_b
                if want_depth:
                    out_depth[j, i] = 0.0
                if want_ids:
                    out_object[j, i] = -1
                    out_face[j, i] = -1
                if want_normal:
                    out_normal[j, i, 0], out_normal[j, i, 1], out_normal[j, i, 2] = 0.0, 0.0, 0.0

        # 6. step the active edges to the next line; drop those that end here
        n_active = advance_active(j, e_last, e_dx, e_dz, e_da, act_edge, act_x, act_z, act_a, n_active)


@nb.njit(cache=True, error_model="numpy", inline="always")
def enter_edges(
    j, line_start, line_edge, e_first, e_x0, e_z0, e_dx, e_dz, e_a0, e_da,
    act_edge, act_x, act_z, act_a, n_active,
):  # fmt: skip
    """Append the edges of line ``j``'s bucket to the active list; return its new length.

    An edge entering at a band start is seeded from its exact start values, not stepped.
    """
    n_attr = act_a.shape[1]
    for k in range(line_start[j], line_start[j + 1]):
        e = line_edge[k]
        steps = j - e_first[e]
        act_edge[n_active] = e
        act_x[n_active] = e_x0[e] + steps * e_dx[e]
        act_z[n_active] = e_z0[e] + steps * e_dz[e]
        for q in range(n_attr):
            act_a[n_active, q] = e_a0[e, q] + steps * e_da[e, q]
        n_active += 1
    return n_active


@nb.njit(cache=True, error_model="numpy", inline="always")
def _insertion_sort(act_edge, act_x, act_z, act_a, begin, end):
    """Insertion sort of slots [begin, end) by x: one pass when they are already in order."""
    n_attr = act_a.shape[1]
    for a in range(begin + 1, end):
        if act_x[a] < act_x[a - 1]:
            e, x, z = act_edge[a], act_x[a], act_z[a]
            b = a
            while b > begin and act_x[b - 1] > x:
                b -= 1
            # rotate slots b..a right by one, attributes included
            for q in range(n_attr):
                value = act_a[a, q]
                for c in range(a, b, -1):
                    act_a[c, q] = act_a[c - 1, q]
                act_a[b, q] = value
            for c in range(a, b, -1):
                act_edge[c], act_x[c], act_z[c] = act_edge[c - 1], act_x[c - 1], act_z[c - 1]
            act_edge[b], act_x[b], act_z[b] = e, x, z


@nb.njit(cache=True, error_model="numpy", inline="always")
def sort_active(act_edge, act_x, act_z, act_a, n_old, n_active, tmp_edge, tmp_x, tmp_z, tmp_a):
    """Sort the active list by x after edges ``n_old:n_active`` entered.

    The edges carried over from the last line are nearly sorted (coherence: only crossing
    edges move), so they get an insertion sort; the entering ones arrive sorted from their
    bucket; the two runs are then merged through the ``tmp_*`` scratch arrays. Cost: one pass
    plus the crossings, instead of moving every entering edge past the whole list.
    """
    _insertion_sort(act_edge, act_x, act_z, act_a, 0, n_old)
    _insertion_sort(act_edge, act_x, act_z, act_a, n_old, n_active)
    if 0 < n_old < n_active and act_x[n_old] < act_x[n_old - 1]:
        n_attr = act_a.shape[1]
        a, b = 0, n_old
        for k in range(n_active):
            take_old = b >= n_active or (a < n_old and act_x[a] <= act_x[b])
            src = a if take_old else b
            tmp_edge[k], tmp_x[k], tmp_z[k] = act_edge[src], act_x[src], act_z[src]
            for q in range(n_attr):
                tmp_a[k, q] = act_a[src, q]
            if take_old:
                a += 1
            else:
                b += 1
        for k in range(n_active):
            act_edge[k], act_x[k], act_z[k] = tmp_edge[k], tmp_x[k], tmp_z[k]
            for q in range(n_attr):
                act_a[k, q] = tmp_a[k, q]


@nb.njit(cache=True, error_model="numpy", inline="always")
def advance_active(j, e_last, e_dx, e_dz, e_da, act_edge, act_x, act_z, act_a, n_active):
    """Step the active edges from line ``j`` to ``j + 1`` and drop those ending on ``j``.

    The order of the survivors is kept; returns the new length.
    """
    n_attr = act_a.shape[1]
    kept = 0
    for a in range(n_active):
        e = act_edge[a]
        if e_last[e] <= j:
            continue
        act_edge[kept] = e
        act_x[kept] = act_x[a] + e_dx[e]
        act_z[kept] = act_z[a] + e_dz[e]
        for q in range(n_attr):
            act_a[kept, q] = act_a[a, q] + e_da[e, q]
        kept += 1
    return kept
