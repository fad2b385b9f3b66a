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
    The shape the mesh approximates, analytic where Mitsuba has the shape
    (:func:`analytic_shapes`): ``sphere`` for a sphere placed by a similarity transform, an
    open ``cylinder`` with two ``disk`` caps for a cylinder whose radial scale is uniform, a
    ``rectangle`` for a plane (mirrored or not: placed so that their normals point out); else a
    very fine tessellation (:data:`FINE`) of the primitive (the cone, a non-uniformly scaled
    sphere or cylinder), or the exact polygons with face normals (the cube: Mitsuba's own
    ``cube`` is a triangle mesh too); both of these come from ``prepare_scene``, which rewinds
    the faces of a mirrored object so that they face out. Analytic shapes share no
    edges between facets, so no ray slips through (the fine 2048-side cylinder let rays
    exactly on an edge between two quads through). Measures tessellation plus technique: what
    a user sees. Objects read from mesh files have no known true surface.
``exact-shadows``
    ``same-mesh`` with a shadow ray per light at every shading point (``thesis_direct`` with
    ``shadows``; CONVENTIONS.md, Shadows): the exact answer that shadow volumes and shadow
    maps approximate, so that against it what remains is the shadow technique's own error.
    The scene's per-light ``shadows`` and per-object ``casts_shadows`` and
    ``receives_shadows`` are honoured (:func:`casts_shadows`, :func:`receives_shadows`,
    :func:`light_shadowed`). On a scene whose ``[render] shadows`` is not ``"none"``
    (:func:`scene_shadows`) it replaces ``same-mesh`` in the evaluation
    (:func:`reference_kinds`), and the ``true-surface`` reference traces shadow rays too (the
    analytic shapes casting them: what a user sees).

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
Back faces of *closed opaque* objects  Culled too: ``thesis_direct`` passes a ray through a
are culled                            closed opaque object's back face (geometric normal away
                                      from the viewer) and goes on, up to ``MAX_PASSES`` (64)
                                      surfaces in all.
                                      Matters where a ray first meets one: a camera inside the
                                      object, a closed mesh with holes, or a ray grazing a rim
                                      (``cylinder-point`` pixel (542, 803), 1.000004 x the
                                      radius, reached the bottom cap's inside).
Transparency: per pixel the layers    ``thesis_direct`` walks the surfaces along the pixel's
sorted by depth, cut at the nearest   ray, nearest first, blending each with its BSDF's
opaque one, blended back to front     deterministic null transmission ``kt`` (linear, or
(linear or Kay-Greenberg ``kt``)      Kay-Greenberg against the camera's view axis, as the
                                      scanline renderer computes it), up to ``MAX_PASSES``
                                      (64) surfaces; back faces of transparent closed objects
                                      are layers. Near exact: Phong on the transparent scenes
                                      78-139 dB (``quad-stack-32``: 32 layers, 139 dB); the
                                      thesis scene 63 dB, max 0.15 on one pixel at the
                                      middle cube's corner, which the fill rule puts inside
                                      that layer and Embree outside (quick, LDR).
Silhouette of a tessellated object    ``true-surface`` only: the analytic outline. Meant to be
                                      measured; it dominates whole-image PSNR against the true
                                      surface (about 30 dB), so the report adds a PSNR inside
                                      both silhouettes.
Shadows (``exact-shadows``): the      A shadow ray from the visible point on the pixel centre's
volume or map decides, per pixel, at  ray to each light, offset off the point's own triangle:
the visible point, whether each       exact, up to float32 rounding of the offset. A point
light reaches it                      whose segment grazes a caster's edge may be decided
                                      either way (Embree's watertight test against the
                                      volume's scan conversion). Meant to be measured: it is
                                      the shadow technique's whole error.
Near plane clips polygons             ``near_clip`` on the camera: the same depth limit.
``spec^n`` with ``spec = 0, n = 0``   ``0^0 = 1`` in both.
====================================  =========================================================
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from scanline.prepare import prepare_scene
from scanline.primitives import PRIMITIVES
from scanline.scene import NO_CUTOFF, Scene, SceneObject
from scanline.triangulate import triangulate

from . import plugins

REFERENCE_KINDS = ("same-mesh", "true-surface", "exact-shadows")
#: The reference kinds whose meshes carry the technique's normals (keyed by the technique).
SAME_MESH_KINDS = ("same-mesh", "exact-shadows")
#: Claim 5's reference kind (:mod:`crosscheck.physical`), apart from the CI kinds above: it
#: scores the transparency *model* on scene variants, not every scene's render.
PHYSICAL = "physical"
#: Tessellation used as the true surface of curved primitives with no analytic Mitsuba shape
#: (the cone; a sphere or cylinder under a transform the analytic shape cannot express).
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
    "true-surface": "Mitsuba on the shape the mesh approximates (analytic sphere, cylinder with disk "
    "caps and rectangle; a very fine tessellation of the cone; exact polyhedra): tessellation plus "
    "technique, what a user sees.",
    "exact-shadows": "Mitsuba on the same polygons and vertex normals with a shadow ray to every light from "
    "every shading point (opaque casters block, each transparent surface crossed filters by its kt): the exact "
    "shadows that shadow volumes and shadow maps approximate; it replaces same-mesh on scenes rendered with "
    "shadows.",
    "physical": "Mitsuba on the same polygons with every closed transparent object an index-matched shell "
    "of absorbing, glowing medium (Beer-Lambert along the ray's path through it, no refraction): what real "
    "coloured glass would show; claim 5 scores linear and Kay-Greenberg transparency against it.",
    "area-coverage": "Mitsuba on the same polygons and vertex normals with a 16 x 16 grid of centred rays "
    "per pixel, box-filtered (crosscheck/antialias.py): the exact area coverage an m x n antialiasing "
    "approximates; claim 8 scores the scanline renderer's antialiasing against it.",
}


class NoTrueSurface(ValueError):
    """The scene holds an object (a mesh file) whose true surface is unknown."""


# --- shadows ---------------------------------------------------------------------------------


def scene_shadows(scene: Scene) -> str:
    """The scene's shadow technique, ``[render] shadows``: ``"none"``, ``"volumes"`` or ``"map"``."""
    return str(getattr(scene, "shadows", "none") or "none")


def casts_shadows(obj: SceneObject) -> bool:
    """Whether an object's faces block or filter shadow rays (``casts_shadows``, default true)."""
    return bool(getattr(obj, "casts_shadows", True))


def receives_shadows(obj: SceneObject) -> bool:
    """Whether an object's points can be shadowed (``receives_shadows``, default true)."""
    return bool(getattr(obj, "receives_shadows", True))


def light_shadowed(light) -> bool:
    """Whether a light's contribution can be shadowed (its ``shadows``, default true)."""
    return bool(getattr(light, "shadows", True))


def traces_shadows(scene: Scene, reference: str) -> bool:
    """Whether the reference of this kind traces shadow rays on this scene."""
    return reference == "exact-shadows" or (reference == "true-surface" and scene_shadows(scene) != "none")


def reference_kinds(scene: Scene) -> tuple[str, ...]:
    """The reference kinds a scene's renders are scored against in the evaluation.

    ``same-mesh`` and ``true-surface``; ``exact-shadows`` in place of ``same-mesh`` when the
    scene is rendered with shadows; no ``true-surface`` when an object is not a primitive.
    """
    first = "exact-shadows" if scene_shadows(scene) != "none" else "same-mesh"
    if any(obj.primitive is None for obj in scene.objects):
        return (first,)
    return (first, "true-surface")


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
        out[key] = {
            "type": "thesis_light",
            "position": [float(v) for v in light.position],
            "intensity": [float(v) for v in light.intensity],
            "attenuation": [float(v) for v in light.attenuation],
            "spot": spot,
            "axis": [float(v) for v in (light.direction if spot else (0.0, 0.0, -1.0))],
            "exponent": float(light.exponent) if spot else 0.0,
            "cos_cutoff": light.cos_cutoff if spot else NO_CUTOFF,
            "flaps_min": [float(v) for v in light.flaps[:, 0]],
            "flaps_max": [float(v) for v in light.flaps[:, 1]],
        }
    return out


# --- surfaces --------------------------------------------------------------------------------


def bsdf_dict(obj: SceneObject, *, specular: str, view_axis=(0.0, 0.0, -1.0)) -> dict:
    """The object's material as a ``thesis_bsdf``.

    A transparent material (``Material.transparent``) keeps its model, ``linear`` or
    ``kay-greenberg``, with ``kt_min``, ``kt_max`` and ``kt_power`` and the camera's
    ``view_axis`` (world space, unit) that Kay-Greenberg's ``Nz`` is measured against; an
    opaque one is ``"opaque"``.
    """
    m = obj.material
    out = {
        "type": "thesis_bsdf",
        "kd": [float(v) for v in m.kd],
        "ks": [float(v) for v in m.ks],
        "n": float(m.n),
        "specular": specular,
        "two_sided": not obj.closed,
        "transparency": "opaque",
        "casts_shadows": casts_shadows(obj),
        "receives_shadows": receives_shadows(obj),
    }
    if m.transparent:
        kt_min, kt_max = m.kt_range
        out.update(
            transparency=m.transparency, kt_min=[float(v) for v in kt_min], kt_max=[float(v) for v in kt_max],
            kt_power=float(m.kt_power), view_axis=[float(v) for v in view_axis],
        )  # fmt: skip
    return out


def view_axis(scene: Scene) -> np.ndarray:
    """The camera's view axis in world space: the unit vector from the eye to the centre of interest."""
    axis = np.asarray(scene.camera.look_at, float) - np.asarray(scene.camera.eye, float)
    return axis / np.linalg.norm(axis)


def ambient_dict(obj: SceneObject, ia: np.ndarray) -> dict:
    """``ka * Ia`` as an ``area`` emitter that light sampling never picks."""
    return {
        "type": "area",
        "radiance": _rgb(obj.material.ka * ia),
        "sampling_weight": 0.0,
    }


def mesh_shapes(
    scene: Scene,
    *,
    shading: str | None,
    specular: str,
    convex: bool = False,
    media: dict | None = None,
    inward: frozenset = frozenset(),
    build=None,
) -> dict[str, object]:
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
    media : dict of int to (3,) float, or None
        Objects (by index) that are shells of an absorbing medium for ``thesis_physical``,
        with the medium's ``sigma`` (per world unit): their BSDF gets ``transparency =
        "medium"`` (:mod:`crosscheck.physical`).
    inward : set of int
        Objects (by index) turned inside out (winding reversed, normals negated): the inner
        wall of a hollow shell, whose outside is the medium.
    build : callable or None
        ``build(name, p_world, n_world, bsdf, emitter)`` makes each object's shape; default
        :func:`build_mesh` (an ``mi.Mesh``). :mod:`crosscheck.export` passes its own, to write
        the same triangles to PLY files.
    """
    build = build or build_mesh
    prepared = prepare_scene(scene, shading=shading)
    corners, triangle_face = fan_triangles(prepared) if convex else triangulate(prepared)
    ia = scene.ambient
    triangle_object = prepared.face_object[triangle_face]
    out = {}
    for index, obj in enumerate(scene.objects):
        mine = corners[triangle_object == index]
        if len(mine) == 0:
            continue
        if index in inward:
            mine = mine[:, ::-1]
        p = prepared.p_world[prepared.corner_vertex[mine]].reshape(-1, 3)
        n = prepared.n_corner_world[mine].reshape(-1, 3) * (-1.0 if index in inward else 1.0)
        bsdf = bsdf_dict(obj, specular=specular, view_axis=view_axis(scene))
        if media and index in media:
            bsdf.update(transparency="medium", sigma=[float(v) for v in media[index]])
        out[f"object_{index:03d}"] = build(f"object_{index:03d}", p, n, bsdf, ambient_dict(obj, ia))
    return out


def true_surface_shapes(scene: Scene, *, specular: str, build=None) -> dict[str, object]:
    """The shapes the meshes approximate (``true-surface``); see the module docstring.

    Analytic Mitsuba shapes where the object's transform allows them (:func:`analytic_shapes`),
    else a very fine tessellation (:data:`FINE`) of a curved primitive, else (cube) the
    polygons themselves with their face normals. An object may give several shapes (a
    cylinder: its wall and two caps), keyed ``object_NNN``, ``object_NNN_top``...

    Raises
    ------
    NoTrueSurface
        When an object is not a primitive (read from a mesh file or given inline).
    """
    ia = scene.ambient
    out: dict[str, object] = {}
    fine_objects = []
    for index, obj in enumerate(scene.objects):
        kind = (obj.primitive or {}).get("kind")
        if kind is None:
            raise NoTrueSurface(f"object {obj.name!r} is not a primitive: no known true surface")
        key = f"object_{index:03d}"
        bsdf = bsdf_dict(obj, specular=specular, view_axis=view_axis(scene))
        material = {"bsdf": bsdf, "emitter": ambient_dict(obj, ia)}
        if (analytic := analytic_shapes(kind, obj.world_from_model)) is not None:
            for part, shape in analytic.items():
                out[key + part] = {**shape, **material}
        elif kind in FINE:
            mesh = PRIMITIVES[kind].build(**FINE[kind])
            fine_objects.append(
                (index, dataclasses.replace(obj, mesh=mesh, shading="phong",
                                            crease_angle_deg=FINE_CREASE_DEG))
            )  # fmt: skip
        else:  # polyhedra: the polygons are the true surface, with their face normals
            fine_objects.append((index, dataclasses.replace(obj, shading="flat")))
    if fine_objects:
        sub = dataclasses.replace(scene, objects=tuple(o for _, o in fine_objects))
        meshes = mesh_shapes(sub, shading=None, specular=specular, convex=True, build=build)
        for local, (index, _) in enumerate(fine_objects):
            if (key := f"object_{local:03d}") in meshes:
                out[f"object_{index:03d}"] = meshes[key]
    return out


# Mitsuba's canonical shapes placed on ours (scanline/primitives.py): 4 x 4 model-from-local
# matrices. Mitsuba's cylinder has radius 1 about the z axis from z = 0 to 1, its disk and
# rectangle lie in z = 0 facing +z ([-1, 1]^2 for the rectangle); ours have radius 0.5 about
# the y axis from y = -0.5 to 0.5, the plane is [-0.5, 0.5]^2 in y = 0 facing +y, and caps face
# out. Local x -> model x, local y -> model -z, local z -> model y (right-handed; +z to +y).
_Y_UP = np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -0.5, 0.0]])
_Y_DOWN = np.array([[0.5, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.5, 0.0]])  # local z -> model -y


def _placed(linear: np.ndarray, origin) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = linear
    m[:3, 3] = origin
    return m


#: Local x -> -x: a point symmetry of every shape above (the rectangle [-1, 1]^2, the disk, the
#: cylinder about z). Mitsuba orients these shapes by the handedness of their to_world, so a
#: mirroring placement would turn them inside out; folding local x as well gives the same point
#: set under a positive determinant, with normals outward (as ``prepare_scene`` rewinds faces).
LOCAL_X_MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])
CYLINDER_WALL = _placed(_Y_UP, (0.0, -0.5, 0.0))
CYLINDER_TOP = _placed(_Y_UP, (0.0, 0.5, 0.0))
CYLINDER_BOTTOM = _placed(_Y_DOWN, (0.0, -0.5, 0.0))
PLANE = _placed(_Y_UP, (0.0, 0.0, 0.0))


def analytic_shapes(kind: str, world_from_model: np.ndarray) -> dict[str, dict] | None:
    """Mitsuba's analytic shapes for a primitive under ``world_from_model``, or None.

    - ``sphere`` under a similarity (rotation, uniform scale, translation): ``sphere``;
    - ``cylinder`` whose radial scale is uniform and unsheared against its axis (what
      Mitsuba's ``cylinder`` can express; it rebuilds its transform from the polar
      decomposition): an open ``cylinder`` for the wall and two ``disk`` caps facing out;
    - ``plane``: a ``rectangle`` (any affine map: Mitsuba intersects it in object space).

    A mirroring ``world_from_model`` (negative determinant) places the cylinder, disks and
    rectangle through :data:`LOCAL_X_MIRROR`, so that their normals point out of the mirrored
    object as the scanline renderer's do.

    Analytic shapes share no edges, so no ray can slip between two facets (the 2048-side fine
    cylinder let rays through on exact edge directions), and their normals are exact.

    Returns
    -------
    dict of str to dict or None
        Shape dicts without material, keyed by a suffix of the object's key (``""`` for the
        main shape, ``"_top"``, ``"_bottom"`` for caps); None: no analytic form here.
    """
    m = mi()
    if kind == "sphere" and (scale := _similarity_scale(world_from_model)) is not None:
        centre = world_from_model[:3, 3]
        return {"": {"type": "sphere", "center": [float(v) for v in centre], "radius": 0.5 * scale}}
    det = np.linalg.det(world_from_model[:3, :3])
    unmirror = LOCAL_X_MIRROR if det < 0.0 else np.eye(4)

    def to_world(model_from_local: np.ndarray):
        return m.ScalarTransform4f(world_from_model @ model_from_local @ unmirror)

    if kind == "cylinder" and _cylinder_compatible(world_from_model[:3, :3] @ _Y_UP @ unmirror[:3, :3]):
        return {
            "": {"type": "cylinder", "to_world": to_world(CYLINDER_WALL)},
            "_top": {"type": "disk", "to_world": to_world(CYLINDER_TOP)},
            "_bottom": {"type": "disk", "to_world": to_world(CYLINDER_BOTTOM)},
        }
    if kind == "plane" and abs(det) > 0.0:
        return {"": {"type": "rectangle", "to_world": to_world(PLANE)}}
    return None


def _cylinder_compatible(world_from_local: np.ndarray) -> bool:
    """Columns x, y (radial) of equal length, all three orthogonal, determinant positive."""
    gram = world_from_local.T @ world_from_local
    r2 = 0.5 * (gram[0, 0] + gram[1, 1])
    scale2 = max(r2, gram[2, 2])
    off = gram - np.diag(np.diag(gram))
    return (
        np.linalg.det(world_from_local) > 0.0
        and abs(gram[0, 0] - gram[1, 1]) <= 1e-9 * scale2
        and bool(np.all(np.abs(off) <= 1e-9 * scale2))
    )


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
    build=None,
) -> dict:
    """The Mitsuba scene dict of one reference kind (meshes already built, not yet loaded).

    Parameters
    ----------
    scene : Scene
    reference : {"same-mesh", "true-surface", "exact-shadows"}
    shading : {"flat", "gouraud", "phong"} or None
        The technique override of the scanline render being checked (``same-mesh`` and
        ``exact-shadows`` only: it decides the normals; the true surface does not depend on it).
    width_px, height_px : int or None
        Image size (default: the camera's).
    specular : {"blinn", "phong"} or None
        Override of the scene's highlight form.
    build : callable or None
        How mesh shapes are made (:func:`mesh_shapes`); default :func:`build_mesh`.
    """
    if reference not in REFERENCE_KINDS:
        raise ValueError(f"expected a reference kind in {REFERENCE_KINDS}, got {reference!r}")
    specular = specular or scene.specular
    width = int(width_px or scene.camera.width_px)
    height = int(height_px or scene.camera.height_px)
    if reference in SAME_MESH_KINDS:
        shapes = mesh_shapes(scene, shading=shading, specular=specular, build=build)
    else:
        shapes = true_surface_shapes(scene, specular=specular, build=build)
    integrator = {"type": "thesis_direct", "background": [float(v) for v in scene.camera.background_linear]}
    lights = light_dicts(scene)
    if traces_shadows(scene, reference):
        pairs = zip(lights, _direct_lights(scene), strict=True)
        unshadowed = [key for key, light in pairs if not light_shadowed(light)]
        integrator.update(shadows=True, unshadowed=",".join(unshadowed))
    return {
        "type": "scene",
        "integrator": integrator,
        "sensor": sensor_dict(scene, width_px=width, height_px=height),
        **lights,
        **shapes,
    }


def _direct_lights(scene: Scene) -> list:
    """The non-ambient lights, in the order :func:`light_dicts` keys them."""
    return [light for light in scene.lights if light.kind != "ambient"]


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
