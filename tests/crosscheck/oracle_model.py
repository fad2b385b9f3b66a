"""A NumPy oracle of CONVENTIONS' illumination model on an analytic sphere, in float64.

Independent of both renderers: rays through pixel centres built from CONVENTIONS' camera
rules (raster origin top-left, pixel centre at ``(i + 0.5, j + 0.5)``, vertical field of view,
parallel view height), a closed-form ray-sphere intersection, and the model written out term
by term. The Mitsuba plugins must reproduce it to float32 precision.
"""

from __future__ import annotations

import math

import numpy as np

from scanline.camera import make_view
from scanline.scene import Scene


def pixel_rays(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) ray origins and unit directions, world space, through pixel centres."""
    view = make_view(scene.camera)
    w, h = view.width_px, view.height_px
    i, j = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    x_ndc, y_ndc = 2.0 * i / w - 1.0, 1.0 - 2.0 * j / h
    rot = view.world_from_camera[:3, :3]
    eye = view.eye_world
    if view.perspective:
        d_cam = np.stack([x_ndc / view.x_scale, y_ndc / view.y_scale, -np.ones_like(x_ndc)], -1)
        d = d_cam @ rot.T
        o = np.broadcast_to(eye, d.shape)
    else:
        offset = np.stack([x_ndc / view.x_scale, y_ndc / view.y_scale, np.zeros_like(x_ndc)], -1)
        o = eye + offset @ rot.T
        d = np.broadcast_to(-rot[:, 2], o.shape)
    return np.array(o), d / np.linalg.norm(d, axis=-1, keepdims=True)


def shade(scene: Scene, obj: int, p: np.ndarray, n: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Linear RGB (..., 3) at points ``p`` with unit normals ``n`` and unit view vectors ``v``."""
    m = scene.objects[obj].material
    ia = sum((light.intensity for light in scene.lights if light.kind == "ambient"), np.zeros(3))
    out = np.broadcast_to(ia * m.ka, p.shape).copy()
    for light in scene.lights:
        if light.kind == "ambient":
            continue
        if light.kind == "directional":
            to_light = np.broadcast_to(-light.direction, p.shape)
            weight = np.ones(p.shape[:-1])
        else:
            delta = light.position - p
            d = np.linalg.norm(delta, axis=-1)
            to_light = delta / d[..., None]
            c0, c1, c2 = light.attenuation
            weight = 1.0 / (c0 + c1 * d + c2 * d * d)
            if light.kind == "spot":
                cos_gamma = -(to_light @ light.direction)
                if light.exponent > 0:
                    weight = weight * np.maximum(cos_gamma, 0.0) ** light.exponent
                if light.cutoff_deg is not None:
                    weight = weight * (cos_gamma >= math.cos(math.radians(light.cutoff_deg)))
                lo, hi = light.flaps[:, 0], light.flaps[:, 1]
                weight = weight * np.all((p >= lo) & (p <= hi), axis=-1)
        n_dot_l = np.sum(n * to_light, axis=-1)
        if scene.specular == "phong":
            mirror = 2.0 * n_dot_l[..., None] * n - to_light
            s = np.sum(mirror * v, axis=-1)
        else:
            half = to_light + v
            half /= np.linalg.norm(half, axis=-1, keepdims=True)
            s = np.sum(n * half, axis=-1)
        lit = n_dot_l > 0.0
        term = m.kd * np.maximum(n_dot_l, 0.0)[..., None] + m.ks * (np.maximum(s, 0.0)[..., None] ** m.n)
        out += np.where(lit[..., None], light.intensity * weight[..., None] * term, 0.0)
    return out


def render_sphere(scene: Scene, *, grazing: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """The oracle image of a one-sphere scene and a mask of the pixels it is sure about.

    The sphere is the object's primitive placed by its (similarity) transform. The mask
    leaves out pixels whose ray grazes the silhouette (``disc / r^2 < grazing``, where float32
    and float64 may disagree about the hit) and background pixels close to it.
    """
    obj = scene.objects[0]
    a = obj.world_from_model
    centre = a[:3, 3]
    radius = 0.5 * math.sqrt(float(np.mean(np.diag(a[:3, :3].T @ a[:3, :3]))))
    o, d = pixel_rays(scene)
    oc = o - centre
    b = np.sum(oc * d, axis=-1)
    disc = b * b - (np.sum(oc * oc, axis=-1) - radius**2)
    hit = disc > 0
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    p = o + t[..., None] * d
    n = (p - centre) / radius
    image = np.broadcast_to(scene.camera.background_linear, o.shape).copy()
    image[hit] = shade(scene, 0, p[hit], n[hit], -d[hit])
    sure = np.abs(disc) / radius**2 > grazing
    return image, sure
