"""Peer renderer (timing only): pyrender, what many Python users reach for, headless on EGL.

pyrender draws through OpenGL (PyOpenGL, here on Mesa's llvmpipe through EGL, like
:mod:`benchmarks.peers.llvmpipe`) with **its own** shading model: glTF metallic-roughness
PBR, output gamma-encoded (``pow(c, 1/2.2)``) and clamped to 8 bits. It cannot evaluate the
thesis' model, so its images are *not* compared with ours; it is timed on the same geometry,
camera and light placement, to show what an off-the-shelf Python renderer costs per frame.

What is the same: the polygons and corner normals of :func:`scanline.prepare.prepare_scene`
triangulated by :func:`scanline.triangulate.triangulate` (flat objects carry their face
normals at every corner), the camera (vertical fov or parallel view height, near plane), the
lights' positions and directions, back-face culling of closed objects (open objects are
``doubleSided``). What differs: the shading model (``kd`` becomes the base colour, metallic 0,
roughness from the exponent ``n``), attenuation (pyrender: inverse square), spots (pyrender:
smooth falloff between an inner and outer cone), no Warn flaps; ambient is pyrender's
``ambient_light`` times the base colour.

Per frame: ``OffscreenRenderer.render`` (draw, ``glReadPixels`` of colour and depth into
NumPy, row flip). Setup: the context and the first render (pyrender compiles its shaders
and uploads the meshes lazily on it). ``PYOPENGL_PLATFORM=egl`` and ``LP_NUM_THREADS`` must be
set before PyOpenGL is first imported: run this peer in its own process.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.peers.timing import FrameTimes, lap, peer_parser, run_command_line, time_repeated
from crosscheck.environment import machine_info
from scanline.camera import make_view
from scanline.prepare import prepare_scene
from scanline.scene import Scene, load_scene
from scanline.triangulate import triangulate


def _pyrender():
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    os.environ.setdefault("LP_NUM_THREADS", str(len(os.sched_getaffinity(0))))
    import pyrender

    return pyrender


class PyrenderRenderer:
    """Our scene's geometry, camera and lights in a pyrender scene, rendered offscreen.

    Parameters
    ----------
    scene : Scene
    width, height : int or None
        Image size (None: the camera's).
    shading : {"flat", "gouraud", "phong"} or None
        Only decides the normals (face normals for flat); pyrender shades per pixel.
    """

    def __init__(
        self,
        scene: Scene,
        width: int | None = None,
        height: int | None = None,
        *,
        shading: str | None = None,
    ) -> None:
        pyrender = _pyrender()
        self.shading = shading
        self.view = make_view(scene.camera, width_px=width, height_px=height)
        setup: dict[str, float] = {}
        clock = time.perf_counter()

        # Build the pyrender scene from the prepared geometry
        prepared = prepare_scene(scene, shading=shading)
        corners, triangle_face = triangulate(prepared)
        triangle_object = prepared.face_object[triangle_face]
        self.pr_scene = pyrender.Scene(
            ambient_light=np.append(scene.ambient, 1.0),
            bg_color=np.append(scene.camera.background_linear, 1.0),
        )
        for index, obj in enumerate(scene.objects):
            mine = corners[triangle_object == index]
            if len(mine) == 0:
                continue
            m = obj.material
            material = pyrender.MetallicRoughnessMaterial(
                baseColorFactor=[*np.clip(m.kd, 0.0, 1.0), 1.0],
                metallicFactor=0.0,
                # a rough stand-in for the highlight exponent: sharper highlight, smoother
                roughnessFactor=float(np.clip(math.sqrt(2.0 / (m.n + 2.0)), 0.05, 1.0)),
                doubleSided=not obj.closed,
            )
            primitive = pyrender.Primitive(
                positions=prepared.p_world[prepared.corner_vertex[mine]].reshape(-1, 3),
                normals=prepared.n_corner_world[mine].reshape(-1, 3),
                material=material,
            )
            self.pr_scene.add(pyrender.Mesh([primitive]))
        for light in scene.lights:
            self._add_light(pyrender, light)
        self.pr_scene.add(self._camera(pyrender, scene), pose=self.view.world_from_camera)
        setup["build_s"], clock = lap(clock)

        # The context, then the first render (shader compilation, upload)
        self.renderer = pyrender.OffscreenRenderer(self.view.width_px, self.view.height_px)
        setup["context_s"], clock = lap(clock)
        self.renderer.render(self.pr_scene)
        setup["first_frame_s"], clock = lap(clock)
        self.setup_seconds = setup

    def render(self) -> np.ndarray:
        """One frame: (H, W, 3) uint8, pyrender's gamma-encoded colour, row 0 at the top."""
        colour, _depth = self.renderer.render(self.pr_scene)
        return colour

    def time_frames(self, *, repeats: int = 30, warmup: int = 3) -> FrameTimes:
        """Per-frame time of :meth:`render` (draw and read back colour and depth)."""
        return time_repeated(self.render, repeats=repeats, warmup=warmup)

    def info(self) -> dict:
        import OpenGL
        import pyrender

        return {
            "peer": "pyrender",
            "pyrender": pyrender.__version__,
            "pyopengl": OpenGL.__version__,
            "platform": os.environ.get("PYOPENGL_PLATFORM"),
            "lp_num_threads": int(os.environ.get("LP_NUM_THREADS", "0")) or None,
            "width": self.view.width_px,
            "height": self.view.height_px,
            "shading": self.shading or "scene",
            "model": "pyrender metallic-roughness (not the thesis model: timing only)",
            "setup": dict(self.setup_seconds),
        }

    def release(self) -> None:
        self.renderer.delete()

    def _camera(self, pyrender, scene: Scene):
        cam, view = scene.camera, self.view
        aspect = view.width_px / view.height_px
        if view.perspective:
            return pyrender.PerspectiveCamera(yfov=math.radians(cam.fov_deg), aspectRatio=aspect, znear=cam.near)
        half = 0.5 * cam.view_height
        return pyrender.OrthographicCamera(xmag=half * aspect, ymag=half, znear=cam.near)

    def _add_light(self, pyrender, light) -> None:
        if light.kind == "ambient":
            return
        colour = np.asarray(light.intensity, dtype=np.float64)
        strength = float(colour.max())
        colour = colour / strength if strength > 0.0 else np.ones(3)
        pose = np.eye(4)
        if light.kind in ("point", "spot"):
            pose[:3, 3] = light.position
        if light.kind in ("directional", "spot"):
            # pyrender's directional and spot lights shine down their local -z
            pose[:3, :3] = _frame_looking_along(light.direction)
        if light.kind == "point":
            node = pyrender.PointLight(color=colour, intensity=strength)
        elif light.kind == "directional":
            node = pyrender.DirectionalLight(color=colour, intensity=strength)
        else:
            outer = math.radians(light.cutoff_deg) if light.cutoff_deg is not None else math.pi / 2
            node = pyrender.SpotLight(color=colour, intensity=strength, innerConeAngle=0.0, outerConeAngle=outer)
        self.pr_scene.add(node, pose=pose)


def _frame_looking_along(direction: np.ndarray) -> np.ndarray:
    """A rotation whose -z axis is ``direction`` (unit)."""
    z = -np.asarray(direction, dtype=np.float64)
    z /= np.linalg.norm(z)
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def measure(scene_path: str | Path, *, repeats: int = 30, warmup: int = 3, **options) -> dict:
    """Set up, time ``repeats`` frames after ``warmup``; one JSON-ready record.

    ``options`` are the keyword arguments of :class:`PyrenderRenderer` (``width``, ``height``,
    ``shading``).
    """
    renderer = PyrenderRenderer(load_scene(scene_path), **options)
    try:
        frames = renderer.time_frames(repeats=repeats, warmup=warmup)
        return {
            **renderer.info(),
            "scene": str(scene_path),
            "frame": frames.as_dict(),
            "machine": machine_info(),
        }
    finally:
        renderer.release()


def main(argv: list[str] | None = None) -> int:
    description = "Time one scene's geometry in pyrender (headless, timing only); print JSON."
    parser = peer_parser("pyrender_peer", description, repeats=30, warmup=3)
    # pyrender is an optional extra: its absence is "unavailable here", not a failure
    return run_command_line("pyrender", parser, measure, argv, unavailable=(ImportError,))


if __name__ == "__main__":
    sys.exit(main())
