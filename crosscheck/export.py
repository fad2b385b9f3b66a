"""Our scenes as Mitsuba 3 XML files: ``DIR/scene.xml`` and one PLY file per mesh in ``DIR/meshes/``.

The XML is written from the scene dict of :func:`crosscheck.to_mitsuba.scene_dict`, the same
dict the crosscheck renders its references from (one converter, not two): each key becomes an
XML element, and each in-memory mesh (:func:`crosscheck.to_mitsuba.build_mesh`) a ``ply``
shape whose file holds the very triangles and per-corner normals, written by Mitsuba's own
``Mesh.write_ply``. Two plugin sets:

``plugins`` (:data:`PLUGINS`, the default)
    The project's plugins (:mod:`crosscheck.plugins`: ``thesis_direct``, ``thesis_bsdf``,
    ``thesis_light``), so the file renders exactly what the crosscheck's reference is. They are
    Python plugins: Mitsuba's ``mitsuba`` executable loads only compiled plugins and cannot
    render this file; ``crosscheck render-xml DIR/scene.xml -o image.exr`` can (it registers
    them, then ``mi.load_file``), as can any Python that calls
    ``crosscheck.plugins.register()`` before ``mitsuba.load_file``.
``builtin`` (:data:`BUILTIN`)
    Mitsuba's built-in plugins only, so that ``mitsuba DIR/scene.xml`` renders it as is: the
    closest built-in equivalent of each element (:func:`builtin_dict`), every deviation from
    the thesis model written into the XML as a comment beside the element, and all of them in
    the header comment.

The sampler's ``sample_count`` is the XML parameter ``spp`` (default 1: one centred ray per
pixel, as the reference casts), so ``mitsuba -Dspp=64 DIR/scene.xml`` takes more samples where
the built-in plugins are noisy (the ``direct`` integrator picks one light per emitter sample,
the ``mask`` BSDF passes or stops a ray at random).

Where the built-in equivalents depart from the thesis model
-----------------------------------------------------------
====================================  ==============================================================
thesis model                          built-in equivalent (``--builtin``)
====================================  ==============================================================
``kd * max(N.L, 0)``                  ``diffuse`` with reflectance ``kd`` and the lights' power times pi
                                      (Mitsuba's Lambertian divides by pi): exact.
``ks * spec^n``                       ``blendbsdf`` (weight 0.5) of ``diffuse`` (``2 kd``) and a Beckmann
                                      ``roughconductor`` (``2 ks``, no Fresnel) of roughness
                                      ``alpha = sqrt(2 / (n + 2))`` (Walter et al. 2007): the highlight's
                                      width matches, its shape and the shadowing-masking term do not.
attenuation ``1/(c0+c1 d+c2 d^2)``    ``point`` / ``spot``: inverse square, intensity scaled so the
                                      two agree at the distance from the light to the camera's centre of
                                      interest; exact when ``c = [0, 0, 1]``.
Phong spot ``cos^c``, Warn cone       ``spot``: full inside ``beam_width`` (where ``cos^c = 1/2``),
                                      smooth to zero at ``cutoff_angle`` (the cone, else where
                                      ``cos^c = 1/100``).
Warn's flaps                          none: dropped.
transparency ``kt``                   ``mask`` with opacity ``1 - mean(kt)`` (Kay-Greenberg: its ``kt_max``),
                                      grey, stochastic.
background colour                     none: a ``constant`` emitter would light the surfaces too; black.
closed opaque back faces              not culled: a ray that meets a back face first sees it black.
no shadows                            ``direct`` casts shadow rays: a surface behind another from a light
                                      loses that light.
ambient ``ka * Ia``                   ``area`` emitter on each shape (never sampled): as the reference, but
                                      on the front side only of an open (two-sided) object.
====================================  ==============================================================

Output is atomic: every file is built in memory first, the meshes are written (each
atomically, :func:`scanline.files.write_atomic`) and ``scene.xml`` last, so a ``scene.xml``
never names a missing or half-written mesh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from scanline.errors import InputError
from scanline.files import write_atomic
from scanline.scene import NO_CUTOFF, Scene, load_scene

from . import to_mitsuba as tm

PLUGINS = "plugins"
BUILTIN = "builtin"
PLUGIN_SETS = (PLUGINS, BUILTIN)
TECHNIQUES = ("flat", "gouraud", "phong")
MESH_FOLDER = "meshes"
#: XML element of each of the project's plugins (Mitsuba's plugin manager knows only its own).
PROJECT_PLUGIN_TAGS = {
    "thesis_direct": "integrator",
    "thesis_physical": "integrator",
    "thesis_bsdf": "bsdf",
    "thesis_light": "emitter",
}
#: Where the sampler's sample count sits in a scene dict: written as the XML parameter ``$spp``.
SPP_PATH = ("sensor", "sampler", "sample_count")
#: Beam width and edge of a Phong spot with no Warn cone (``spot`` in ``--builtin``).
SPOT_BEAM_FRACTION = 0.5
SPOT_EDGE_FRACTION = 0.01


@dataclass(frozen=True)
class MeshRecord:
    """A mesh shape before Mitsuba builds it: :func:`crosscheck.to_mitsuba.build_mesh`'s arguments.

    Attributes
    ----------
    name : str
    p_world, n_world : (3T, 3) float
        Corner positions and unit shading normals, world space, triangle after triangle.
    bsdf, emitter : dict
        The shape's BSDF and ambient emitter dicts.
    """

    name: str
    p_world: np.ndarray
    n_world: np.ndarray
    bsdf: dict
    emitter: dict

    def build(self):
        """The ``mi.Mesh`` that :func:`crosscheck.to_mitsuba.scene_dict` would hold."""
        return tm.build_mesh(self.name, self.p_world, self.n_world, self.bsdf, self.emitter)


@dataclass
class Export:
    """An exported scene: the dict (meshes as :class:`MeshRecord`) and the notes on it.

    Attributes
    ----------
    scene_dict : dict
        A Mitsuba scene dict; :func:`loadable` turns it into what ``mi.load_dict`` takes.
    comments : dict of tuple to list of str
        Deviations from the thesis model, by the key path of the element they concern
        (``()`` for the scene), written as XML comments before it.
    plugin_set : {"plugins", "builtin"}
    """

    scene_dict: dict
    comments: dict[tuple, list[str]] = field(default_factory=dict)
    plugin_set: str = PLUGINS

    @property
    def deviations(self) -> list[str]:
        return [text for texts in self.comments.values() for text in texts]


# --- building the dict -----------------------------------------------------------------------


def export_dict(
    scene: Scene, *, reference: str = "same-mesh", technique: str | None = None, plugin_set: str = PLUGINS
) -> Export:
    """The scene dict to export: :func:`crosscheck.to_mitsuba.scene_dict`, meshes as records.

    Parameters
    ----------
    scene : Scene
    reference : {"same-mesh", "true-surface"}
    technique : {"flat", "gouraud", "phong"} or None
        The shading override (``same-mesh``: it decides the normals); None keeps each
        object's own.
    plugin_set : {"plugins", "builtin"}
        ``builtin`` translates the dict with :func:`builtin_dict`.

    Raises
    ------
    crosscheck.to_mitsuba.NoTrueSurface
        ``true-surface`` of a scene with an object read from a mesh file.
    """
    if plugin_set not in PLUGIN_SETS:
        raise ValueError(f"expected a plugin set in {PLUGIN_SETS}, got {plugin_set!r}")
    d = tm.scene_dict(scene, reference=reference, shading=technique, build=MeshRecord)
    if plugin_set == BUILTIN:
        return builtin_dict(d, scene)
    return Export(d, {(): [_plugins_note()]}, PLUGINS)


def loadable(d: dict) -> dict:
    """``d`` with every :class:`MeshRecord` built into an ``mi.Mesh``: what ``mi.load_dict`` takes."""
    out = {}
    for key, value in d.items():
        if isinstance(value, MeshRecord):
            out[key] = value.build()
        elif isinstance(value, dict):
            out[key] = loadable(value)
        else:
            out[key] = value
    return out


def _plugins_note() -> str:
    return (
        "Uses the project's Python plugins (crosscheck/plugins.py: thesis_direct, thesis_bsdf, thesis_light). "
        "Mitsuba's mitsuba executable loads only compiled plugins: render this file with "
        "'crosscheck render-xml scene.xml -o image.exr', or in Python call crosscheck.plugins.register() "
        "before mitsuba.load_file."
    )


def builtin_dict(d: dict, scene: Scene) -> Export:
    """The closest equivalent of a ``thesis_*`` scene dict in Mitsuba's built-in plugins.

    See the module docstring's table; each departure is a comment at its element's key path.
    """
    comments: dict[tuple, list[str]] = {
        (): ["Built-in Mitsuba plugins only: the closest equivalents of the thesis model; every deviation is "
             "listed beside its element and here."],
    }  # fmt: skip
    out = {}
    look_at = np.asarray(scene.camera.look_at, float)
    for key, value in d.items():
        if key == "integrator":
            out[key] = {"type": "direct", "emitter_samples": max(1, len(_delta_lights(d))), "bsdf_samples": 0}
            background = value.get("background", [0.0, 0.0, 0.0])
            comments[(key,)] = [
                "thesis_direct -> direct: one light picked at random per emitter sample (emitter_samples = the "
                "number of lights), so several lights are noisy at one sample per pixel (mitsuba -Dspp=N)",
                "back faces of closed opaque objects are not culled: a ray that meets one first sees it black",
                "direct casts shadow rays: surfaces behind an object from a light lose that light "
                + ("(as the exact-shadows reference; but a transparent caster blocks, it does not filter by kt)"
                   if value.get("shadows") else "(the thesis reference casts none)"),
            ]  # fmt: skip
            if any(v != 0.0 for v in background):
                comments[(key,)].append(
                    f"background {_vec(background)} dropped (black): a constant emitter would light the surfaces"
                )
        elif isinstance(value, dict) and value.get("type") == "thesis_light":
            out[key], comments[(key,)] = _builtin_light(value, look_at)
        elif isinstance(value, dict) and value.get("type") == "directional":
            out[key] = {**value, "irradiance": _scaled_rgb(value["irradiance"], math.pi)}
            comments[(key,)] = ["irradiance times pi (Mitsuba's diffuse divides by pi): exact"]
        elif isinstance(value, MeshRecord):
            bsdf, notes = _builtin_bsdf(value.bsdf)
            out[key] = MeshRecord(value.name, value.p_world, value.n_world, bsdf, value.emitter)
            comments[(key,)] = notes
        elif isinstance(value, dict) and "bsdf" in value:
            bsdf, notes = _builtin_bsdf(value["bsdf"])
            out[key] = {**value, "bsdf": bsdf}
            comments[(key,)] = notes
        else:
            out[key] = value
    return Export(out, {k: v for k, v in comments.items() if v}, BUILTIN)


def _delta_lights(d: dict) -> list[str]:
    return [k for k, v in d.items() if isinstance(v, dict) and v.get("type") in ("thesis_light", "directional")]


def _builtin_light(light: dict, look_at: np.ndarray) -> tuple[dict, list[str]]:
    """``thesis_light`` as ``point`` or ``spot``: inverse square, scaled to agree at the centre of interest."""
    position = np.asarray(light["position"], float)
    c0, c1, c2 = (float(v) for v in light["attenuation"])
    d0 = float(np.linalg.norm(look_at - position)) or 1.0
    scale = math.pi * d0 * d0 / (c0 + c1 * d0 + c2 * d0 * d0)
    notes = []
    if (c0, c1, c2) != (0.0, 0.0, 1.0):
        notes.append(
            f"attenuation 1/({c0:g} + {c1:g} d + {c2:g} d^2) -> inverse square, intensity scaled to agree at "
            f"d = {d0:.4g} (the camera's centre of interest); intensity times pi for Mitsuba's diffuse"
        )
    else:
        notes.append("inverse square: exact; intensity times pi for Mitsuba's diffuse")
    if any(math.isfinite(v) for v in (*light["flaps_min"], *light["flaps_max"])):
        notes.append(f"flaps {_vec(light['flaps_min'])} to {_vec(light['flaps_max'])} dropped: no built-in equivalent")
    intensity = {"type": "rgb", "value": [float(v) * scale for v in light["intensity"]]}
    if not light["spot"]:
        return {"type": "point", "position": [float(v) for v in position], "intensity": intensity}, notes
    exponent, cos_cutoff = float(light["exponent"]), float(light["cos_cutoff"])
    cone = cos_cutoff != NO_CUTOFF
    cutoff_deg = math.degrees(math.acos(max(-1.0, min(1.0, cos_cutoff)))) if cone else 90.0
    if exponent > 0.0:
        beam_deg = math.degrees(math.acos(SPOT_BEAM_FRACTION ** (1.0 / exponent)))
        if not cone:
            cutoff_deg = math.degrees(math.acos(SPOT_EDGE_FRACTION ** (1.0 / exponent)))
    else:
        beam_deg = cutoff_deg
    beam_deg = min(beam_deg, cutoff_deg)
    notes.append(
        f"spot cos^{exponent:g}" + (f" inside a Warn cone of {cutoff_deg:.4g} deg" if cone else "")
        + f" -> Mitsuba spot: full to beam_width {beam_deg:.4g} deg, "
        f"smooth to zero at cutoff_angle {cutoff_deg:.4g} deg"
    )  # fmt: skip
    axis = np.asarray(light["axis"], float)
    up = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 * np.linalg.norm(axis) else np.array([1.0, 0.0, 0.0])
    to_world = (
        tm.mi()
        .ScalarTransform4f()
        .look_at(
            origin=[float(v) for v in position], target=[float(v) for v in position + axis], up=[float(v) for v in up]
        )
    )
    spot = {"type": "spot", "to_world": to_world, "intensity": intensity,
            "cutoff_angle": cutoff_deg, "beam_width": beam_deg}  # fmt: skip
    return spot, notes


def _builtin_bsdf(bsdf: dict) -> tuple[dict, list[str]]:
    """``thesis_bsdf`` as ``diffuse``, or ``blendbsdf`` of it and a Beckmann conductor; ``twosided``, ``mask``."""
    kd = [float(v) for v in bsdf["kd"]]
    ks = [float(v) for v in bsdf["ks"]]
    n = float(bsdf["n"])
    notes = []
    if any(v > 0.0 for v in ks):
        alpha = math.sqrt(2.0 / (n + 2.0))
        out = {
            "type": "blendbsdf",
            "weight": 0.5,
            "diffuse": {"type": "diffuse", "reflectance": _scaled_rgb({"value": kd}, 2.0)},
            "highlight": {"type": "roughconductor", "material": "none", "distribution": "beckmann",
                          "alpha": alpha, "specular_reflectance": _scaled_rgb({"value": ks}, 2.0)},
        }  # fmt: skip
        notes.append(
            f"highlight ks * spec^{n:g} ({bsdf['specular']}) -> Beckmann roughconductor, alpha = sqrt(2/(n+2)) = "
            f"{alpha:.4g}, no Fresnel, blended half and half with the diffuse part (both doubled): "
            "its width matches, not its shape"
        )
    else:
        out = {"type": "diffuse", "reflectance": {"type": "rgb", "value": kd}}
    transparency = bsdf.get("transparency", "opaque")
    if transparency != "opaque":
        kt = [float(v) for v in bsdf["kt_max"]]
        opacity = 1.0 - float(np.mean(kt))
        out = {"type": "mask", "opacity": opacity, "bsdf": out}
        notes.append(
            f"{transparency} transparency kt {_vec(kt)}"
            + (f" (Kay-Greenberg: kt_min {_vec(bsdf['kt_min'])}, p {float(bsdf['kt_power']):g} dropped)"
               if transparency == "kay-greenberg" else "")
            + f" -> mask, opacity 1 - mean(kt) = {opacity:.4g}, stochastic; its ambient emitter shows undimmed"
        )  # fmt: skip
    if bsdf.get("two_sided"):
        out = {"type": "twosided", "bsdf": out}
        notes.append("open object: twosided BSDF; its ambient (area) emitter glows on the front side only")
    return out, notes


def _scaled_rgb(rgb: dict, factor: float) -> dict:
    """``rgb`` times ``factor`` as an ``srgb`` texture that may exceed 1 (a plain ``rgb`` reflectance may not)."""
    value = [float(v) * factor for v in np.broadcast_to(rgb["value"], (3,))]
    return {"type": "srgb", "color": value, "unbounded": True}


def _vec(values) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in values) + "]"


# --- writing XML -----------------------------------------------------------------------------


def scene_xml(export: Export, *, mesh_files: dict[str, str]) -> str:
    """The XML text of an export; ``mesh_files[key]`` is the PLY path (relative) of mesh ``key``."""
    d = export.scene_dict
    lines = ['<?xml version="1.0" encoding="utf-8"?>']
    lines += _comment_lines(export.comments.get((), []), "")
    lines.append('<scene version="3.0.0">')
    spp = _at(d, SPP_PATH)
    if spp is not None:
        lines.append(f'    <default name="spp" value="{int(spp)}"/>')
    for key, value in d.items():
        if key == "type":
            continue
        lines += _element(key, value, (key,), export.comments, mesh_files, indent="    ", top=True)
    lines.append("</scene>")
    return "\n".join(lines) + "\n"


def _at(d: dict, path: tuple):
    for key in path:
        if not isinstance(d, dict) or key not in d:
            return None
        d = d[key]
    return d


def _element(key, value, path, comments, mesh_files, *, indent: str, top: bool = False) -> list[str]:
    """The XML lines of one dict entry (a property or a nested object)."""
    m = tm.mi()
    ident = f"id={quoteattr(key)}" if top else f"name={quoteattr(key)}"
    lines = _comment_lines(comments.get(path, []), indent)
    inner = indent + "    "
    if isinstance(value, MeshRecord):
        lines.append(f'{indent}<shape type="ply" {ident}>')
        lines.append(f'{inner}<string name="filename" value={quoteattr(mesh_files[key])}/>')
        lines += _element("bsdf", value.bsdf, (*path, "bsdf"), comments, mesh_files, indent=inner)
        lines += _element("emitter", value.emitter, (*path, "emitter"), comments, mesh_files, indent=inner)
        lines.append(f"{indent}</shape>")
    elif isinstance(value, dict):
        kind = value["type"]
        if kind == "rgb":
            return lines + [f'{indent}<rgb name={quoteattr(key)} value="{_numbers(value["value"])}"/>']
        lines.append(f"{indent}<{_tag(kind)} type={quoteattr(kind)} {ident}>")
        for k, v in value.items():
            if k != "type":
                lines += _element(k, v, (*path, k), comments, mesh_files, indent=inner)
        lines.append(f"{indent}</{_tag(kind)}>")
    elif path == SPP_PATH:
        lines.append(f'{indent}<integer name={quoteattr(key)} value="$spp"/>')
    elif isinstance(value, bool):
        lines.append(f'{indent}<boolean name={quoteattr(key)} value="{str(value).lower()}"/>')
    elif isinstance(value, int):
        lines.append(f'{indent}<integer name={quoteattr(key)} value="{value}"/>')
    elif isinstance(value, float):
        lines.append(f'{indent}<float name={quoteattr(key)} value="{_number(value)}"/>')
    elif isinstance(value, str):
        lines.append(f"{indent}<string name={quoteattr(key)} value={quoteattr(value)}/>")
    elif isinstance(value, m.ScalarTransform4f):
        matrix = np.array(value.matrix, dtype=np.float64).ravel()
        lines.append(f'{indent}<transform name={quoteattr(key)}><matrix value="{_numbers(matrix)}"/></transform>')
    elif isinstance(value, list | tuple) and len(value) == 3:
        x, y, z = (_number(float(v)) for v in value)
        lines.append(f'{indent}<vector name={quoteattr(key)} x="{x}" y="{y}" z="{z}"/>')
    else:
        raise TypeError(f"export: no XML form for {'/'.join(path)} = {type(value).__name__}")
    return lines


def _tag(plugin: str) -> str:
    """The XML element of a plugin type: the project's own, else Mitsuba's plugin manager's."""
    if plugin in PROJECT_PLUGIN_TAGS:
        return PROJECT_PLUGIN_TAGS[plugin]
    m = tm.mi()
    kind = m.PluginManager.instance().plugin_type(plugin)
    tags = {
        m.ObjectType.Scene: "scene", m.ObjectType.Sensor: "sensor", m.ObjectType.Film: "film",
        m.ObjectType.ReconstructionFilter: "rfilter", m.ObjectType.Sampler: "sampler",
        m.ObjectType.Integrator: "integrator", m.ObjectType.Emitter: "emitter", m.ObjectType.Shape: "shape",
        m.ObjectType.BSDF: "bsdf", m.ObjectType.Texture: "texture", m.ObjectType.Medium: "medium",
        m.ObjectType.PhaseFunction: "phase", m.ObjectType.Volume: "volume",
    }  # fmt: skip
    if kind not in tags:
        raise ValueError(f"export: Mitsuba knows no plugin {plugin!r}")
    return tags[kind]


def _number(v: float) -> str:
    """A float as XML text that reads back to the same double (``repr``; infinities spelled out)."""
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(float(v))


def _numbers(values) -> str:
    return ", ".join(_number(float(v)) for v in np.ravel(values))


def _comment_lines(texts: list[str], indent: str) -> list[str]:
    # "--" may not appear inside an XML comment
    return [f"{indent}<!-- {' '.join(t.split()).replace('--', '- -')} -->" for t in texts]


# --- the files -------------------------------------------------------------------------------


def mesh_ply(record: MeshRecord) -> bytes:
    """The binary PLY file of a mesh record, written by Mitsuba (positions, normals, faces)."""
    m = tm.mi()
    stream = m.MemoryStream()
    record.build().write_ply(stream)
    return bytes(stream.raw_buffer())


def export_scene(
    scene_path: str | Path,
    out_dir: str | Path,
    *,
    reference: str = "same-mesh",
    technique: str | None = None,
    plugin_set: str = PLUGINS,
) -> dict[str, Path]:
    """Write ``out_dir/scene.xml`` and ``out_dir/meshes/*.ply`` for the scene file ``scene_path``.

    Parameters
    ----------
    scene_path : path
        A scene TOML file.
    out_dir : path
        The folder (created with its parents when missing; the CLI refuses a missing parent
        unless ``--mkdir``).
    reference, technique, plugin_set
        As :func:`export_dict`.

    Returns
    -------
    dict of str to Path
        ``"xml"``: the scene file; one entry per mesh key: its PLY file.

    Raises
    ------
    InputError
        The scene is malformed, the output cannot be written, or ``true-surface`` was asked of
        a scene that has an object read from a mesh file.
    """
    if reference not in tm.REFERENCE_KINDS:
        raise InputError(
            "<command line>", "--reference", f"expected one of {', '.join(tm.REFERENCE_KINDS)}, got {reference!r}"
        )
    if technique is not None and technique not in TECHNIQUES:
        raise InputError("<command line>", "--technique", f"expected one of {', '.join(TECHNIQUES)}, got {technique!r}")
    scene = load_scene(scene_path)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(out_dir, "", "expected a folder, got a file")
    try:
        export = export_dict(scene, reference=reference, technique=technique, plugin_set=plugin_set)
    except tm.NoTrueSurface as error:
        raise InputError(scene_path, "--reference", f"expected primitives only for true-surface: {error}") from None
    # everything in memory first: nothing is written unless all of it can be built
    meshes = {k: v for k, v in export.scene_dict.items() if isinstance(v, MeshRecord)}
    mesh_files = {k: f"{MESH_FOLDER}/{k}.ply" for k in meshes}
    xml = scene_xml(export, mesh_files=mesh_files)
    blobs = {k: mesh_ply(v) for k, v in meshes.items()}
    paths: dict[str, Path] = {}
    if meshes:
        (out_dir / MESH_FOLDER).mkdir(parents=True, exist_ok=True)
    else:
        out_dir.mkdir(parents=True, exist_ok=True)
    for key, blob in blobs.items():
        paths[key] = write_atomic(out_dir / mesh_files[key], blob)
    paths["xml"] = write_atomic(out_dir / "scene.xml", xml.encode())  # last: it names the meshes
    return paths


def render_xml(xml_path: str | Path, *, spp: int | None = None, seed: int = 0) -> np.ndarray:
    """Render a Mitsuba XML file with the project's plugins registered: (H, W, 3) float32 linear RGB.

    Raises
    ------
    InputError
        Mitsuba cannot read the file (missing, malformed, an unknown plugin, a missing mesh).
    """
    m = tm.mi()
    xml_path = Path(xml_path)
    if not xml_path.is_file():
        raise InputError(xml_path, "", "scene file not found")
    try:
        scene = m.load_file(str(xml_path), **({"spp": int(spp)} if spp is not None else {}))
    except RuntimeError as error:
        reason = " ".join(str(error).split())
        raise InputError(xml_path, "", f"expected a Mitsuba 3 scene that loads: {reason}") from None
    image = m.render(scene, seed=seed)
    return np.array(image, dtype=np.float32)[..., :3]


# --- the command line ------------------------------------------------------------------------


def cmd_export(args, *, out_dir: Path) -> int:
    """``crosscheck export SCENE -o DIR``: write the files, print the path of ``scene.xml``."""
    plugin_set = BUILTIN if args.builtin else PLUGINS
    paths = export_scene(args.scene, out_dir, reference=args.reference, technique=args.technique, plugin_set=plugin_set)
    print(paths["xml"].resolve())
    return 0


def cmd_render_xml(args) -> int:
    """``crosscheck render-xml SCENE.xml -o IMAGE``: render with the project's plugins, write the image."""
    from scanline.image_io import check_output_path, write_image

    check_output_path(args.output)  # a bad suffix fails before the render
    if args.spp is not None and args.spp < 1:
        raise InputError("<command line>", "--spp", f"expected a whole number of samples >= 1, got {args.spp}")
    rgb = render_xml(args.scene, spp=args.spp)
    write_image(args.output, rgb)
    print(Path(args.output).resolve())
    return 0
