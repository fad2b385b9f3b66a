"""Peer renderer: our scenes through OpenGL on Mesa's llvmpipe (headless EGL, CPU only).

The scene goes through the same loader and the same prepare stage as the scanline renderer
(:func:`scanline.prepare.prepare_scene`: world-space polygons, crease-averaged corner normals,
Newell face normals and barycentres), is triangulated (:func:`scanline.triangulate.triangulate`)
and drawn by shaders that implement the illumination model of CONVENTIONS.md:

- ``"flat"``: the model evaluated in the vertex shader at the face's barycentre with its
  Newell normal (every corner of a face carries both), passed on with the ``flat`` qualifier;
- ``"gouraud"``: the model evaluated in the vertex shader at every corner with its crease
  normal; the colours are interpolated;
- ``"phong"``: position and normal interpolated, normalised and lit in the fragment shader.

Camera, image and lighting follow CONVENTIONS.md: right-handed camera looking down -z with the
scanline renderer's ``x_scale``/``y_scale`` (:func:`scanline.camera.make_view`), pixel centres at
``+0.5`` (OpenGL's own), rows read back bottom-up and flipped so that row 0 is the top. Colours
are linear float32: an RGBA32F framebuffer, no sRGB, no clamping; 4x MSAA renders into a
multisampled RGBA32F renderbuffer resolved (box filter over the samples) into a float one.
Back faces of closed objects are culled by OpenGL (counter-clockwise front faces); faces of
open objects are drawn from both sides, and the one seen from behind (Newell normal away
from the eye, tested at the barycentre as in ``scanline/cull.py``) is lit with its normals
flipped towards the viewer.

Interpolation: the thesis interpolates in screen space, OpenGL perspective-correctly.
``interpolation`` chooses how the shading attributes (Gouraud colours, Phong normals) are
interpolated:

``"screen"`` (default)
    Screen-space linear, like the thesis and the scanline renderer, computed with OpenGL's
    robust perspective-correct path: the vertex shader sends ``(a w, w)`` and the fragment
    shader divides (for Phong normals the division is skipped: the normal is renormalised
    anyway), so it costs one extra varying for Gouraud and nothing for Phong.
``"noperspective"``
    The same maths by GLSL's ``noperspective`` qualifier. On Mesa 22.3's llvmpipe it
    produces NaN pixels along some triangle edges on scenes with a large floor that leaves
    the view (``scenes/thesis/cylinder-spots.toml``: 195 pixels at 900 x 900, Gouraud and
    Phong); kept to measure and report that, not as the default.
``"perspective"``
    OpenGL's default ``smooth``.

Either way the Phong shader lights the pixel's exact surface point (position interpolated
perspective-correctly), as the scanline renderer does when it reconstructs the point from the
pixel's depth. The choice is recorded in :meth:`LlvmpipeRenderer.info`.

Differences from the scanline renderer that remain (measured on the 760-face sphere at
400 x 400, one point light, ``interpolation="screen"``; max abs difference in linear RGB):

=======================================  ========================================================
what                                     size
=======================================  ========================================================
polygons with more than 3 corners:       the technique itself: the scanline renderer
the scanline renderer interpolates       interpolates along the polygon's edges then along the
over the whole polygon, OpenGL over      span, OpenGL barycentrically per triangle. On the
each triangle of its fan                 sphere's quads: Gouraud up to 5e-2 (15% of pixels over
                                         1e-3), Phong up to 2e-3. On the same sphere made of
                                         triangles: 6e-6 (Gouraud and Phong)
float32 arithmetic (ours: float64)       ~1e-6 relative in colour
fill rule on exact edge samples          OpenGL's rule; a sample on (or within float32 of) an
                                         edge may go to the other face: 7 pixels of 160000 on
                                         the flat sphere, up to 8e-2 each
depth: 24-bit window z over a range      visibility only; near/far are fitted to the scene's
fitted to the scene                      vertices (never closer than the camera's near plane),
                                         so no geometry in front of the near plane is lost
hard light boundaries (Warn cone and     float32 against float64 on either side of the limit:
flaps)                                   1 pixel of 446000 on cylinder-spots' floor (0.13)
non-planar faces                         culled per triangle by winding (ours: per face)
lights                                   every light is evaluated for every object (ours skips
                                         a spot that cannot reach an object; same image)
4x MSAA                                  coverage from 4 samples in Mesa's rotated-grid
                                         pattern, shaded once per pixel and triangle at the
                                         pixel centre; not CONVENTIONS' m x n subpixel grid
=======================================  ========================================================

With ``interpolation="perspective"`` the Phong image matches Mitsuba's ``same-mesh`` reference
(:mod:`crosscheck.to_mitsuba`, which interpolates perspective-correctly) to 7e-6.

llvmpipe runs its rasteriser threads from ``LP_NUM_THREADS``, read once when the first context
is made: :func:`use_threads` sets it (default: every usable core) and :meth:`info` records it.

References
----------
Gouraud, H. (1971). Continuous shading of curved surfaces. IEEE Trans. Computers C-20(6).
Phong, B. T. (1975). Illumination for computer generated pictures. CACM 18(6).
Blinn, J. F. (1977). Models of light reflection for computer synthesized pictures. SIGGRAPH.
Warn, D. R. (1983). Lighting controls for synthetic images. SIGGRAPH.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.peers import PeerUnavailable
from benchmarks.peers.timing import FrameTimes, lap, peer_parser, run_command_line, time_repeated
from crosscheck.environment import machine_info
from scanline.camera import View, make_view
from scanline.prepare import SHADING_CODES, PreparedScene, prepare_scene
from scanline.scene import Scene, load_scene
from scanline.triangulate import triangulate

#: interpolation -> the GLSL qualifier of the interpolated shading attributes
INTERPOLATIONS = {"screen": "smooth", "noperspective": "noperspective", "perspective": "smooth"}
MSAA_SAMPLES = (0, 2, 4, 8)  # what a context offers is its max_samples: llvmpipe 4 (PeerUnavailable above)
MAX_LIGHTS = 64  # lights are unrolled into the shaders; beyond this, compile time explodes
_FLAT, _GOURAUD, _PHONG = SHADING_CODES["flat"], SHADING_CODES["gouraud"], SHADING_CODES["phong"]
_BIG = 3.0e38  # stands in for an unbounded flap (uniforms are float32)


def use_threads(threads: int | None = None) -> int:
    """Set ``LP_NUM_THREADS`` for llvmpipe before the first context; return the value in force.

    Parameters
    ----------
    threads : int or None
        Rasteriser threads; None keeps an existing ``LP_NUM_THREADS`` or else uses every core
        this process may run on.
    """
    if threads is None:
        threads = int(os.environ.get("LP_NUM_THREADS") or len(os.sched_getaffinity(0)))
    os.environ["LP_NUM_THREADS"] = str(int(threads))
    return int(threads)


def create_context():
    """A headless OpenGL 3.3+ context on Mesa's llvmpipe through EGL (no display, no GPU).

    Mesa is asked for its software rasteriser (``LIBGL_ALWAYS_SOFTWARE``, ``GALLIUM_DRIVER``,
    unless already set), and the context is refused unless its renderer is llvmpipe: on a
    machine with a GPU the peer must still be the CPU rasteriser it claims to be.

    Raises
    ------
    PeerUnavailable
        When moderngl is not installed, EGL cannot give a context, or it is not llvmpipe.
    """
    try:
        import moderngl
    except ImportError as error:
        raise PeerUnavailable(f"moderngl is not installed ({error})") from None
    os.environ.setdefault("LIBGL_ALWAYS_SOFTWARE", "1")
    os.environ.setdefault("GALLIUM_DRIVER", "llvmpipe")
    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as error:  # moderngl raises plain Exception when EGL fails
        raise PeerUnavailable(f"cannot create a headless EGL context ({error})") from None
    renderer = ctx.info["GL_RENDERER"]
    if "llvmpipe" not in renderer:
        ctx.release()
        raise PeerUnavailable(f"EGL gave {renderer!r}, not Mesa's llvmpipe")
    return ctx


# --- shaders -----------------------------------------------------------------------------------

_HEADER = """#version 330 core
uniform sampler2D u_materials;  // RGBA32F, (objects, 3): rows ka, kd, ks; ks.a = n
uniform vec3 u_ambient;         // sum of the ambient lights' intensities, Ia
uniform vec3 u_eye_world;
uniform vec3 u_forward_world;   // unit view direction
"""

_LIGHT_UNIFORMS = """
uniform vec3 u_light_intensity[{count}];
uniform vec3 u_light_position[{count}];
uniform vec3 u_light_direction[{count}];   // travel direction (directional), axis (spot)
uniform vec3 u_light_attenuation[{count}]; // c0, c1, c2
uniform float u_light_exponent[{count}];   // Phong spot exponent c
uniform float u_light_cos_cutoff[{count}]; // cos of Warn's cone half-angle
uniform vec3 u_light_flaps_min[{count}];
uniform vec3 u_light_flaps_max[{count}];
"""

_MODEL = """
struct Material { vec3 ka; vec3 kd; vec3 ks; float n; };

Material material(int object) {
    vec4 ks_n = texelFetch(u_materials, ivec2(object, 2), 0);
    return Material(texelFetch(u_materials, ivec2(object, 0), 0).rgb,
                    texelFetch(u_materials, ivec2(object, 1), 0).rgb, ks_n.rgb, ks_n.a);
}

// unit direction from a point to the viewer
vec3 to_viewer(vec3 p_world) {
#if PERSPECTIVE
    return normalize(u_eye_world - p_world);
#else
    return -u_forward_world;
#endif
}

// +1 when the face's Newell normal faces the eye (tested at its barycentre), else -1; open
// objects only (TWO_SIDED): OpenGL has culled the back faces of closed ones
float seen_side(vec3 n_face_world, vec3 p_centroid_world) {
#if TWO_SIDED
#if PERSPECTIVE
    float facing = dot(n_face_world, p_centroid_world - u_eye_world);
#else
    float facing = dot(n_face_world, u_forward_world);
#endif
    return facing < 0.0 ? 1.0 : -1.0;
#else
    return 1.0;
#endif
}

// kd * N.L + ks * spec^n for one light, zero where N.L <= 0
vec3 reflected(vec3 n, vec3 l, vec3 v, Material m) {
    float n_dot_l = dot(n, l);
    if (n_dot_l <= 0.0) return vec3(0.0);
#if SPECULAR_PHONG
    float s = dot(2.0 * n_dot_l * n - l, v);  // R.V, R the mirror of L about N
#else
    vec3 h = l + v;                           // N.H, H half-way between L and V
    float length_h = length(h);
    float s = length_h > 0.0 ? dot(n, h) / length_h : 0.0;
#endif
    float highlight = m.n > 0.0 ? pow(max(s, 0.0), m.n) : 1.0;
    return m.kd * n_dot_l + m.ks * highlight;
}

// I = Ia*ka + sum_i Ii * att_i * spot_i * (kd N.L_i + ks spec_i^n)   (CONVENTIONS.md)
vec3 shade(vec3 p, vec3 n, vec3 v, Material m) {
    vec3 rgb = u_ambient * m.ka;
{lights}
    return rgb;
}
"""

_DIRECTIONAL = """    {{  // light {i}: directional
        rgb += u_light_intensity[{i}] * reflected(n, -u_light_direction[{i}], v, m);
    }}
"""

_POSITIONED = """    {{  // light {i}: {kind}
        vec3 to_light = u_light_position[{i}] - p;
        float d = length(to_light);
        vec3 l = to_light / max(d, 1e-30);
        // a light exactly at the point contributes nothing
        float w = d > 0.0 ? 1.0 / dot(u_light_attenuation[{i}], vec3(1.0, d, d * d)) : 0.0;
{spot}        rgb += u_light_intensity[{i}] * w * reflected(n, l, v, m);
    }}
"""

_SPOT_GAMMA = "        float cos_gamma = -dot(l, u_light_direction[{i}]);  // axis vs light->point\n"
_SPOT_CUTOFF = "        w = cos_gamma < u_light_cos_cutoff[{i}] ? 0.0 : w;  // Warn's cone\n"
_SPOT_EXPONENT = "        w *= pow(max(cos_gamma, 0.0), u_light_exponent[{i}]);  // Phong spot\n"
_SPOT_FLAPS = (
    "        w = all(greaterThanEqual(p, u_light_flaps_min[{i}]))"
    " && all(lessThanEqual(p, u_light_flaps_max[{i}])) ? w : 0.0;  // Warn's flaps\n"
)

# the vertex streams and the matrix every vertex shader reads
_VERTEX_INPUTS = """
uniform mat4 u_clip_from_world;
in vec3 in_p_world;
in vec3 in_n_corner_world;
in vec3 in_n_face_world;
in vec3 in_p_centroid_world;
in int in_object;
"""

_VERTEX_LIT = _VERTEX_INPUTS + """#if WEIGHTED
smooth out vec4 v_rgb_w;  // (rgb w, w): their perspective-correct ratio is screen-linear rgb
#else
{colour_qualifier} out vec3 v_rgb;
#endif

void main() {
    gl_Position = u_clip_from_world * vec4(in_p_world, 1.0);
    float side = seen_side(in_n_face_world, in_p_centroid_world);
#if FLAT
    // one evaluation per face: at its barycentre, with its Newell normal
    vec3 rgb = shade(in_p_centroid_world, side * in_n_face_world, to_viewer(in_p_centroid_world),
                     material(in_object));
#else
    // one evaluation per corner, with its crease-averaged normal
    vec3 rgb = shade(in_p_world, side * in_n_corner_world, to_viewer(in_p_world),
                     material(in_object));
#endif
#if WEIGHTED
    v_rgb_w = vec4(rgb * gl_Position.w, gl_Position.w);
#else
    v_rgb = rgb;
#endif
}
"""

_FRAGMENT_LIT = """
#if WEIGHTED
smooth in vec4 v_rgb_w;
#else
{colour_qualifier} in vec3 v_rgb;
#endif
out vec4 f_rgba;

void main() {
#if WEIGHTED
    f_rgba = vec4(v_rgb_w.rgb / v_rgb_w.w, 1.0);
#else
    f_rgba = vec4(v_rgb, 1.0);
#endif
}
"""

_VERTEX_PHONG = _VERTEX_INPUTS + """smooth out vec3 v_p_world;  // the exact surface point (perspective-correct)
{qualifier} out vec3 v_n_world;
flat out float v_side;
// the material travels as flat varyings: constant over a triangle, no per-pixel fetch
flat out vec3 v_ka;
flat out vec3 v_kd;
flat out vec3 v_ks;
flat out float v_n;

void main() {
    gl_Position = u_clip_from_world * vec4(in_p_world, 1.0);
    v_p_world = in_p_world;
#if WEIGHTED
    // n w interpolated perspective-correctly is the screen-linear normal divided by the
    // screen-linear w: the same direction, and the fragment shader normalises it
    v_n_world = in_n_corner_world * gl_Position.w;
#else
    v_n_world = in_n_corner_world;
#endif
    v_side = seen_side(in_n_face_world, in_p_centroid_world);
    Material m = material(in_object);
    v_ka = m.ka;
    v_kd = m.kd;
    v_ks = m.ks;
    v_n = m.n;
}
"""

_FRAGMENT_PHONG = """
smooth in vec3 v_p_world;
{qualifier} in vec3 v_n_world;
flat in float v_side;
flat in vec3 v_ka;
flat in vec3 v_kd;
flat in vec3 v_ks;
flat in float v_n;
out vec4 f_rgba;

void main() {
    // the interpolated normal, renormalised, lit per pixel
    vec3 n = v_side * normalize(v_n_world);
    Material m = Material(v_ka, v_kd, v_ks, v_n);
    f_rgba = vec4(shade(v_p_world, n, to_viewer(v_p_world), m), 1.0);
}
"""


def _light_code(scene: Scene) -> tuple[str, list]:
    """The unrolled light loop of ``shade`` for the scene's direct lights, and those lights.

    Only the terms a light uses are emitted (a spot without a cone has no cone test).
    """
    direct = [light for light in scene.lights if light.kind != "ambient"]
    if len(direct) > MAX_LIGHTS:
        raise ValueError(f"expected at most {MAX_LIGHTS} direct lights, got {len(direct)}")
    blocks = []
    for i, light in enumerate(direct):
        if light.kind == "directional":
            blocks.append(_DIRECTIONAL.format(i=i))
            continue
        spot = ""
        if light.kind == "spot":
            spot = _SPOT_GAMMA.format(i=i)
            if light.cutoff_deg is not None:
                spot += _SPOT_CUTOFF.format(i=i)
            if light.exponent > 0.0:
                spot += _SPOT_EXPONENT.format(i=i)
            if light.has_flaps:
                spot += _SPOT_FLAPS.format(i=i)
        blocks.append(_POSITIONED.format(i=i, kind=light.kind, spot=spot))
    return "".join(blocks), direct


def _shader_sources(
    scene: Scene, view: View, technique: int, interpolation: str, *, two_sided: bool
) -> tuple[str, str]:
    """Vertex and fragment shader source of one draw group.

    Parameters
    ----------
    technique : int
        0 flat, 1 gouraud, 2 phong (:data:`scanline.prepare.SHADING_CODES`).
    interpolation : str
        A key of :data:`INTERPOLATIONS`.
    two_sided : bool
        Open objects: faces seen from behind are lit with the flipped normal.
    """
    code, direct = _light_code(scene)
    qualifier = INTERPOLATIONS[interpolation]
    weighted = interpolation == "screen" and technique != _FLAT
    defines = (
        f"#define WEIGHTED {int(weighted)}\n"
        f"#define PERSPECTIVE {int(view.perspective)}\n"
        f"#define SPECULAR_PHONG {int(scene.specular == 'phong')}\n"
        f"#define FLAT {int(technique == _FLAT)}\n"
        f"#define TWO_SIDED {int(two_sided)}\n"
    )
    common = (
        _HEADER
        + defines
        + (_LIGHT_UNIFORMS.format(count=len(direct)) if direct else "")
        + _MODEL.replace("{lights}", code)
    )
    if technique == _PHONG:
        return (
            common + _VERTEX_PHONG.replace("{qualifier}", qualifier),
            common + _FRAGMENT_PHONG.replace("{qualifier}", qualifier),
        )
    colour = "flat" if technique == _FLAT else qualifier
    return (
        common + _VERTEX_LIT.replace("{colour_qualifier}", colour),
        _HEADER + defines + _FRAGMENT_LIT.replace("{colour_qualifier}", colour),
    )


# --- geometry ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Geometry:
    """Per-corner vertex streams and the triangles, grouped into draw calls.

    Attributes
    ----------
    streams : dict of name -> (C, k) array
        ``in_p_world``, ``in_n_corner_world``, ``in_n_face_world``, ``in_p_centroid_world``
        (float32, world space) and ``in_object`` (int32).
    triangles : (T, 3) int32
        Corner indices, sorted by draw group.
    groups : list of (technique, closed, first_triangle, triangle_count)
    """

    streams: dict
    triangles: np.ndarray
    groups: list


def _geometry(prepared: PreparedScene) -> _Geometry:
    corners, triangle_face = triangulate(prepared)
    corner_face = np.repeat(np.arange(prepared.face_count), np.diff(prepared.face_start))
    streams = {
        "in_p_world": prepared.p_world[prepared.corner_vertex],
        "in_n_corner_world": prepared.n_corner_world,
        "in_n_face_world": prepared.n_face_world[corner_face],
        "in_p_centroid_world": prepared.p_centroid_world[corner_face],
    }
    streams = {name: np.ascontiguousarray(a, dtype=np.float32) for name, a in streams.items()}
    streams["in_object"] = np.ascontiguousarray(prepared.face_object[corner_face], dtype=np.int32)
    # one draw call per (technique, closed): sort the triangles by that key
    triangle_object = prepared.face_object[triangle_face]
    technique = prepared.object_shading[triangle_object]
    closed = prepared.object_closed[triangle_object]
    key = 2 * technique.astype(np.int64) + closed
    order = np.argsort(key, kind="stable")
    key = key[order]
    groups = []
    for k in np.unique(key):
        first, last = np.searchsorted(key, k), np.searchsorted(key, k, side="right")
        groups.append((int(k) // 2, bool(k % 2), int(first), int(last - first)))
    return _Geometry(streams, np.ascontiguousarray(corners[order], dtype=np.int32), groups)


def _clip_from_world(view: View, p_world: np.ndarray) -> tuple[np.ndarray, float, float]:
    """OpenGL's clip matrix for the view, with near and far fitted to the geometry.

    ``x_clip = x_scale * x_camera``, ``y_clip = y_scale * y_camera`` as in ``scanline.camera``;
    ``w = depth_camera`` (perspective) or 1 (parallel). Near is the camera's, moved forward to
    just before the nearest vertex when every vertex lies beyond it (no point of a triangle is
    nearer than its nearest vertex, so nothing is lost), far just behind the farthest vertex:
    the 24-bit depth buffer spends its precision on the scene.
    """
    p_camera = p_world @ view.camera_from_world[:3, :3].T + view.camera_from_world[:3, 3]
    depth = -p_camera[:, 2]
    near = view.near
    far = 2.0 * near
    if len(depth):
        near = max(view.near, 0.999 * float(depth.min()))
        far = max(1.001 * float(depth.max()), 2.0 * near)
    clip_from_camera = np.zeros((4, 4))
    clip_from_camera[0, 0] = view.x_scale
    clip_from_camera[1, 1] = view.y_scale
    if view.perspective:
        clip_from_camera[2, 2] = -(far + near) / (far - near)
        clip_from_camera[2, 3] = -2.0 * far * near / (far - near)
        clip_from_camera[3, 2] = -1.0
    else:
        clip_from_camera[2, 2] = -2.0 / (far - near)
        clip_from_camera[2, 3] = -(far + near) / (far - near)
        clip_from_camera[3, 3] = 1.0
    return clip_from_camera @ view.camera_from_world, near, far


# --- the renderer ------------------------------------------------------------------------------


class LlvmpipeRenderer:
    """A scene drawn by OpenGL on llvmpipe, with setup and per-frame work kept apart.

    Construction does all one-time work (context, geometry upload, shader compilation, the
    framebuffers) and times it (:attr:`setup_seconds`); :meth:`render` draws one frame,
    waits for it (``glFinish``), reads it back and returns it.

    Parameters
    ----------
    scene : Scene
        From :func:`scanline.scene.load_scene`.
    width, height : int or None
        Image size in pixels; None takes the scene camera's.
    shading : {"flat", "gouraud", "phong"} or None
        Override every object's technique (None keeps the scene's).
    msaa : {0, 2, 4, 8}
        Samples per pixel of multisample antialiasing (0: one sample at the pixel centre);
        more than the context's ``max_samples`` (llvmpipe: 4) is :class:`PeerUnavailable`.
    interpolation : {"screen", "noperspective", "perspective"}
        Screen-space interpolation of the shading attributes, like the thesis and the
        scanline renderer (by w-weighting, or by the ``noperspective`` qualifier), or
        OpenGL's perspective-correct ``smooth`` (see the module docstring).
    threads : int or None
        ``LP_NUM_THREADS`` for llvmpipe (see :func:`use_threads`); must be the same for every
        renderer of a process, since llvmpipe reads it once.

    Raises
    ------
    PeerUnavailable
        When no headless OpenGL context can be made here.
    """

    def __init__(
        self,
        scene: Scene,
        width: int | None = None,
        height: int | None = None,
        *,
        shading: str | None = None,
        msaa: int = 0,
        interpolation: str = "screen",
        threads: int | None = None,
    ) -> None:
        if msaa not in MSAA_SAMPLES:
            raise ValueError(f"expected msaa in {MSAA_SAMPLES}, got {msaa}")
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f"expected interpolation in {tuple(INTERPOLATIONS)}, got {interpolation!r}")
        if shading is not None and shading not in SHADING_CODES:
            raise ValueError(f"expected shading in {tuple(SHADING_CODES)} or None, got {shading!r}")
        self.scene = scene
        self.shading = shading
        self.msaa = msaa
        self.interpolation = interpolation
        self.threads = use_threads(threads)
        setup: dict[str, float] = {}
        clock = time.perf_counter()

        # Create the context
        self.ctx = create_context()
        if msaa > self.ctx.max_samples:
            offered = self.ctx.max_samples
            self.ctx.release()
            raise PeerUnavailable(f"{msaa}x MSAA: this OpenGL context offers at most {offered} samples per pixel")
        setup["context_s"], clock = lap(clock)

        # Prepare the geometry on the CPU (the stage the scanline renderer shares)
        self.view = make_view(scene.camera, width_px=width, height_px=height)
        prepared = prepare_scene(scene, shading=shading)
        geometry = _geometry(prepared)
        self.clip_from_world, self.near, self.far = _clip_from_world(
            self.view, geometry.streams["in_p_world"].astype(np.float64)
        )
        self.triangle_count = len(geometry.triangles)
        setup["prepare_s"], clock = lap(clock)

        # Compile one program per draw group: technique, and closed (culled) or two-sided
        self.programs = {}
        for technique, closed, _, _ in geometry.groups:
            vertex, fragment = _shader_sources(scene, self.view, technique, interpolation, two_sided=not closed)
            self.programs[technique, closed] = self.ctx.program(vertex_shader=vertex, fragment_shader=fragment)
        setup["compile_s"], clock = lap(clock)

        # Upload the vertex streams some program reads, the triangles, materials, uniforms
        used = [n for n in geometry.streams if any(n in p for p in self.programs.values())]
        self._buffers = {name: self.ctx.buffer(geometry.streams[name].tobytes()) for name in used}
        self._index = self.ctx.buffer(geometry.triangles.tobytes())
        self._materials = self._material_texture()
        self._draws = []
        for technique, closed, first, count in geometry.groups:
            program = self.programs[technique, closed]
            content = [
                (self._buffers[name], "1i" if name == "in_object" else "3f", name) for name in used if name in program
            ]
            vao = self.ctx.vertex_array(program, content, self._index, index_element_size=4)
            self._draws.append((vao, closed, 3 * first, 3 * count))
        for program in self.programs.values():
            self._set_uniforms(program)
        self.vertex_bytes = sum(b.size for b in self._buffers.values()) + self._index.size
        setup["upload_s"], clock = lap(clock)

        # Framebuffers: RGBA32F (multisampled, then resolved, when msaa)
        size = (self.view.width_px, self.view.height_px)
        self._target = self.ctx.framebuffer(
            color_attachments=[self.ctx.renderbuffer(size, 4, samples=msaa, dtype="f4")],
            depth_attachment=self.ctx.depth_renderbuffer(size, samples=msaa),
        )
        self._resolved = (
            self.ctx.framebuffer(color_attachments=[self.ctx.renderbuffer(size, 4, dtype="f4")])
            if msaa
            else self._target
        )
        self._readback = np.empty((size[1], size[0], 4), dtype=np.float32)
        setup["framebuffer_s"], clock = lap(clock)

        # llvmpipe compiles its shader variants at the first draw: count it as setup
        self.draw()
        setup["first_frame_s"], clock = lap(clock)
        self.setup_seconds = setup

    # -- per frame ------------------------------------------------------------------------------

    def draw(self) -> np.ndarray:
        """Draw one frame, wait for it and read it back; the per-frame work that is timed.

        Returns
        -------
        (H, W, 4) float32, linear RGBA, **bottom row first** (OpenGL's order); the array is
        reused by the next call. :meth:`render` gives the image the right way up.
        """
        import moderngl

        ctx = self.ctx
        self._target.use()
        background = self.scene.camera.background_linear
        self._target.clear(*background, 0.0, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.front_face = "ccw"
        for vao, closed, first, count in self._draws:
            # back faces of closed objects are culled; open objects are two-sided
            if closed:
                ctx.enable(moderngl.CULL_FACE)
            else:
                ctx.disable(moderngl.CULL_FACE)
            vao.render(moderngl.TRIANGLES, vertices=count, first=first)
        if self.msaa:
            ctx.copy_framebuffer(self._resolved, self._target)  # resolve: mean of the samples
        ctx.finish()
        self._resolved.read_into(self._readback, components=4, dtype="f4")
        return self._readback

    def render(self) -> np.ndarray:
        """Render one frame.

        Returns
        -------
        rgb_linear : (H, W, 3) float32
            Linear RGB, row 0 at the top of the image (a new array).
        """
        return np.ascontiguousarray(self.draw()[::-1, :, :3])

    def time_frames(self, *, repeats: int = 50, warmup: int = 5) -> FrameTimes:
        """Per-frame time: clear, draw, resolve, ``glFinish`` and readback into numpy."""
        return time_repeated(self.draw, repeats=repeats, warmup=warmup)

    def info(self) -> dict:
        """What ran: OpenGL renderer and versions, threads, options and the setup times."""
        import moderngl

        return {
            "peer": "llvmpipe",
            "gl_renderer": self.ctx.info["GL_RENDERER"],
            "gl_version": self.ctx.info["GL_VERSION"],
            "moderngl": moderngl.__version__,
            "lp_num_threads": self.threads,
            "width": self.view.width_px,
            "height": self.view.height_px,
            "shading": self.shading or "scene",
            "msaa": self.msaa,
            "interpolation": self.interpolation,
            "qualifier": INTERPOLATIONS[self.interpolation],
            "screen_space_by_w_weighting": self.interpolation == "screen",
            "triangles": self.triangle_count,
            "vertex_bytes": self.vertex_bytes,
            "depth_range": [self.near, self.far],
            "setup": dict(self.setup_seconds),
        }

    def release(self) -> None:
        """Free the OpenGL objects and the context."""
        self.ctx.release()

    # -- setup helpers --------------------------------------------------------------------------

    def _material_texture(self):
        objects = self.scene.objects
        if len(objects) > 16384:
            raise ValueError(f"expected at most 16384 objects, got {len(objects)}")
        table = np.zeros((3, max(len(objects), 1), 4), dtype=np.float32)
        for o, obj in enumerate(objects):
            m = obj.material
            table[0, o, :3], table[1, o, :3], table[2, o, :3] = m.ka, m.kd, m.ks
            table[2, o, 3] = m.n
        texture = self.ctx.texture((table.shape[1], 3), 4, table.tobytes(), dtype="f4")
        import moderngl

        texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return texture

    def _set_uniforms(self, program) -> None:
        view = self.view

        def put(name, value, dtype="f4"):
            if name in program:
                program[name].write(np.ascontiguousarray(value, dtype=dtype).tobytes())

        # OpenGL matrices are column-major
        put("u_clip_from_world", self.clip_from_world.T)
        put("u_eye_world", view.eye_world)
        put("u_forward_world", view.forward_world)
        put("u_ambient", self.scene.ambient)
        if "u_materials" in program:
            program["u_materials"].value = 0
            self._materials.use(location=0)
        direct = [lt for lt in self.scene.lights if lt.kind != "ambient"]
        if not direct:
            return
        put("u_light_intensity", [lt.intensity for lt in direct])
        put("u_light_position", [lt.position for lt in direct])
        put("u_light_direction", [lt.direction for lt in direct])
        put("u_light_attenuation", [lt.attenuation for lt in direct])
        put("u_light_exponent", [lt.exponent for lt in direct])
        put("u_light_cos_cutoff", [lt.cos_cutoff for lt in direct])  # NO_CUTOFF (-2) without a cone
        put("u_light_flaps_min", [np.clip(lt.flaps[:, 0], -_BIG, _BIG) for lt in direct])
        put("u_light_flaps_max", [np.clip(lt.flaps[:, 1], -_BIG, _BIG) for lt in direct])


# --- command line: one measurement in its own process ------------------------------------------


def measure(
    scene_path: str | Path,
    *,
    repeats: int = 50,
    warmup: int = 5,
    image_path: str | Path | None = None,
    **options,
) -> dict:
    """Set up, time ``repeats`` frames after ``warmup`` and return one JSON-ready record.

    ``options`` are the keyword arguments of :class:`LlvmpipeRenderer` (``width``,
    ``height``, ``shading``, ``msaa``, ``interpolation``, ``threads``). The record holds
    :meth:`LlvmpipeRenderer.info` (setup times included), ``frame`` (the
    :meth:`FrameTimes.as_dict` of the per-frame time), ``copy_s`` (one flip-and-copy into an
    ``(H, W, 3)`` array, not included in ``frame``) and ``machine``. With ``image_path``
    (``.npy``), the rendered linear image is saved there for image comparisons.
    """
    renderer = LlvmpipeRenderer(load_scene(scene_path), **options)
    try:
        frames = renderer.time_frames(repeats=repeats, warmup=warmup)
        start = time.perf_counter()
        rgb_linear = renderer.render()
        total = time.perf_counter() - start
        start = time.perf_counter()
        np.ascontiguousarray(renderer._readback[::-1, :, :3])
        copy = time.perf_counter() - start
        record = {
            **renderer.info(),
            "scene": str(scene_path),
            "frame": frames.as_dict(),
            "render_s": total,
            "copy_s": copy,
            "machine": machine_info(),
        }
        if image_path is not None:
            np.save(image_path, rgb_linear)
            record["image"] = str(image_path)
        return record
    finally:
        renderer.release()


def main(argv: list[str] | None = None) -> int:
    description = "Time one scene on Mesa's llvmpipe (OpenGL, headless EGL); print JSON."
    parser = peer_parser("llvmpipe", description, repeats=50, warmup=5)
    parser.add_argument("--msaa", type=int, default=0, choices=MSAA_SAMPLES)
    parser.add_argument("--interpolation", choices=tuple(INTERPOLATIONS), default="screen")
    parser.add_argument("--threads", type=int, help="LP_NUM_THREADS (default: usable cores)")
    parser.add_argument("--image", dest="image_path", help="save the linear RGB image here (.npy)")
    return run_command_line("llvmpipe", parser, measure, argv)


if __name__ == "__main__":
    sys.exit(main())
