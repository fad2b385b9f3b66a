"""Peer renderer: two-pass OpenGL shadow maps on Mesa's llvmpipe (headless EGL, CPU only).

The shadows suite's peer for ``shadows = "map"`` (issue 9): the same scene, camera and Phong
model as :mod:`benchmarks.peers.llvmpipe`, with every shadowing light's term multiplied by a
shadow-map lookup, every frame in two passes, as a real-time renderer does it:

1. **depth from the light**: each map face is drawn (casters only, depth only) into a depth
   texture of ``resolution x resolution`` texels, with the face cameras of our own map
   technique (:func:`scanline.shadow_map.map_cameras`: a cube of six widened 90-degree frusta
   for a point light or a spot without a narrow cone, one frustum along a narrow spot's axis,
   the same borders), so both sides store the same texels; a slope-scaled polygon offset
   (``glPolygonOffset``) is the depth bias;
2. **the camera view**: the Phong fragment shader picks a point light's cube face by the major
   axis of ``p - L`` (as :mod:`scanline.shadow_map` does), projects the point into that face and
   reads it with ``texture(sampler2DShadow, ...)``: the hardware's depth comparison with linear
   filtering, a 2 x 2 bilinear percentage-closer filter (our default ``pcf_taps = 1``).

Both passes run in every timed frame (our renderer builds its maps in every render too).
Phong only (the lookup is per pixel); every object must cast and receive shadows, and every
shadowing light be a point or spot light (what the suite's scenes have): anything else is
refused rather than drawn differently from ours.

Differences from ``shadows = "map"`` that remain:

=======================================  ========================================================
what                                     ours / this peer
=======================================  ========================================================
stored depth                             float32 camera depth / 24-bit window z, near and far
                                         fitted to the scene's box as seen from the light
depth bias                               1 texel plus the caster's slope per texel, measured
                                         on the map / ``glPolygonOffset(factor, units)`` in pass 1
filter                                   bilinear blend of the 2 x 2 comparisons / the same,
                                         by llvmpipe's ``GL_LINEAR`` depth comparison
interpolation                            the thesis' screen-space / see llvmpipe.py (``screen``)
=======================================  ========================================================

References
----------
Williams, L. (1978). Casting curved shadows on curved surfaces. SIGGRAPH '78, 270-274.
Reeves, W. T., Salesin, D. H., Cook, R. L. (1987). Rendering antialiased shadows with depth
maps. SIGGRAPH '87, 283-291.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.peers import PeerUnavailable
from benchmarks.peers import llvmpipe as gl
from benchmarks.peers.timing import FrameTimes, lap, peer_parser, run_command_line, time_repeated
from crosscheck.environment import machine_info
from scanline.camera import make_view
from scanline.prepare import SHADING_CODES, prepare_scene
from scanline.scene import Scene, load_scene
from scanline.shadow_map import MAP_CUBE, ShadowMapSettings, map_cameras

#: glPolygonOffset(factor, units) of pass 1: the depth bias (slope-scaled, plus a few steps of
#: the 24-bit depth): a common pair, not swept; with it the cylinder-spots-shadows image is within
#: 54 dB (256 texels) and 60 dB (1024) PSNR of our map render, no acne seen on the lit cylinder.
POLYGON_OFFSET = (2.0, 4.0)

_DEPTH_VERTEX = """#version 330 core
uniform mat4 u_clip_from_world;
in vec3 in_p_world;
void main() { gl_Position = u_clip_from_world * vec4(in_p_world, 1.0); }
"""
_DEPTH_FRAGMENT = """#version 330 core
void main() {}
"""

# one face's lookup: the point in the face's clip space, outside the face (or behind it) lit
_FACE_LOOKUP = """
float face_visibility_{k}(vec3 p) {{
    vec4 q = u_shadow_clip_from_world[{k}] * vec4(p, 1.0);
    if (q.w <= 0.0) return 1.0;
    vec3 t = 0.5 * q.xyz / q.w + 0.5;  // texture coordinates and the reference depth
    if (any(lessThan(t.xy, vec2(0.0))) || any(greaterThan(t.xy, vec2(1.0)))) return 1.0;
    return texture(u_shadow_map_{k}, t);
}}
"""

_CUBE_LIGHT = """
float visibility_{i}(vec3 p) {{
    // the cube face of the major axis of p - L, in scanline.shadow_map.CUBE_AXES' order
    vec3 d = p - u_light_position[{i}];
    vec3 a = abs(d);
    if (a.x >= a.y && a.x >= a.z) return d.x > 0.0 ? face_visibility_{k0}(p) : face_visibility_{k1}(p);
    if (a.y >= a.z) return d.y > 0.0 ? face_visibility_{k2}(p) : face_visibility_{k3}(p);
    return d.z > 0.0 ? face_visibility_{k4}(p) : face_visibility_{k5}(p);
}}
"""

_FRUSTUM_LIGHT = """
float visibility_{i}(vec3 p) {{ return face_visibility_{k0}(p); }}
"""


def _scene_box(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    prepared = prepare_scene(scene, shading="flat")
    return prepared.p_world.min(axis=0), prepared.p_world.max(axis=0)


def _face_clip_from_world(camera, resolution: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """OpenGL's clip matrix of a map face, near and far fitted to the scene's box.

    Near is the distance from the light to the box (no point of the scene is nearer to the
    light, whatever the face: nothing is clipped), kept above the map camera's own near; far is
    the distance to the farthest corner of the box.
    """
    view = make_view(camera, width_px=resolution, height_px=resolution)
    eye = view.eye_world
    nearest = float(np.linalg.norm(np.maximum(lo - eye, 0.0) + np.maximum(eye - hi, 0.0)))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    farthest = float(np.linalg.norm(corners - eye, axis=1).max())
    near = max(view.near, 0.999 * nearest)
    far = max(1.001 * farthest, 2.0 * near)
    clip_from_camera = np.zeros((4, 4))
    clip_from_camera[0, 0], clip_from_camera[1, 1] = view.x_scale, view.y_scale
    clip_from_camera[2, 2] = -(far + near) / (far - near)
    clip_from_camera[2, 3] = -2.0 * far * near / (far - near)
    clip_from_camera[3, 2] = -1.0
    return clip_from_camera @ view.camera_from_world


class ShadowMapRenderer(gl.LlvmpipeRenderer):
    """The scene drawn on llvmpipe with two-pass shadow maps (Phong), setup apart from frames.

    Parameters
    ----------
    scene : Scene
    width, height : int or None
        Image size in pixels; None takes the scene camera's.
    resolution : int
        Texels per side of each map face, border included (as ``shadow_map_resolution``).
    threads : int or None
        ``LP_NUM_THREADS`` (see :func:`benchmarks.peers.llvmpipe.use_threads`).

    Raises
    ------
    PeerUnavailable
        No headless OpenGL context here, or a scene this peer does not draw as ours would.
    """

    def __init__(
        self, scene: Scene, width: int | None = None, height: int | None = None, *, resolution: int = 1024,
        threads: int | None = None,
    ) -> None:  # fmt: skip
        import moderngl

        self.scene, self.shading, self.msaa, self.interpolation = scene, "phong", 0, "screen"
        self.resolution = int(resolution)
        self.threads = gl.use_threads(threads)
        lights = [lt for lt in scene.lights if lt.kind != "ambient" and lt.shadows]
        if any(lt.kind not in ("point", "spot") for lt in lights):
            raise PeerUnavailable("only point and spot lights cast shadows in this peer")
        if not all(o.casts_shadows and o.receives_shadows and not o.material.transparent for o in scene.objects):
            raise PeerUnavailable("every object must be an opaque caster and a receiver in this peer")
        setup: dict[str, float] = {}
        clock = time.perf_counter()
        self.ctx = gl.create_context()
        setup["context_s"], clock = lap(clock)

        self.view = make_view(scene.camera, width_px=width, height_px=height)
        prepared = prepare_scene(scene, shading="phong")
        geometry = gl._geometry(prepared)
        self.clip_from_world, self.near, self.far = gl._clip_from_world(
            self.view, geometry.streams["in_p_world"].astype(np.float64)
        )
        self.triangle_count = len(geometry.triangles)
        # the map faces: our own technique's cameras, one clip matrix each
        lo, hi = _scene_box(scene)
        settings = ShadowMapSettings(resolution=self.resolution)
        direct = [lt for lt in scene.lights if lt.kind != "ambient"]
        self.face_clip, faces_of = [], {}
        for i, light in enumerate(direct):
            if not light.shadows:
                continue
            kind, cameras = map_cameras(light, scene, settings)
            faces_of[i] = (kind, list(range(len(self.face_clip), len(self.face_clip) + len(cameras))))
            self.face_clip += [_face_clip_from_world(c, self.resolution, lo, hi) for c in cameras]
        setup["prepare_s"], clock = lap(clock)

        vertex, fragment = self._phong_sources(faces_of, two_sided=False)
        self.programs = {
            closed: self.ctx.program(vertex_shader=vertex, fragment_shader=fragment)
            for closed, fragment in ((True, fragment), (False, self._phong_sources(faces_of, two_sided=True)[1]))
        }
        self._depth_program = self.ctx.program(vertex_shader=_DEPTH_VERTEX, fragment_shader=_DEPTH_FRAGMENT)
        setup["compile_s"], clock = lap(clock)

        self._buffers = {name: self.ctx.buffer(a.tobytes()) for name, a in geometry.streams.items()}
        self._index = self.ctx.buffer(geometry.triangles.tobytes())
        self._materials = self._material_texture()
        self._draws, self._depth_draws = [], []
        for technique, closed, first, count in geometry.groups:
            if technique != SHADING_CODES["phong"]:
                raise AssertionError("prepare_scene(shading='phong') gave another technique")
            program = self.programs[closed]
            content = [(self._buffers[n], "1i" if n == "in_object" else "3f", n) for n in self._buffers if n in program]
            vao = self.ctx.vertex_array(program, content, self._index, index_element_size=4)
            self._draws.append((vao, closed, 3 * first, 3 * count))
            depth_vao = self.ctx.vertex_array(
                self._depth_program, [(self._buffers["in_p_world"], "3f", "in_p_world")], self._index,
                index_element_size=4,
            )  # fmt: skip
            self._depth_draws.append((depth_vao, closed, 3 * first, 3 * count))
        # the maps: one depth texture per face, compared in hardware, bilinear (2 x 2 PCF)
        size = (self.resolution, self.resolution)
        self._maps, self._map_targets = [], []
        for _ in self.face_clip:
            texture = self.ctx.depth_texture(size)
            texture.compare_func = "<="
            texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
            texture.repeat_x = texture.repeat_y = False
            self._maps.append(texture)
            self._map_targets.append(self.ctx.framebuffer(depth_attachment=texture))
        for program in self.programs.values():
            self._set_uniforms(program)
            for k in range(len(self._maps)):
                program[f"u_shadow_map_{k}"].value = 1 + k
            if self.face_clip:
                program["u_shadow_clip_from_world"].write(
                    np.ascontiguousarray(np.transpose(self.face_clip, (0, 2, 1)), dtype="f4").tobytes()
                )
        self.vertex_bytes = sum(b.size for b in self._buffers.values()) + self._index.size
        setup["upload_s"], clock = lap(clock)

        size = (self.view.width_px, self.view.height_px)
        self._target = self.ctx.framebuffer(
            color_attachments=[self.ctx.renderbuffer(size, 4, dtype="f4")],
            depth_attachment=self.ctx.depth_renderbuffer(size),
        )
        self._resolved = self._target
        self._readback = np.empty((size[1], size[0], 4), dtype=np.float32)
        setup["framebuffer_s"], clock = lap(clock)
        self.draw()
        setup["first_frame_s"], clock = lap(clock)
        self.setup_seconds = setup

    def _phong_sources(self, faces_of: dict, *, two_sided: bool) -> tuple[str, str]:
        """The Phong program with each shadowing light's weight multiplied by its lookup."""
        direct = [lt for lt in self.scene.lights if lt.kind != "ambient"]
        blocks = []
        for i, light in enumerate(direct):
            spot = ""
            if light.kind == "spot":
                spot = gl._SPOT_GAMMA.format(i=i)
                if light.cutoff_deg is not None:
                    spot += gl._SPOT_CUTOFF.format(i=i)
                if light.exponent > 0.0:
                    spot += gl._SPOT_EXPONENT.format(i=i)
                if light.has_flaps:
                    spot += gl._SPOT_FLAPS.format(i=i)
            if i in faces_of:
                spot += f"        w *= visibility_{i}(p);  // the shadow map\n"
            blocks.append(gl._POSITIONED.format(i=i, kind=light.kind, spot=spot))
        faces = len(self.face_clip)
        shadow = "".join(f"uniform sampler2DShadow u_shadow_map_{k};\n" for k in range(faces))
        shadow += f"uniform mat4 u_shadow_clip_from_world[{max(faces, 1)}];\n"
        shadow += "".join(_FACE_LOOKUP.format(k=k) for k in range(faces))
        for i, (kind, ks) in faces_of.items():
            template = _CUBE_LIGHT if kind == MAP_CUBE else _FRUSTUM_LIGHT
            shadow += template.format(i=i, **{f"k{j}": k for j, k in enumerate(ks)})
        defines = (
            "#define WEIGHTED 1\n"
            f"#define PERSPECTIVE {int(self.view.perspective)}\n"
            f"#define SPECULAR_PHONG {int(self.scene.specular == 'phong')}\n"
            "#define FLAT 0\n"
            f"#define TWO_SIDED {int(two_sided)}\n"
        )
        common = (
            gl._HEADER + defines + (gl._LIGHT_UNIFORMS.format(count=len(direct)) if direct else "")
            + shadow + gl._MODEL.replace("{lights}", "".join(blocks))
        )  # fmt: skip
        qualifier = gl.INTERPOLATIONS["screen"]
        return (
            common + gl._VERTEX_PHONG.replace("{qualifier}", qualifier),
            common + gl._FRAGMENT_PHONG.replace("{qualifier}", qualifier),
        )

    # -- per frame ------------------------------------------------------------------------------

    def draw_maps(self) -> None:
        """Pass 1: every map face's depth from its light (closed casters' back faces culled)."""
        import moderngl

        ctx = self.ctx
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.front_face = "ccw"
        ctx.polygon_offset = POLYGON_OFFSET
        for target, clip in zip(self._map_targets, self.face_clip, strict=True):
            target.use()
            target.clear(depth=1.0)
            self._depth_program["u_clip_from_world"].write(np.ascontiguousarray(clip.T, dtype="f4").tobytes())
            for vao, closed, first, count in self._depth_draws:
                (ctx.enable if closed else ctx.disable)(moderngl.CULL_FACE)
                vao.render(moderngl.TRIANGLES, vertices=count, first=first)
        ctx.polygon_offset = (0.0, 0.0)

    def draw(self) -> np.ndarray:
        """Both passes, ``glFinish`` and readback: the timed frame (bottom row first)."""
        import moderngl

        self.draw_maps()
        for k, texture in enumerate(self._maps):
            texture.use(location=1 + k)
        self._materials.use(location=0)
        ctx = self.ctx
        self._target.use()
        self._target.clear(*self.scene.camera.background_linear, 0.0, depth=1.0)
        for vao, closed, first, count in self._draws:
            (ctx.enable if closed else ctx.disable)(moderngl.CULL_FACE)
            vao.render(moderngl.TRIANGLES, vertices=count, first=first)
        ctx.finish()
        self._target.read_into(self._readback, components=4, dtype="f4")
        return self._readback

    def time_maps(self, *, repeats: int, warmup: int) -> FrameTimes:
        """Pass 1 alone (with ``glFinish``): the map-building share of a frame."""

        def run() -> None:
            self.draw_maps()
            self.ctx.finish()

        return time_repeated(run, repeats=repeats, warmup=warmup)

    def info(self) -> dict:
        return {
            **super().info(),
            "peer": "llvmpipe_shadows",
            "shadow_map_resolution": self.resolution,
            "map_faces": len(self.face_clip),
            "polygon_offset": list(POLYGON_OFFSET),
        }


def measure(
    scene_path: str | Path, *, repeats: int = 20, warmup: int = 3, image_path: str | Path | None = None, **options
) -> dict:
    """Set up, time ``repeats`` two-pass frames and pass 1 alone; one JSON-ready record.

    ``options`` are :class:`ShadowMapRenderer`'s (``width``, ``height``, ``resolution``,
    ``threads``); ``shading`` must be None or ``"phong"``. The record holds :meth:`info`,
    ``frame`` (both passes) and ``maps`` (pass 1), :meth:`FrameTimes.as_dict` each, and
    ``machine``; with ``image_path`` (``.npy``) the linear image is saved there.
    """
    shading = options.pop("shading", None)
    if shading not in (None, "phong"):
        raise PeerUnavailable(f"shading {shading!r}: this peer draws Phong only")
    renderer = ShadowMapRenderer(load_scene(scene_path), **options)
    try:
        frames = renderer.time_frames(repeats=repeats, warmup=warmup)
        maps = renderer.time_maps(repeats=repeats, warmup=warmup)
        record = {**renderer.info(), "scene": str(scene_path), "frame": frames.as_dict(), "maps": maps.as_dict(),
                  "machine": machine_info()}  # fmt: skip
        if image_path is not None:
            np.save(image_path, renderer.render())
            record["image"] = str(image_path)
        return record
    finally:
        renderer.release()


def main(argv: list[str] | None = None) -> int:
    description = "Time one scene with two-pass shadow maps on Mesa's llvmpipe (OpenGL, headless EGL); print JSON."
    parser = peer_parser("llvmpipe_shadows", description, repeats=20, warmup=3)
    parser.add_argument("--resolution", type=int, default=1024, help="texels per side of each map face")
    parser.add_argument("--threads", type=int, help="LP_NUM_THREADS (default: usable cores)")
    parser.add_argument("--image", dest="image_path", help="save the linear RGB image here (.npy)")
    return run_command_line("llvmpipe_shadows", parser, measure, argv)


if __name__ == "__main__":
    sys.exit(main())
