"""Mitsuba 3 scenes for the XML reader's tests, written the way Mitsuba users write them.

- :func:`dict_to_xml`: a Mitsuba scene dictionary (``mi.cornell_box()``, or one built in a test)
  as Mitsuba XML text: nested plugins as elements of their kind, ``{"type": "ref"}`` as
  ``<ref>``, transforms as ``<matrix>``, the top-level keys as ids (as ``mi.load_dict`` treats
  them).
- :func:`write_obj`: a triangle mesh as Wavefront OBJ text (Mitsuba writes PLY only; its OBJ
  reader reads this back).
- :data:`AGREEMENT_SCENES`: XML scenes that use only elements the thesis model maps
  (point, spot and directional lights; diffuse, plastic and rough plastic), written into a
  folder by :func:`write_agreement_scene` together with the meshes they use (PLY written by
  Mitsuba itself, OBJ, serialized).

Every agreement scene casts its single ray per pixel through the pixel centre
(``stratified``, one sample, no jitter, ``box`` filter), so that Mitsuba's ``direct``
integrator with a single light is deterministic, and keeps its shadows out of sight (light at
the eye, or nothing behind the objects), since the scanline renderer draws no shadows.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from scanline.mitsuba_xml.mapping import PLUGINS
from scanline.mitsuba_xml.serialized import write_serialized

_TAG_OF_TYPE = {t: tag for tag, types in PLUGINS.items() for t in types if tag != "texture"}
_TAG_OF_TYPE.update({"bitmap": "texture", "checkerboard": "texture"})
_POINT_KEYS = ("position", "center", "p0", "p1", "direction", "origin", "target", "up")


def _fmt(x: float) -> str:
    return repr(float(x))


def _element(key: str | None, value, indent: str, *, top: bool) -> list[str]:
    name = "" if key is None or top else f" name={quoteattr(key)}"
    if isinstance(value, dict):
        kind = value["type"]
        if kind == "ref":
            return [f"{indent}<ref id={quoteattr(value['id'])}{name}/>"]
        if kind == "rgb":
            return [f'{indent}<rgb{name} value="{", ".join(_fmt(v) for v in np.broadcast_to(value["value"], 3))}"/>']
        tag = _TAG_OF_TYPE[kind]
        ident = f" id={quoteattr(key)}" if top and key else ""
        lines = [f"{indent}<{tag} type={quoteattr(kind)}{ident}{name if not top else ''}>"]
        for k, v in value.items():
            if k != "type":
                lines += _element(k, v, indent + "    ", top=False)
        return lines + [f"{indent}</{tag}>"]
    if isinstance(value, bool):
        return [f'{indent}<boolean{name} value="{"true" if value else "false"}"/>']
    if isinstance(value, int):
        return [f'{indent}<integer{name} value="{value}"/>']
    if isinstance(value, float):
        return [f'{indent}<float{name} value="{_fmt(value)}"/>']
    if isinstance(value, str):
        return [f"{indent}<string{name} value={quoteattr(value)}/>"]
    if hasattr(value, "matrix"):  # mi.ScalarTransform4f
        m = np.array(value.matrix, dtype=np.float64).reshape(4, 4)
        return [
            f"{indent}<transform{name}>",
            f'{indent}    <matrix value="{" ".join(_fmt(v) for v in m.ravel())}"/>',
            f"{indent}</transform>",
        ]
    v = np.asarray(value, dtype=np.float64).ravel()
    if len(v) == 3 and key in _POINT_KEYS:
        return [f'{indent}<point{name} x="{_fmt(v[0])}" y="{_fmt(v[1])}" z="{_fmt(v[2])}"/>']
    raise TypeError(f"cannot write {key}={value!r} as Mitsuba XML")


def dict_to_xml(scene: dict) -> str:
    """A Mitsuba scene dictionary as XML text (version 3.0.0)."""
    lines = ['<?xml version="1.0" encoding="utf-8"?>', '<scene version="3.0.0">']
    # declarations (BSDFs and textures) first: Mitsuba's own writer puts them before their users
    order = sorted(
        (k for k in scene if k != "type"), key=lambda k: _TAG_OF_TYPE.get(scene[k].get("type"), "") != "bsdf"
    )
    for key in order:
        lines += _element(key, scene[key], "    ", top=True)
    return "\n".join(lines + ["</scene>", ""])


def write_obj(path: Path, points: np.ndarray, triangles: np.ndarray) -> Path:
    """A triangle mesh as OBJ (``v`` lines, then ``f`` lines counting from 1)."""
    text = "".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in np.asarray(points, np.float64))
    text += "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in np.asarray(triangles, np.int64))
    path.write_text(text)
    return path


def uv_sphere(slices: int = 48, stacks: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A unit-radius triangle sphere (z poles), counter-clockwise from outside: points, triangles."""
    theta = np.linspace(0.0, np.pi, stacks + 1)
    phi = np.linspace(0.0, 2.0 * np.pi, slices, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    points = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    tris = []
    for i in range(stacks):
        for j in range(slices):
            a, b = i * slices + j, i * slices + (j + 1) % slices
            c, d = a + slices, b + slices
            if i > 0:
                tris.append((a, c, b))
            if i < stacks - 1:
                tris.append((b, c, d))
    return points, np.array(tris, dtype=np.int64)


def write_ply_by_mitsuba(path: Path, points: np.ndarray, triangles: np.ndarray) -> Path:
    """A PLY file written by Mitsuba's own ``Mesh.write_ply``."""
    import mitsuba as mi

    if mi.variant() is None:
        mi.set_variant("scalar_rgb")
    mesh = mi.Mesh("mesh", len(points), len(triangles), has_vertex_normals=False)
    params = mi.traverse(mesh)
    # the buffer types of the variant in use (scalar variants have their own)
    params["vertex_positions"] = type(params["vertex_positions"])(np.asarray(points, np.float32).ravel())
    params["faces"] = type(params["faces"])(np.asarray(triangles, np.uint32).ravel())
    params.update()
    mesh.write_ply(str(path))
    return path


# --- the agreement scenes ----------------------------------------------------------------------

_CENTRE_RAY = """
        <sampler type="stratified"><integer name="sample_count" value="1"/><boolean name="jitter" value="false"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/><integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>"""

AGREEMENT_SCENES = {
    # three diffuse solids, one point light near the eye: an analytic sphere, a PLY sphere
    # written by Mitsuba, a rotated cube; the fov along x (Mitsuba's default axis)
    "diffuse-point": """<scene version="3.0.0">
    <default name="width" value="96"/>
    <default name="height" value="64"/>
    <integrator type="direct"/>
    <sensor type="perspective">
        <float name="fov" value="50"/>
        <transform name="to_world"><lookat origin="0, 0.6, 5" target="0, 0, 0" up="0, 1, 0"/></transform>
        CENTRE_RAY
    </sensor>
    <bsdf type="diffuse" id="red"><rgb name="reflectance" value="0.8, 0.25, 0.2"/></bsdf>
    <shape type="sphere"><point name="center" x="-1.4" y="0" z="0"/><float name="radius" value="0.7"/><ref id="red"/></shape>
    <shape type="ply">
        <string name="filename" value="sphere.ply"/>
        <transform name="to_world"><scale value="0.6"/><translate x="0.1" y="0.1"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.7, 0.3"/></bsdf>
    </shape>
    <shape type="cube">
        <transform name="to_world">
            <scale value="0.45"/><rotate y="1" angle="35"/><rotate x="1" angle="25"/><translate x="1.5" y="-0.1"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.75"/></bsdf>
    </shape>
    <emitter type="point"><point name="position" x="0.8" y="1.5" z="5"/><rgb name="intensity" value="40"/></emitter>
</scene>""",
    # plastic-like BSDFs (included from a second file) under one point light: rough plastic
    # with Beckmann and GGX lobes, smooth plastic; an OBJ mesh; the fov along y
    "plastic-point": """<scene version="3.0.0">
    <default name="width" value="96"/>
    <default name="height" value="64"/>
    <integrator type="direct"/>
    <sensor type="perspective">
        <float name="fov" value="30"/><string name="fov_axis" value="y"/>
        <transform name="to_world"><lookat origin="0, 1, 6" target="0, 0, 0" up="0, 1, 0"/></transform>
        CENTRE_RAY
    </sensor>
    <include filename="plastics.xml"/>
    <shape type="sphere"><point name="center" x="-1.5" y="0" z="0"/><float name="radius" value="0.7"/><ref id="beckmann"/></shape>
    <shape type="sphere"><point name="center" x="0" y="0" z="0"/><float name="radius" value="0.7"/><ref id="ggx"/></shape>
    <shape type="obj">
        <string name="filename" value="sphere.obj"/>
        <transform name="to_world"><scale value="0.7"/><translate x="1.5"/></transform>
        <ref id="smooth"/>
    </shape>
    <emitter type="point"><point name="position" x="-0.5" y="1.8" z="6"/><rgb name="intensity" value="50"/></emitter>
</scene>""",
    # a spot from the eye onto a wall and two objects: its cone (cutoff 18, beam 14 degrees)
    # against the Warn cone half-way; the eye hides every shadow. With beam=18 (a parameter)
    # Mitsuba's spot has a hard edge too
    "spot-wall": """<scene version="3.0.0">
    <default name="width" value="96"/>
    <default name="height" value="72"/>
    <default name="beam" value="14"/>
    <integrator type="direct"/>
    <sensor type="perspective">
        <float name="fov" value="40"/><string name="fov_axis" value="smaller"/>
        <transform name="to_world"><lookat origin="0, 0.5, 6" target="0, 0, 0" up="0, 1, 0"/></transform>
        CENTRE_RAY
    </sensor>
    <shape type="rectangle">
        <transform name="to_world"><scale value="4"/><translate z="-2"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7"/></bsdf>
    </shape>
    <shape type="sphere"><point name="center" x="-0.8" y="0" z="0"/><float name="radius" value="0.6"/>
        <bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0.1, 0.2, 0.6"/><float name="alpha" value="0.2"/></bsdf>
    </shape>
    <shape type="disk">
        <transform name="to_world"><scale value="0.5"/><rotate y="1" angle="-25"/><translate x="1" y="0.2" z="0.5"/></transform>
        <bsdf type="twosided"><bsdf type="diffuse"><rgb name="reflectance" value="0.8, 0.6, 0.2"/></bsdf></bsdf>
    </shape>
    <emitter type="spot">
        <transform name="to_world"><lookat origin="0, 0.5, 6" target="0, 0, -2"/></transform>
        <rgb name="intensity" value="60"/>
        <float name="cutoff_angle" value="18"/><float name="beam_width" value="$beam"/>
    </emitter>
</scene>""",
    # an orthographic view of a serialized mesh and a cylinder under a directional light
    "directional-ortho": """<scene version="3.0.0">
    <default name="width" value="96"/>
    <default name="height" value="64"/>
    <integrator type="direct"/>
    <sensor type="orthographic">
        <transform name="to_world">
            <scale x="2.4" y="2.4"/>
            <lookat origin="0.5, 1, 6" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        CENTRE_RAY
    </sensor>
    <shape type="serialized">
        <string name="filename" value="sphere.serialized"/>
        <transform name="to_world"><scale value="0.8"/><translate x="-1"/></transform>
        <bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0.6, 0.5, 0.2"/><float name="alpha" value="0.25"/></bsdf>
    </shape>
    <shape type="cylinder">
        <point name="p0" x="1.1" y="-0.8" z="0"/><point name="p1" x="1.1" y="0.8" z="0"/><float name="radius" value="0.5"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.3, 0.5, 0.8"/></bsdf>
    </shape>
    <emitter type="directional"><vector name="direction" x="-0.3" y="-0.5" z="-1"/><rgb name="irradiance" value="3"/></emitter>
</scene>""",
    # a lone diffuse sphere under a uniform sky (a constant emitter): Mitsuba's reflected
    # radiance is rho L exactly (a convex object sees the whole sky), the ambient term's
    # ka Ia; the sky is the background. Mitsuba samples the sky, with its samples spread over
    # each pixel (``independent``): a noisy, antialiased reference, compared inside the silhouettes
    "constant-sphere": """<scene version="3.0.0">
    <default name="width" value="64"/>
    <default name="height" value="48"/>
    <integrator type="direct"/>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"/>
        <film type="hdrfilm">
            <integer name="width" value="$width"/><integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <shape type="sphere"><float name="radius" value="1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.4, 0.2"/></bsdf>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="0.8, 0.9, 1.0"/></emitter>
</scene>""",
}

_PLASTICS = """<scene version="3.0.0">
    <bsdf type="roughplastic" id="beckmann">
        <rgb name="diffuse_reflectance" value="0.7, 0.2, 0.2"/><float name="alpha" value="0.15"/>
    </bsdf>
    <bsdf type="roughplastic" id="ggx">
        <string name="distribution" value="ggx"/><rgb name="diffuse_reflectance" value="0.2, 0.6, 0.2"/>
        <float name="alpha" value="0.3"/>
    </bsdf>
    <bsdf type="plastic" id="smooth"><rgb name="diffuse_reflectance" value="0.2, 0.3, 0.7"/></bsdf>
</scene>
"""


def write_agreement_scene(folder: Path, name: str) -> Path:
    """Write agreement scene ``name`` and the files it uses into ``folder``; return the XML's path."""
    folder.mkdir(parents=True, exist_ok=True)
    points, triangles = uv_sphere()
    write_ply_by_mitsuba(folder / "sphere.ply", points, triangles)
    write_obj(folder / "sphere.obj", points, triangles)
    write_serialized(folder / "sphere.serialized", [(points, triangles)])
    (folder / "plastics.xml").write_text(_PLASTICS)
    path = folder / f"{name}.xml"
    path.write_text(AGREEMENT_SCENES[name].replace("CENTRE_RAY", _CENTRE_RAY.strip()))
    return path
