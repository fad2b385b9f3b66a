"""A slow, independent per-pixel renderer: the test oracle of the scanline kernel.

No incremental stepping and no shared pipeline code beyond the scene's prepared geometry
(world-space faces and their normals). Per pixel centre it

- casts the exact ray of the camera and intersects the plane of every kept face, keeping
  hits inside the face (even-odd test in the face's own plane) and in front of the near
  plane: the nearest wins, ties to the lower face index;
- shades the winner with its own implementation of CONVENTIONS' illumination model: flat at
  the barycentre, Gouraud and Phong by evaluating the *same definition* the thesis uses
  (linear along the projected edges at this scanline, then linear between the pair of
  crossings that holds the pixel) directly, from the vertices.

Colours are only defined by the oracle for faces that do not cross the near plane (their
screen-space interpolation would need clipped vertices); :func:`render_oracle` reports which
pixels those are.
"""

from __future__ import annotations

import math

import numpy as np

from scanline.camera import make_view
from scanline.prepare import prepare_scene


def _illuminate(scene, obj: int, p, n, v, specular: str) -> np.ndarray:
    material = scene.objects[obj].material
    rgb = np.zeros(3)
    for light in scene.lights:
        if light.kind == "ambient":
            rgb += light.intensity * material.ka
    for light in scene.lights:
        if light.kind == "ambient":
            continue
        if light.kind == "directional":
            to_light, weight = -light.direction, 1.0
        else:
            d_vec = light.position - p
            d = float(np.linalg.norm(d_vec))
            if d == 0.0:
                continue
            to_light = d_vec / d
            c0, c1, c2 = light.attenuation
            weight = 1.0 / (c0 + c1 * d + c2 * d * d)
            if light.kind == "spot":
                cos_gamma = float(-to_light @ light.direction)
                if light.cutoff_deg is not None and cos_gamma < math.cos(math.radians(light.cutoff_deg)):
                    continue
                if light.exponent > 0:
                    weight *= max(cos_gamma, 0.0) ** light.exponent
                if np.any(p < light.flaps[:, 0]) or np.any(p > light.flaps[:, 1]):
                    continue
        n_dot_l = float(n @ to_light)
        if n_dot_l <= 0.0:
            continue
        if specular == "phong":
            reflected = 2.0 * n_dot_l * n - to_light
            s = float(reflected @ v)
        else:
            h = to_light + v
            s = float(n @ h) / float(np.linalg.norm(h))
        rgb += light.intensity * weight * (material.kd * n_dot_l + material.ks * max(s, 0.0) ** material.n)
    return rgb


def _inside_2d(q: np.ndarray, x: float, y: float) -> bool:
    """Even-odd point-in-polygon test."""
    inside = False
    n = len(q)
    for k in range(n):
        (x0, y0), (x1, y1) = q[k], q[(k + 1) % n]
        if (y0 <= y) != (y1 <= y):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            if xc > x:
                inside = not inside
    return inside


def _scanline_interpolate(xs, ys, values, xc, yc):
    """The thesis' interpolation, evaluated exactly: along edges at y = yc, then along x."""
    crossings = []
    n = len(xs)
    for k in range(n):
        a, b = k, (k + 1) % n
        if ys[a] > ys[b]:
            a, b = b, a
        if ys[a] <= yc < ys[b]:
            t = (yc - ys[a]) / (ys[b] - ys[a])
            crossings.append((xs[a] + t * (xs[b] - xs[a]), values[a] + t * (values[b] - values[a])))
    crossings.sort(key=lambda c: c[0])
    for k in range(0, len(crossings) - 1, 2):
        (xl, vl), (xr, vr) = crossings[k], crossings[k + 1]
        if xl <= xc < xr:
            return vl + (xc - xl) / (xr - xl) * (vr - vl)
    return None


def render_oracle(scene, *, shading=None, specular=None):
    """Render ``scene`` pixel by pixel.

    Returns
    -------
    rgb : (H, W, 3) float64 linear
    depth : (H, W) float64 camera depth (0 on background)
    face : (H, W) int64 prepared face index (-1 on background)
    colour_defined : (H, W) bool
        False where the visible face crosses the near plane (see module docstring).
    """
    specular = specular or scene.specular
    prepared = prepare_scene(scene, shading=shading)
    view = make_view(scene.camera)
    width, height = view.width_px, view.height_px
    rotation = view.world_from_camera[:3, :3]
    eye = view.eye_world
    faces = []
    for f in range(prepared.face_count):
        corners = np.arange(prepared.face_start[f], prepared.face_start[f + 1])
        pts = prepared.p_world[prepared.corner_vertex[corners]]
        n = prepared.n_face_world[f]
        centroid = prepared.p_centroid_world[f]
        facing = float(n @ (centroid - eye)) if view.perspective else float(n @ view.forward_world)
        side = 1.0 if facing < 0 else -1.0
        if side < 0 and prepared.object_closed[prepared.face_object[f]]:
            continue
        if not np.any(n):
            continue
        drop = int(np.argmax(np.abs(n)))
        keep = [a for a in range(3) if a != drop]
        p_cam = (pts - eye) @ rotation  # camera-space coordinates
        depth = -p_cam[:, 2]
        faces.append((f, corners, pts, n, side, keep, p_cam, depth))

    rgb = np.tile(scene.camera.background_linear, (height, width, 1)).astype(np.float64)
    depth_out = np.zeros((height, width))
    face_out = np.full((height, width), -1, np.int64)
    defined = np.ones((height, width), bool)
    for j in range(height):
        for i in range(width):
            x_ndc = 2.0 * (i + 0.5) / width - 1.0
            y_ndc = 1.0 - 2.0 * (j + 0.5) / height
            if view.perspective:
                origin = eye
                direction = rotation @ np.array([x_ndc / view.x_scale, y_ndc / view.y_scale, -1.0])
            else:
                origin = eye + rotation @ np.array([x_ndc / view.x_scale, y_ndc / view.y_scale, 0.0])
                direction = view.forward_world
            best = None
            for f, corners, pts, n, side, keep, p_cam, depth in faces:
                denom = float(n @ direction)
                if denom == 0.0:
                    continue
                t = float(n @ (pts[0] - origin)) / denom
                if t < view.near:
                    continue  # behind the near plane (t is the camera depth: direction.z = -1)
                hit = origin + t * direction
                if not _inside_2d(pts[:, keep], hit[keep[0]], hit[keep[1]]):
                    continue
                if best is None or t < best[0] or (t == best[0] and f < best[1]):
                    best = (t, f, corners, n, side, hit, p_cam, depth)
            if best is None:
                continue
            t, f, corners, n, side, hit, p_cam, depth = best
            depth_out[j, i] = t
            face_out[j, i] = f
            obj = int(prepared.face_object[f])
            technique = int(prepared.object_shading[obj])
            v = -direction / np.linalg.norm(direction)
            if technique == 0:
                centroid = prepared.p_centroid_world[f]
                v_c = (eye - centroid) / np.linalg.norm(eye - centroid) if view.perspective else v
                rgb[j, i] = _illuminate(scene, obj, centroid, side * n, v_c, specular)
                continue
            if np.any(depth < view.near):
                defined[j, i] = False
                continue
            w = depth if view.perspective else np.ones_like(depth)
            xs = (view.x_scale * p_cam[:, 0] / w + 1.0) * 0.5 * width
            ys = (1.0 - view.y_scale * p_cam[:, 1] / w) * 0.5 * height
            normals = prepared.n_corner_world[corners] * side
            if technique == 1:
                pts = prepared.p_world[prepared.corner_vertex[corners]]
                colours = []
                for c in range(len(corners)):
                    v_k = (eye - pts[c]) / np.linalg.norm(eye - pts[c]) if view.perspective else v
                    colours.append(_illuminate(scene, obj, pts[c], normals[c], v_k, specular))
                value = _scanline_interpolate(xs, ys, np.array(colours), i + 0.5, j + 0.5)
                if value is None:
                    defined[j, i] = False
                else:
                    rgb[j, i] = value
            else:
                value = _scanline_interpolate(xs, ys, normals, i + 0.5, j + 0.5)
                if value is None:
                    defined[j, i] = False
                else:
                    n_pixel = value / np.linalg.norm(value)
                    rgb[j, i] = _illuminate(scene, obj, hit, n_pixel, v, specular)
    return rgb, depth_out, face_out, defined
