"""Scene building: from TOML text to a validated :class:`~.spec.SceneSpec` to the plain :class:`~.model.Scene`.

:func:`load_scene` reads a file (bounded in size), :func:`parse_scene` validates TOML text and
raises the first mistake as one :class:`~scanline.errors.InputError`, :func:`scene_from_spec`
builds the meshes (primitives, mesh files within the scene's budget, inline meshes) and the
matrices. :func:`scene_json_schema` is the schema published as ``docs/scene-schema.json``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from ..errors import InputError
from ..mesh import Mesh, mesh_from_faces
from ..mesh_io import MAX_MESH_BYTES, MeshBudget, read_bounded, read_mesh, regular_file_problem
from ..primitives import PRIMITIVES
from .errors import input_error
from .limits import (
    MAX_ABS,
    MAX_CORNERS,
    MAX_FACES,
    MAX_LIGHTS,
    MAX_OBJECTS,
    MAX_PIXELS,
    MAX_PRIMITIVE_FACES,
    MAX_SCENE_BYTES,
    MAX_SIDE_PX,
    MAX_VERTICES,
)
from .messages import show
from .model import Camera, Light, Material, Scene, SceneObject, ShadowMap, world_from_model
from .spec import AmbientSpec, CameraSpec, DirectionalSpec, MaterialSpec, ObjectSpec, PointSpec, SceneSpec

# --- building the plain data -------------------------------------------------------------------


def _rgb(value) -> np.ndarray:
    out = np.empty(3, dtype=np.float64)
    out[:] = value
    return out


def _camera(spec: CameraSpec) -> Camera:
    return Camera(
        eye=np.array(spec.eye, dtype=np.float64),
        look_at=np.array(spec.look_at, dtype=np.float64),
        up=np.array(spec.up, dtype=np.float64),
        projection=spec.projection,
        fov_deg=float(spec.fov),
        view_height=float(spec.view_height),
        width_px=int(spec.width),
        height_px=int(spec.height),
        near=float(spec.near),
        background_linear=_rgb(spec.background),
    )


def _material(spec: MaterialSpec, name: str = "") -> Material:
    optional = {key: _rgb(getattr(spec, key)) for key in ("kt_min", "kt_max") if getattr(spec, key) is not None}
    return Material(
        ka=_rgb(spec.ka), kd=_rgb(spec.kd), ks=_rgb(spec.ks), n=float(spec.n), kt=_rgb(spec.kt),
        name=name, transparency=spec.transparency, kt_power=float(spec.kt_power or 2.0), **optional,
    )  # fmt: skip


def _mesh_file(spec: ObjectSpec, base: Path, source: Path, key: str, budget: MeshBudget) -> Mesh:
    path = base / spec.mesh
    problem = regular_file_problem(path)  # os.stat only: opening a FIFO would block
    if problem:
        raise InputError(source, f"{key}.mesh", f"expected an existing mesh file, {path} {problem}")
    if path.suffix.lower() not in (".obj", ".ply"):
        raise InputError(
            source,
            f"{key}.mesh",
            f"expected a mesh file ending in .obj or .ply, got {show(spec.mesh)}",
        )
    return read_mesh(path, budget=budget)


def _object_mesh(spec: ObjectSpec, base: Path, source: Path, key: str, budget: MeshBudget) -> tuple[Mesh, dict | None]:
    if spec.primitive is not None:
        params = spec.primitive_parameters()
        mesh = PRIMITIVES[spec.primitive].build(**params)
        return mesh, {"kind": spec.primitive, **params}
    if spec.mesh is not None:
        return _mesh_file(spec, base, source, key, budget), None
    points = np.array(spec.points, dtype=np.float64).reshape(-1, 3)
    return mesh_from_faces(points, spec.faces, spec.normals), None


def _unit(v) -> np.ndarray:
    d = np.array(v, dtype=np.float64)
    return d / np.linalg.norm(d)


def _light(spec) -> Light:
    intensity = _rgb(spec.intensity)
    if isinstance(spec, AmbientSpec):
        return Light("ambient", intensity)
    if isinstance(spec, DirectionalSpec):
        return Light("directional", intensity, direction=_unit(spec.direction), shadows=spec.shadows)
    position = np.array(spec.position, dtype=np.float64)
    attenuation = np.array(spec.attenuation, dtype=np.float64)
    if isinstance(spec, PointSpec):
        return Light("point", intensity, position=position, attenuation=attenuation, shadows=spec.shadows)
    flaps = np.array([[-np.inf, np.inf]] * 3, dtype=np.float64)
    if spec.flaps is not None:
        for a, axis in enumerate("xyz"):
            if getattr(spec.flaps, axis) is not None:
                flaps[a] = getattr(spec.flaps, axis)
    return Light(
        "spot", intensity, position=position, direction=_unit(spec.direction),
        attenuation=attenuation, exponent=float(spec.exponent), cutoff_deg=spec.cutoff, flaps=flaps,
        shadows=spec.shadows,
    )  # fmt: skip


def scene_from_spec(spec: SceneSpec, *, base: Path, source: Path | str) -> Scene:
    """Turn a validated :class:`SceneSpec` into the plain :class:`Scene` the renderers read.

    Mesh files are read here, relative to ``base``, within what is left of the scene's budget
    of faces, vertices and corners once the primitives and inline meshes are counted (counted
    by the validator: :meth:`SceneSpec.mesh_files_budget`).
    """
    source = Path(source)
    budget = spec.mesh_files_budget()
    materials = {name: _material(m, name) for name, m in spec.materials.items()}
    objects = []
    for i, o in enumerate(spec.objects):
        mesh, primitive = _object_mesh(o, base, source, f"objects[{i}]", budget)
        material = materials[o.material] if isinstance(o.material, str) else _material(o.material)
        objects.append(
            SceneObject(
                name=o.name or f"object {i}",
                mesh=mesh,
                world_from_model=world_from_model(o.scale, o.rotate, o.translate),
                material=material,
                shading=o.shading,
                interpolation=o.interpolation or spec.render.interpolation,
                crease_angle_deg=float(o.crease_angle),
                closed=o.type == "closed",
                primitive=primitive,
                casts_shadows=o.casts_shadows,
                receives_shadows=o.receives_shadows,
            )
        )
    return Scene(
        camera=_camera(spec.camera),
        objects=tuple(objects),
        lights=tuple(_light(light) for light in spec.lights),
        specular=spec.render.specular,
        antialias=tuple(spec.render.antialias),
        antialias_shading=spec.render.antialias_shading,
        shadows=spec.render.shadows,
        transparent_casters=spec.render.transparent_casters,
        shadow_map=ShadowMap(**spec.render.shadow_map.model_dump()),
        path=source,
    )


# --- entry points ------------------------------------------------------------------------------


def parse_scene(text: str, *, source: Path | str = "<string>", base: Path | None = None) -> Scene:
    """Validate TOML text as a scene; raise :class:`InputError` on the first mistake.

    Parameters
    ----------
    text : str
        The TOML text.
    source : str or Path
        The name used in error messages (the file's path).
    base : Path, optional
        The folder mesh paths are relative to; the folder of ``source`` by default.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(source, "", f"expected valid TOML ({error})") from None
    except RecursionError:
        raise InputError(source, "", "expected valid TOML (arrays or tables nested too deeply)") from None
    try:
        spec = SceneSpec.model_validate(data)
    except ValidationError as error:
        raise input_error(error, source) from None
    except RecursionError:
        raise InputError(source, "", "expected a scene (values nested too deeply)") from None
    base = Path(base) if base is not None else Path(str(source)).parent
    return scene_from_spec(spec, base=base, source=source)


def load_scene(path: str | Path, *, parameters: dict[str, str] | None = None) -> Scene:
    """Read and validate a scene file.

    Parameters
    ----------
    path : str or Path
        A TOML scene file (see ``docs/scene-format.md``). Mesh paths inside it are resolved
        relative to the file's folder. A file ending in ``.xml`` is read as a Mitsuba 3 scene
        (:func:`scanline.mitsuba_xml.load_xml_scene`, ``docs/mitsuba-xml.md``).
    parameters : dict of str to str, optional
        A Mitsuba XML scene's ``$name`` values (``mitsuba -D name=value``; ``scanline -D``);
        a TOML scene has none, and giving some is an error.

    Raises
    ------
    InputError
        On any mistake, naming the file, the key path and what was expected.
    """
    path = Path(path)
    if path.suffix.lower() == ".xml":  # a Mitsuba 3 scene (docs/mitsuba-xml.md)
        from ..mitsuba_xml import load_xml_scene

        return load_xml_scene(path, parameters=parameters)
    if parameters:
        name = next(iter(parameters))
        raise InputError(path, f"-D {name}", "expected a Mitsuba XML scene ($name values are read only there)")
    problem = regular_file_problem(path)  # os.stat only: opening a FIFO would block
    if problem:
        raise InputError(path, "", f"scene file {problem}")
    try:
        raw = read_bounded(path, MAX_SCENE_BYTES)
    except OSError as error:
        raise InputError(path, "", f"cannot read scene file ({error.strerror or error})") from None
    if raw is None:
        raise InputError(path, "", f"expected a scene file of at most {MAX_SCENE_BYTES} bytes")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise InputError(path, "", f"expected a UTF-8 TOML file (invalid byte at offset {error.start})") from None
    return parse_scene(text, source=path, base=path.parent)


def scene_json_schema() -> dict:
    """The JSON Schema of the scene format (published as ``docs/scene-schema.json``)."""
    schema = SceneSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "Scanline-ProSIm scene file (TOML)"
    limits = {
        "max_side_px": MAX_SIDE_PX, "max_pixels": MAX_PIXELS, "max_faces": MAX_FACES,
        "max_vertices": MAX_VERTICES, "max_corners": MAX_CORNERS, "max_objects": MAX_OBJECTS,
        "max_lights": MAX_LIGHTS, "max_primitive_faces": MAX_PRIMITIVE_FACES,
        "max_scene_bytes": MAX_SCENE_BYTES,
        "max_mesh_bytes": MAX_MESH_BYTES, "max_abs": MAX_ABS,
    }  # fmt: skip
    schema["description"] = (
        "Generated from scanline.scene by `python -m scanline.schema`; see docs/scene-format.md. "
        "Limits checked beyond this schema: "
        + ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in limits.items())
    )
    return schema
