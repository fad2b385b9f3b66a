"""Incremental drift of the scan: the kernel's output and a stepping replica against exact values.

The scan kernel (``scanline/scan.py``) steps every active edge's raster x, depth key and
attributes from one scanline to the next by adding increments in float64, and re-seeds each
edge exactly (``x0 + steps * dx``) at every band start (``scanline/edges.py`` buckets the
edge again there). Depth and attributes along a span are evaluated directly per pixel from
the span's ends. This module measures what that arithmetic costs, on a tall image where
edges are stepped over every scanline:

- :func:`kernel_errors` renders a folded quad (two triangles with a long shared diagonal,
  perspective, depth varying along every edge) and compares the real kernel's output with
  exact evaluations: the depth AOV with the ray-plane depth, the Gouraud colour and the Phong
  normal with the screen-space interpolation of the clipped polygon's vertex values (what the
  thesis defines), and the coverage AOV with the exact top-left-rule coverage;
- :func:`replica_errors` steps the same edge table exactly as ``advance_active`` and
  ``enter_edges`` do, in float64 and in float32, and compares x, depth key and attributes at
  every scanline with their direct evaluation in extended precision. The float64 replica's
  coverage is checked against the kernel's, so the replica is the kernel's arithmetic; the
  float32 one shows what float32 stepping would cost and how re-seeding per band bounds it.

"Exact" values are computed in ``numpy.longdouble`` (80-bit on x86) from the float64 vertex
data the edge stage receives, so they carry no incremental error.
"""

from __future__ import annotations

import numpy as np

import scanline
from scanline.edges import EDGE_ATTR, EDGE_X, EDGE_Z, build_edge_table
from scanline.pipeline import build_geometry

LD = np.longdouble

# raster position (as fractions of width and height) and camera depth of the quad's corners
_CORNERS = ((0.131, 0.0037, 2.0), (0.913, 0.0113, 3.1), (0.871, 0.9967, 5.3), (0.069, 0.9891, 2.6))


def tall_scene_text(width: int, height: int, shading: str) -> str:
    """A folded quad (triangles ABC, ACD) filling a ``width`` x ``height`` perspective image.

    The camera sits at the origin looking down -z, so world space is camera space; corners are
    placed by unprojecting raster positions at given depths, inside the image (no clipping).
    """
    fov = 40.0
    t = np.tan(np.radians(fov) / 2)
    x_scale, y_scale = 1.0 / (t * width / height), 1.0 / t
    points = []
    for fx, fy, depth in _CORNERS:
        x_ndc, y_ndc = 2.0 * fx - 1.0, 1.0 - 2.0 * fy
        points.append([x_ndc * depth / x_scale, y_ndc * depth / y_scale, -depth])
    pts = ", ".join("[" + ", ".join(repr(float(c)) for c in p) + "]" for p in points)
    return f"""[camera]
eye = [0.0, 0.0, 0.0]
look_at = [0.0, 0.0, -1.0]
fov = {fov}
width = {width}
height = {height}
near = 0.01

[[objects]]
points = [{pts}]
faces = [[0, 1, 2], [0, 2, 3]]
type = "open"
shading = "{shading}"
crease_angle = 89.0
material = {{ ka = 0.3, kd = [0.8, 0.6, 0.4], ks = 0.5, n = 12.0 }}

[[lights]]
type = "ambient"
intensity = 0.4
[[lights]]
type = "point"
position = [0.3, 0.2, -1.5]
intensity = 3.0
"""


def raster_stage(scene, options):
    """Run the real stages before the scan; return (prepared, view, polygons, columns).

    ``columns``: the attribute columns of the technique's own slot (the Gouraud colour or the
    Phong normal; empty for flat), in the order r, g, b or x, y, z.
    """
    g = build_geometry(scene, options)
    slot = "rgb" if "gouraud" in g.plan.techniques else "normal"
    first = g.plan.layout.column(slot)
    columns = list(range(first, first + 3)) if first >= 0 else []
    return g.prepared, g.view, g.polygons, columns


def _affine_fit(xs, ys, values):
    """Coefficients (a, b, c) of v = a x + b y + c through three raster vertices (longdouble)."""
    m = np.array([[LD(x), LD(y), LD(1)] for x, y in zip(xs[:3], ys[:3], strict=True)])

    # Cramer's rule, so everything stays in longdouble (numpy's solver is float64)
    def det3(a):
        return (
            a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
            - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
            + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0])
        )

    d = det3(m)
    out = []
    for col in range(3):
        mc = m.copy()
        mc[:, col] = np.asarray(values[:3], dtype=LD)
        out.append(det3(mc) / d)
    return out


def _inside_top_left(xs, ys, px, py):
    """Exact (longdouble) even-odd coverage of pixel centres with the kernel's half-open rule."""
    inside = np.zeros(px.shape, bool)
    n = len(xs)
    for k in range(n):
        x0, y0, x1, y1 = LD(xs[k]), LD(ys[k]), LD(xs[(k + 1) % n]), LD(ys[(k + 1) % n])
        if y0 > y1:
            x0, y0, x1, y1 = x1, y1, x0, y0
        if y0 == y1:
            continue
        active = (y0 <= py) & (py < y1)
        xc = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        inside ^= active & (xc <= px)
    return inside


def _edge_distance(xs, ys, px, py):
    """Horizontal distance (pixels) from each pixel centre to the nearest polygon edge crossing."""
    best = np.full(px.shape, np.inf, dtype=LD)
    n = len(xs)
    for k in range(n):
        x0, y0, x1, y1 = LD(xs[k]), LD(ys[k]), LD(xs[(k + 1) % n]), LD(ys[(k + 1) % n])
        if y0 > y1:
            x0, y0, x1, y1 = x1, y1, x0, y0
        if y0 == y1:
            continue
        active = (y0 <= py) & (py < y1)
        xc = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
        best = np.where(active, np.minimum(best, np.abs(xc - px)), best)
    return best


def kernel_errors(
    width: int, height: int, shading: str, band_height: int, threads: int = 2
) -> dict:
    """Render the folded quad and compare the kernel's output with exact values.

    Returns
    -------
    dict
        ``depth_rel`` max relative error of the depth AOV; ``colour_rel`` (Gouraud) max error
        of the linear RGB relative to the exact value; ``normal_abs`` (Phong) max error of the
        unit camera-space normal AOV; ``coverage_mismatch`` pixels whose coverage differs from
        the exact one; ``min_edge_distance_px`` the closest a pixel centre comes to an edge
        (a mismatch nearer than the x error could be rounding, one farther is a bug);
        ``pixels`` covered pixels compared.
    """
    scene = scanline.parse_scene(tall_scene_text(width, height, shading))
    options = scanline.RenderOptions(
        aovs=("depth", "normal", "face", "coverage"), threads=threads, band_height=band_height
    )
    frame = scanline.render(scene, options)
    prepared, view, polygons, columns = raster_stage(scene, options)
    jj, ii = np.mgrid[0:height, 0:width]
    px, py = ii.astype(LD) + LD(0.5), jj.astype(LD) + LD(0.5)

    exact_cov = np.zeros((height, width), np.int64)
    exact_depth = np.zeros((height, width), LD)
    exact_attr = np.zeros((height, width, 3), LD)
    distance = np.full((height, width), np.inf, LD)
    face_of = np.full((height, width), -1, np.int64)
    rotation = view.world_from_camera[:3, :3].astype(LD)
    eye = view.eye_world.astype(LD)
    for p in range(polygons.count):
        s, e = polygons.poly_start[p], polygons.poly_start[p + 1]
        xs, ys = polygons.x_raster[s:e], polygons.y_raster[s:e]
        inside = _inside_top_left(xs, ys, px, py)
        exact_cov += inside
        face_of[inside] = polygons.poly_face[p]
        distance = np.minimum(distance, _edge_distance(xs, ys, px, py))
        # depth: the exact ray through the pixel centre against the face's plane (world space)
        f = polygons.poly_face[p]
        corners = prepared.corner_vertex[prepared.face_start[f] : prepared.face_start[f + 1]]
        tri = prepared.p_world[corners].astype(LD)
        normal = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        x_cam = (LD(2) * px / LD(width) - LD(1)) / LD(view.x_scale)
        y_cam = (LD(1) - LD(2) * py / LD(height)) / LD(view.y_scale)
        direction = np.stack([x_cam, y_cam, -np.ones_like(x_cam)], axis=-1) @ rotation.T
        t = ((tri[0] - eye) @ normal) / (direction @ normal)  # camera depth: direction.z_cam = -1
        exact_depth = np.where(inside, t, exact_depth)
        for q, column in enumerate(columns):
            a, b, c = _affine_fit(xs, ys, polygons.attr[s:e, column])
            exact_attr[..., q] = np.where(inside, a * px + b * py + c, exact_attr[..., q])

    covered = exact_cov == 1
    depth = frame.aovs["depth"].astype(LD)
    out = {
        "width": width,
        "height": height,
        "shading": shading,
        "band_height": frame.plan.band_height,
        "pixels": int(covered.sum()),
        "coverage_mismatch": int((frame.aovs["coverage"] != exact_cov).sum()),
        "min_edge_distance_px": float(distance.min()),
        "depth_rel": float(
            (np.abs(depth[covered] - exact_depth[covered]) / exact_depth[covered]).max()
        ),
    }
    if shading == "gouraud":
        rgb = frame.rgb.astype(LD)
        exact_rgb = exact_attr[covered]
        out["colour_rel"] = float((np.abs(rgb[covered] - exact_rgb) / np.abs(exact_rgb)).max())
    if shading == "phong":
        # the normal AOV: the interpolated world normal, normalised, in camera space
        n_world = exact_attr / np.sqrt((exact_attr**2).sum(axis=-1, keepdims=True) + LD(1e-300))
        m = view.camera_from_world[:3, :3].astype(LD)
        n_cam = n_world @ m.T
        n_cam /= np.sqrt((n_cam**2).sum(axis=-1, keepdims=True) + LD(1e-300))
        out["normal_abs"] = float(np.abs(frame.aovs["normal"].astype(LD) - n_cam)[covered].max())
    out["_frame"] = frame
    return out


def _step(seed_value, increment, first, last, band_height, dtype):
    """Values of one edge quantity on lines first..last, stepped as the scan kernel does.

    At the edge's first line and at every band start it is seeded as ``v0 + steps * dv``;
    between seeds it is advanced by ``v += dv``, in ``dtype`` (np.cumsum adds sequentially).
    """
    v0, dv = dtype(seed_value), dtype(increment)
    lines = np.arange(first, last + 1)
    out = np.empty(len(lines), dtype)
    start = first
    while start <= last:
        end = min(last, (start // band_height + 1) * band_height - 1)
        n = end - start + 1
        steps = dtype(start - first)
        chunk = np.full(n, dv, dtype)
        chunk[0] = dtype(v0 + steps * dv)
        out[start - first : end - first + 1] = np.cumsum(chunk, dtype=dtype)
        start = end + 1
    return lines, out


def replica_errors(
    width: int, height: int, shading: str, band_height: int, *, kernel_coverage=None
) -> dict:
    """Step the real edge table as the kernel does, in float64 and float32; compare with exact.

    Returns
    -------
    dict
        For ``"float64"`` and ``"float32"``: ``x_px`` max |x - exact| in pixels, ``depth_rel``
        max relative error of the depth key, ``attr_rel`` max error of the attributes relative
        to their largest magnitude on the edge (colour or normal components). When
        ``kernel_coverage`` is given, ``coverage_matches_kernel`` says whether the float64
        replica's x predict exactly the kernel's coverage AOV.
    """
    scene = scanline.parse_scene(tall_scene_text(width, height, shading))
    options = scanline.RenderOptions(band_height=band_height)
    _, _, polygons, columns = raster_stage(scene, options)
    edges = build_edge_table(polygons, height_px=height, band_height=band_height)
    result = {"width": width, "height": height, "shading": shading, "band_height": band_height}
    crossings = {}  # (poly, line) -> list of float64 replica x
    for dtype, name in ((np.float64, "float64"), (np.float32, "float32")):
        err_x = err_z = err_a = 0.0
        for k in range(edges.count):
            p = edges.poly[k]
            first, last = int(edges.first_line[k]), int(edges.last_line[k])
            # the edge's exact end points: the polygon edge whose scanline range this is
            s, e = polygons.poly_start[p], polygons.poly_start[p + 1]
            exact = None
            for v in range(s, e):
                w = v + 1 if v + 1 < e else s
                t, b = (v, w) if polygons.y_raster[v] <= polygons.y_raster[w] else (w, v)
                j0 = max(int(np.ceil(polygons.y_raster[t] - 0.5)), 0)
                j1 = min(int(np.ceil(polygons.y_raster[b] - 0.5)) - 1, height - 1)
                x_at = polygons.x_raster[t] + ((j0 + 0.5) - polygons.y_raster[t]) * (
                    polygons.x_raster[b] - polygons.x_raster[t]
                ) / (polygons.y_raster[b] - polygons.y_raster[t])
                if (j0, j1) == (first, last) and abs(x_at - edges.start[k, EDGE_X]) < 1e-6:
                    exact = (t, b)
                    break
            assert exact is not None, "edge not found among its polygon's edges"
            t, b = exact
            lines, x = _step(edges.start[k, EDGE_X], edges.step[k, EDGE_X], first, last, band_height, dtype)
            y = lines.astype(LD) + LD(0.5)
            yt, yb = LD(polygons.y_raster[t]), LD(polygons.y_raster[b])
            u = (y - yt) / (yb - yt)

            def lerp(values, u=u, t=t, b=b):
                return LD(values[t]) + u * (LD(values[b]) - LD(values[t]))

            err_x = max(err_x, float(np.abs(x.astype(LD) - lerp(polygons.x_raster)).max()))
            _, z = _step(edges.start[k, EDGE_Z], edges.step[k, EDGE_Z], first, last, band_height, dtype)
            z_exact = lerp(polygons.z_key)
            err_z = max(err_z, float((np.abs(z.astype(LD) - z_exact) / np.abs(z_exact)).max()))
            for column in columns:
                q = EDGE_ATTR + column
                _, a = _step(edges.start[k, q], edges.step[k, q], first, last, band_height, dtype)
                a_exact = lerp(polygons.attr[:, column])
                scale = max(float(np.abs(a_exact).max()), 1e-300)
                err_a = max(err_a, float(np.abs(a.astype(LD) - a_exact).max()) / scale)
            if dtype is np.float64:
                for line, xv in zip(lines, x, strict=True):
                    crossings.setdefault((p, int(line)), []).append(float(xv))
        result[name] = {"x_px": err_x, "depth_rel": err_z, "attr_rel": err_a}
    if kernel_coverage is not None:
        predicted = np.zeros((height, width), np.int64)
        for (_, line), xs in crossings.items():
            xs = sorted(xs)
            for xl, xr in zip(xs[0::2], xs[1::2], strict=True):
                i0, i1 = max(int(np.ceil(xl - 0.5)), 0), min(int(np.ceil(xr - 0.5)), width)
                predicted[line, i0:i1] += 1
        result["coverage_matches_kernel"] = bool((predicted == kernel_coverage).all())
    return result
