"""Scene conversion: a :class:`scanline.Scene` as a Mitsuba 3 scene that evaluates the same model.

One function per scene element kind (:func:`sensor_dict`, :func:`light_dicts`,
:func:`mesh_shapes`, :func:`true_surface_shapes`), and :func:`mitsuba_scene` to assemble them
for one *reference kind*:

``same-mesh``
    The very polygons the scanline renderer fills (``prepare_scene`` then ``triangulate``),
    with its per-corner normals (crease-averaged; the face normal for flat objects), built in
    memory as ``mi.Mesh`` objects with one vertex per triangle corner. Mitsuba shades every
    pixel with the normal interpolated on the triangle, so the difference measures only how the
    scanline technique evaluates the model.
``true-surface``
    The shape the mesh approximates: Mitsuba's analytic ``sphere`` for a sphere placed by a
    similarity transform; a very fine tessellation (:data:`FINE`) of the primitive for other
    curved primitives (cylinder, cone, a non-uniformly scaled sphere); the exact polygons with
    face normals for polyhedra (cube, plane). Measures tessellation plus technique: what a
    user sees. Objects read from mesh files have no known true surface.

The illumination model is reproduced by the plugins of :mod:`crosscheck.plugins`; the
integrator casts one ray per pixel through the pixel centre (``stratified`` sampler, no jitter,
one sample, ``box`` filter), so the reference is deterministic.

Where the translation cannot match the thesis model exactly
-----------------------------------------------------------
Each row is either a mismatch the comparison is *meant* to measure (it is the technique) or
an unavoidable one, with its size as measured (LDR = sRGB-encoded; quick = longer side 128 px;
``tests/crosscheck`` pins each).

====================================  =========================================================
thesis / scanline renderer            Mitsuba reference, and the size of the difference
====================================  =========================================================
Phong: normals interpolated linearly  Barycentric on the triangle in world space, i.e.
in *screen* space                     perspective-correct. Meant to be measured: it is all of
                                      ``phong`` against ``same-mesh``: 69-88 dB PSNR, max
                                      0.001-0.005 (LDR, quick) on the thesis scenes; zero
                                      (149 dB, float rounding) under a parallel camera, where
                                      the two interpolations coincide.
Gouraud: intensities at the vertices  The model per pixel with interpolated normals. Meant to
                                      be measured (the technique): 28-49 dB, max up to 0.36.
Flat: one evaluation at the face's    The model per pixel with the face normal; ``V`` and
barycentre                            ``L`` vary across a face. Meant to be measured: 28-61 dB.
Polygons scan-converted as they are   Triangles (fans, or ear clipping, of the same corners):
                                      the same point set for planar faces; a non-planar face
                                      differs by its triangulation (none in shipped scenes).
Top-left fill rule on shared edges    Embree's watertight ray-triangle test: a sample exactly
                                      on an edge may go to the other face. Measured: no pixel
                                      off by more than 1/255 on the parallel open-sheet scene
                                      (``test_crosscheck_convert``).
float64 arithmetic                    float32 throughout Dr.Jit: at most 2.4e-6 absolute on
                                      values up to 1.5 against a float64 oracle of the model
                                      (``test_crosscheck_plugins``).
Back faces of *closed* objects are    Shaded two-sided (the ray cannot skip them): differs
culled                                only where a ray first meets a closed object's back face
                                      (camera inside it, or a closed mesh with holes); no
                                      shipped scene has such a pixel.
Silhouette of a tessellated object    ``true-surface`` only: the analytic outline. Meant to be
                                      measured; it dominates whole-image PSNR against the true
                                      surface (about 30 dB), so the report adds a PSNR inside
                                      both silhouettes.
Near plane clips polygons             ``near_clip`` on the camera: the same depth limit.
``spec^n`` with ``spec = 0, n = 0``   ``0^0 = 1`` in both.
====================================  =========================================================
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from scanline import mesh as primitives
from scanline.prepare import prepare_scene
from scanline.scene import Scene, SceneObject
from scanline.triangulate import triangulate

from . import plugins

REFERENCE_KINDS = ("same-mesh", "true-surface")
#: Tessellation used as the true surface of curved primitives with no analytic Mitsuba shape.
FINE = {
    "sphere": {"slices": 1024, "stacks": 512},
    "cylinder": {"sides": 2048},
    "cone": {"sides": 2048},
}
#: Crease angle (degrees) of the fine tessellations: smooth across their tiny facet angles,
#: hard at the 90-degree rims of caps, as the true shapes are.
FINE_CREASE_DEG = 60.0
FAR_CLIP = 1.0e6

REFERENCE_DESCRIPTIONS = {
    "same-mesh": "Mitsuba on the same polygons and vertex normals, one centred ray per pixel: "
    "measures only how the scanline technique evaluates the illumination model.",
    "true-surface": "Mitsuba on the shape the mesh approximates (analytic sphere, very fine "
    "tessellation of other curved primitives, exact polyhedra): tessellation plus technique, "
    "what a user sees.",
    "area-coverage": "Box-filtered supersampled reference for the antialiasing issue (not yet testable).",
}


class NoTrueSurface(ValueError):
    """The scene holds an object (a mesh file) whose true surface is unknown."""


# --- the camera ------------------------------------------------------------------------------


def sensor_dict(scene: Scene, *, width_px: int, height_px: int) -> dict:
    """The Mitsuba sensor of the scene's camera: one centred sample per pixel, box filter.

    Perspective: ``fov`` is vertical (``fov_axis = 'y'``). Parallel: ``orthographic``, whose
    unit view square is scaled to the view's width (view height times aspect ratio).
    """
    cam = scene.camera
    to_world = (
        mi()
        .ScalarTransform4f()
        .look_at(
            origin=[float(v) for v in cam.eye],
            target=[float(v) for v in cam.look_at],
            up=[float(v) for v in cam.up],
        )
    )
    film = {
        "type": "hdrfilm",
        "width": int(width_px),
        "height": int(height_px),
        "rfilter": {"type": "box"},
        "pixel_format": "rgb",
        "component_format": "float32",
    }
    sampler = {"type": "stratified", "sample_count": 1, "jitter": False}
    if cam.projection == "perspective":
        return {
            "type": "perspective",
            "fov": float(cam.fov_deg),
            "fov_axis": "y",
            "near_clip": float(cam.near),
            "far_clip": FAR_CLIP,
            "to_world": to_world,
            "film": film,
            "sampler": sampler,
        }
    # Mitsuba's orthographic view spans [-1, 1] along x (the film's width): scale it to half
    # the view *width*, which is the view height times the aspect ratio
    half_width = 0.5 * float(cam.view_height) * width_px / height_px
    return {
        "type": "orthographic",
        "near_clip": float(cam.near),
        "far_clip": FAR_CLIP,
        "to_world": to_world @ mi().ScalarTransform4f().scale([half_width, half_width, 1.0]),
        "film": film,
        "sampler": sampler,
    }


# --- lights ----------------------------------------------------------------------------------


def ambient_intensity(scene: Scene) -> np.ndarray:
    """``Ia``: the sum of the scene's ambient lights, (3,) linear RGB."""
    total = np.zeros(3)
    for light in scene.lights:
        if light.kind == "ambient":
            total += light.intensity
    return total


def light_dicts(scene: Scene) -> dict[str, dict]:
    """Every non-ambient light as a Mitsuba emitter dict (ambient goes on the shapes)."""
    out = {}
    for i, light in enumerate(scene.lights):
        if light.kind == "ambient":
            continue
        key = f"light_{i:03d}"
        if light.kind == "directional":
            # Mitsuba's directional light: weight = irradiance, no attenuation (exact)
            out[key] = {
                "type": "directional",
                "direction": [float(v) for v in light.direction],
                "irradiance": _rgb(light.intensity),
            }
            continue
        spot = light.kind == "spot"
        cutoff = light.cutoff_deg if spot else None
        out[key] = {
            "type": "thesis_light",
            "position": [float(v) for v in light.position],
            "intensity": [float(v) for v in light.intensity],
            "attenuation": [float(v) for v in light.attenuation],
            "spot": spot,
            "axis": [float(v) for v in (light.direction if spot else (0.0, 0.0, -1.0))],
            "exponent": float(light.exponent) if spot else 0.0,
            "cos_cutoff": math.cos(math.radians(cutoff)) if cutoff is not None else -2.0,
            "flaps_min": [float(v) for v in light.flaps[:, 0]],
            "flaps_max": [float(v) for v in light.flaps[:, 1]],
        }
    return out


# --- surfaces --------------------------------------------------------------------------------


def bsdf_dict(obj: SceneObject, *, specular: str) -> dict:
    """The object's material as a ``thesis_bsdf``."""
    m = obj.material
    return {
        "type": "thesis_bsdf",
        "kd": [float(v) for v in m.kd],
        "ks": [float(v) for v in m.ks],
        "n": float(m.n),
        "specular": specular,
        "two_sided": not obj.closed,
    }


def ambient_dict(obj: SceneObject, ia: np.ndarray) -> dict:
    """``ka * Ia`` as an ``area`` emitter that light sampling never picks."""
    return {
        "type": "area",
        "radiance": _rgb(obj.material.ka * ia),
        "sampling_weight": 0.0,
    }


def mesh_shapes(scene: Scene, *, shading: str | None, specular: str, convex: bool = False) -> dict[str, object]:
    """The scanline renderer's own polygons, one ``mi.Mesh`` per object (``same-mesh``).

    Parameters
    ----------
    shading : {"flat", "gouraud", "phong"} or None
        The technique override given to the scanline renderer: ``flat`` gives every corner its
        face's Newell normal, the others the crease-averaged vertex normals.
    specular : {"blinn", "phong"}
    convex : bool
        Every face is known to be convex (the generated fine tessellations): fan them
        directly instead of asking :func:`scanline.triangulate.triangulate`.
    """
    prepared = prepare_scene(scene, shading=shading)
    corners, triangle_face = fan_triangles(prepared) if convex else triangulate(prepared)
    ia = ambient_intensity(scene)
    triangle_object = prepared.face_object[triangle_face]
    out = {}
    for index, obj in enumerate(scene.objects):
        mine = corners[triangle_object == index]
        if len(mine) == 0:
            continue
        p = prepared.p_world[prepared.corner_vertex[mine]].reshape(-1, 3)
        n = prepared.n_corner_world[mine].reshape(-1, 3)
        out[f"object_{index:03d}"] = build_mesh(
            f"object_{index:03d}", p, n, bsdf_dict(obj, specular=specular), ambient_dict(obj, ia)
        )
    return out


def true_surface_shapes(scene: Scene, *, specular: str) -> dict[str, object]:
    """The shapes the meshes approximate (``true-surface``); see the module docstring.

    Raises
    ------
    NoTrueSurface
        When an object is not a primitive (read from a mesh file or given inline).
    """
    ia = ambient_intensity(scene)
    out: dict[str, object] = {}
    fine_objects = []
    for index, obj in enumerate(scene.objects):
        kind = (obj.primitive or {}).get("kind")
        if kind is None:
            raise NoTrueSurface(f"object {obj.name!r} is not a primitive: no known true surface")
        key = f"object_{index:03d}"
        if kind == "sphere" and (radius := _similarity_scale(obj.world_from_model)) is not None:
            centre = obj.world_from_model[:3, 3]
            out[key] = {
                "type": "sphere",
                "center": [float(v) for v in centre],
                "radius": 0.5 * radius,
                "bsdf": bsdf_dict(obj, specular=specular),
                "emitter": ambient_dict(obj, ia),
            }
        elif kind in FINE:
            mesh = primitives.PRIMITIVES[kind](**FINE[kind])
            fine_objects.append(
                (index, dataclasses.replace(obj, mesh=mesh, shading="phong",
                                            crease_angle_deg=FINE_CREASE_DEG))
            )  # fmt: skip
        else:  # polyhedra: the polygons are the true surface, with their face normals
            fine_objects.append((index, dataclasses.replace(obj, shading="flat")))
    if fine_objects:
        sub = dataclasses.replace(scene, objects=tuple(o for _, o in fine_objects))
        meshes = mesh_shapes(sub, shading=None, specular=specular, convex=True)
        for local, (index, _) in enumerate(fine_objects):
            if (key := f"object_{local:03d}") in meshes:
                out[f"object_{index:03d}"] = meshes[key]
    return out


def fan_triangles(prepared) -> tuple[np.ndarray, np.ndarray]:
    """Fans ``(s, s+k, s+k+1)`` of every face: (T, 3) corner indices and (T,) their faces."""
    counts = np.diff(prepared.face_start)
    n_tri = np.maximum(counts - 2, 0)
    face_of = np.repeat(np.arange(len(counts)), n_tri)
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    s = prepared.face_start[face_of]
    return np.stack([s, s + k + 1, s + k + 2], axis=1).astype(np.int64), face_of.astype(np.int64)


def build_mesh(name: str, p_world: np.ndarray, n_world: np.ndarray, bsdf: dict, emitter: dict):
    """An in-memory ``mi.Mesh`` of independent triangles (3 vertices each, no sharing).

    Parameters
    ----------
    p_world, n_world : (3T, 3) float
        Corner positions and unit shading normals, world space, triangle after triangle.
    """
    m = mi()
    p_world = np.ascontiguousarray(p_world, dtype=np.float32)
    n_world = np.ascontiguousarray(n_world, dtype=np.float64)
    # a corner with no normal (degenerate face) takes its triangle's geometric normal
    bad = np.linalg.norm(n_world, axis=1) < 1e-12
    if bad.any():
        tri = p_world.reshape(-1, 3, 3).astype(np.float64)
        g = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
        n_world[bad] = np.repeat(g, 3, axis=0)[bad]
    triangles = len(p_world) // 3
    props = m.Properties()
    props["bsdf"] = m.load_dict(bsdf)
    props["emitter"] = m.load_dict(emitter)
    mesh = m.Mesh(name, 3 * triangles, triangles, props, has_vertex_normals=True)
    params = m.traverse(mesh)
    params["vertex_positions"] = m.Float(p_world.ravel())
    params["vertex_normals"] = m.Float(n_world.astype(np.float32).ravel())
    params["faces"] = m.UInt32(np.arange(3 * triangles, dtype=np.uint32))
    params.update()
    return mesh


# --- the whole scene -------------------------------------------------------------------------


def scene_dict(
    scene: Scene,
    *,
    reference: str,
    shading: str | None = None,
    width_px: int | None = None,
    height_px: int | None = None,
    specular: str | None = None,
) -> dict:
    """The Mitsuba scene dict of one reference kind (meshes already built, not yet loaded).

    Parameters
    ----------
    scene : Scene
    reference : {"same-mesh", "true-surface"}
    shading : {"flat", "gouraud", "phong"} or None
        The technique override of the scanline render being checked (``same-mesh`` only:
        it decides the normals; the true surface does not depend on it).
    width_px, height_px : int or None
        Image size (default: the camera's).
    specular : {"blinn", "phong"} or None
        Override of the scene's highlight form.
    """
    if reference not in REFERENCE_KINDS:
        raise ValueError(f"expected a reference kind in {REFERENCE_KINDS}, got {reference!r}")
    specular = specular or scene.specular
    width = int(width_px or scene.camera.width_px)
    height = int(height_px or scene.camera.height_px)
    if reference == "same-mesh":
        shapes = mesh_shapes(scene, shading=shading, specular=specular)
    else:
        shapes = true_surface_shapes(scene, specular=specular)
    return {
        "type": "scene",
        "integrator": {
            "type": "thesis_direct",
            "background": [float(v) for v in scene.camera.background_linear],
        },
        "sensor": sensor_dict(scene, width_px=width, height_px=height),
        **light_dicts(scene),
        **shapes,
    }


def mitsuba_scene(scene: Scene, **kwargs):
    """Build and load the Mitsuba scene of one reference kind (see :func:`scene_dict`).

    Returns
    -------
    mitsuba.Scene
    """
    return mi().load_dict(scene_dict(scene, **kwargs))


def render(mitsuba_scene_, *, seed: int = 0) -> np.ndarray:
    """Render a converted scene: (H, W, 3) float32 linear RGB, row 0 at the top."""
    m = mi()
    image = m.render(mitsuba_scene_, spp=1, seed=seed)
    return np.array(image, dtype=np.float32)[..., :3]


# --- helpers ---------------------------------------------------------------------------------


def mi():
    """The ``mitsuba`` module with the plugins registered and the variant set."""
    plugins.register()
    return plugins.mi


def _rgb(value) -> dict:
    return {"type": "rgb", "value": [float(v) for v in np.broadcast_to(value, (3,))]}


def _similarity_scale(world_from_model: np.ndarray) -> float | None:
    """The uniform scale of a rotation-and-uniform-scale matrix, else None."""
    a = world_from_model[:3, :3]
    gram = a.T @ a
    s2 = float(np.mean(np.diag(gram)))
    if s2 <= 0.0 or not np.allclose(gram, s2 * np.eye(3), rtol=1e-9, atol=1e-12 * s2):
        return None
    return math.sqrt(s2)
