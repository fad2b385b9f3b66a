"""The sweep file: what to render and score, as a validated :class:`Sweep`.

A sweep file is TOML (``docs/sweeps.md``; JSON Schema ``docs/sweep-schema.json``, generated
from :class:`SweepSpec` by ``python -m crosscheck.sweep.schema``)::

    scenes = ["../scenes/thesis/*.toml"]      # globs, relative to the sweep file
    techniques = ["flat", "gouraud", "phong"]
    references = ["same-mesh", "true-surface"]
    spp = [1, 4, 16, 64, 256]                 # Mitsuba's time-against-error curve
    reference_spp = 1024                      # the converged image every row is scored on

    [settings]                                # axes of the scanline side; their product
    scale = [0.25, 0.5, 1.0]                  # image size, a fraction of the camera's

    [timing]
    repeats = 5                               # warm renders per timing, the best kept
    budget_s = 2.0                            # ... or fewer, once the timed ones took this long
    threads = 1                               # threads per task (one task per core)

    [quick]                                   # what --quick changes (all optional)
    scenes = ["../scenes/thesis/spheres.toml"]
    spp = [1, 4, 16]
    reference_spp = 256

Every mistake is an :class:`~scanline.errors.InputError` naming the file, the key and what
was expected (the command prints it on one line, exit status 2).
"""

from __future__ import annotations

import dataclasses
import glob
import itertools
import math
import tomllib
from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError

from scanline.errors import InputError, key_path

from ..evaluate import QUICK_SIDE, TECHNIQUES, scene_ids
from ..to_mitsuba import REFERENCE_KINDS

#: Mitsuba's stratified sampler (one centred sample per stratum, no jitter) takes sample counts
#: that are squares of powers of two: an ``k x k`` grid per pixel, ``k = 1, 2, 4, ...``.
SPP_VALUES = tuple(4**k for k in range(8))  # 1 .. 16384
#: Options of :class:`scanline.RenderOptions` that a sweep may not vary: the image size (the
#: ``scale`` axis), the technique (``techniques``), what is computed and how it is threaded
#: (``[timing] threads``), and the specular form, which would change the model being scored.
FIXED_OPTIONS = ("width_px", "height_px", "shading", "specular", "aovs", "threads", "band_height")
#: Longest side of any image of a sweep, in pixels.
MAX_SIDE_PX = 8192


def _grid_spp(v: int) -> int:
    if v not in SPP_VALUES:
        raise ValueError(
            f"expected samples per pixel in {', '.join(map(str, SPP_VALUES))} (a k x k grid, k a power of two), got {v}"
        )
    return v


Spp = Annotated[int, Field(strict=True), AfterValidator(_grid_spp)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TimingSpec(_Strict):
    """``[timing]``: how each task times its renders."""

    repeats: int = Field(5, ge=1, le=1000, strict=True, description="Warm renders timed per task; the best is kept.")
    quick_repeats: int = Field(3, ge=1, le=1000, strict=True, description="The same with --quick.")
    budget_s: float = Field(2.0, gt=0, le=3600, allow_inf_nan=False,
                            description="A task stops timing once its timed renders add up to this many seconds "
                            "(after at least one): a 15 s render is timed once, a 20 ms one `repeats` "
                            "times.")  # fmt: skip
    threads: int = Field(1, ge=1, le=1024, strict=True, description="Threads of each task's renders "
                         "(scanline kernels and Dr.Jit); 1 gives one task per core.")  # fmt: skip
    seed: int = Field(0, ge=0, strict=True, description="Mitsuba's sampler seed.")


class QuickSpec(_Strict):
    """``[quick]``: what ``--quick`` changes besides the image size (each key optional)."""

    scenes: list[str] | None = Field(None, min_length=1, description="Scene globs of the quick sweep.")
    spp: list[Spp] | None = Field(None, min_length=1, description="Mitsuba's spp curve of the quick sweep.")
    reference_spp: Spp | None = Field(None, description="Samples per pixel of the quick sweep's references.")
    side: int = Field(QUICK_SIDE, ge=1, le=MAX_SIDE_PX, strict=True,
                      description="Longer image side at scale 1 with --quick, in pixels.")  # fmt: skip


class SweepSpec(_Strict):
    """A sweep: scenes x techniques x settings, scored against converged Mitsuba references,
    with Mitsuba's own time-against-error curve over ``spp``."""

    scenes: list[str] = Field(min_length=1, description="Scene files or globs, relative to the sweep file.")
    techniques: list[Literal[TECHNIQUES]] = Field(list(TECHNIQUES), min_length=1,
                                                  description="Scanline shading techniques.")  # fmt: skip
    references: list[Literal[REFERENCE_KINDS]] = Field(
        ["same-mesh"], min_length=1, description="Reference kinds (crosscheck.to_mitsuba)."
    )
    spp: list[Spp] = Field(min_length=1, description="Mitsuba samples per pixel of its time-against-error curve.")
    reference_spp: Spp = Field(1024, description="Samples per pixel of the reference images (above every spp).")
    settings: dict[str, list] = Field(
        default_factory=lambda: {"scale": [1.0]},
        description="Setting axes of the scanline render and their values; the sweep takes their product. "
        "`scale`: image size as a fraction of the camera's (of the --quick size with --quick); any other "
        "key is a scanline.RenderOptions field (e.g. `transparency`).",
    )
    timing: TimingSpec = Field(default_factory=TimingSpec)
    quick: QuickSpec = Field(default_factory=QuickSpec)


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A validated sweep, its scenes found and its ``--quick`` choices applied.

    Attributes
    ----------
    source : Path
        The sweep file.
    scenes : dict
        Scene id (:func:`crosscheck.evaluate.scene_id`) -> scene file, in order.
    settings : tuple of dict
        Every combination of the setting axes (``scale`` first), in the file's order.
    side_px : int or None
        Longer image side at scale 1 (``--quick``), or None for the camera's own size.
    """

    source: Path
    scenes: dict[str, Path]
    techniques: tuple[str, ...]
    references: tuple[str, ...]
    spp: tuple[int, ...]
    reference_spp: int
    settings: tuple[dict, ...]
    repeats: int
    budget_s: float
    threads: int
    seed: int
    quick: bool
    side_px: int | None

    def size_of(self, camera_width: int, camera_height: int, scale: float) -> tuple[int, int]:
        """(width, height) in pixels of an image at ``scale`` (the aspect ratio kept)."""
        w, h = camera_width, camera_height
        if self.side_px is not None:
            s = self.side_px / max(w, h)
            w, h = w * s, h * s
        return max(1, round(w * scale)), max(1, round(h * scale))


def load_sweep(path: str | Path, *, quick: bool = False) -> Sweep:
    """Read and validate a sweep file.

    Parameters
    ----------
    path : str or Path
    quick : bool
        Apply ``[quick]`` and the small image size (``--quick``).

    Raises
    ------
    InputError
        On any mistake, naming the file, the key and what was expected.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "", "sweep file not found") from None
    except IsADirectoryError:
        raise InputError(path, "", "expected a sweep file, got a folder") from None
    except UnicodeDecodeError:
        raise InputError(path, "", "expected UTF-8 text") from None
    return parse_sweep(text, source=path, quick=quick)


def parse_sweep(text: str, *, source: Path, quick: bool = False) -> Sweep:
    """Validate TOML text as a sweep (see :func:`load_sweep`); scene globs are relative to
    the folder of ``source``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(source, "", f"expected valid TOML ({error})") from None
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as error:
        first = error.errors(include_url=False)[0]
        message = first["msg"].removeprefix("Value error, ")
        if first["type"] == "extra_forbidden":
            message = "unknown key"
        elif first["type"] == "missing":
            message = "required key missing"
        raise InputError(source, key_path(tuple(first["loc"])), message) from None
    spp = spec.quick.spp if quick and spec.quick.spp else spec.spp
    reference_spp = spec.quick.reference_spp if quick and spec.quick.reference_spp else spec.reference_spp
    spp_key = "quick.spp" if quick and spec.quick.spp else "spp"
    if len(set(spp)) != len(spp):
        raise InputError(source, spp_key, f"expected distinct values, got {spp}")
    if max(spp) >= reference_spp:
        raise InputError(source, spp_key, f"expected every value below reference_spp ({reference_spp}), got {max(spp)}")
    for key in ("techniques", "references"):
        values = getattr(spec, key)
        if len(set(values)) != len(values):
            raise InputError(source, key, f"expected distinct values, got {values}")
    globs = spec.quick.scenes if quick and spec.quick.scenes else spec.scenes
    scenes_key = "quick.scenes" if quick and spec.quick.scenes else "scenes"
    return Sweep(
        source=source,
        scenes=_find_scenes(globs, source=source, key=scenes_key),
        techniques=tuple(spec.techniques),
        references=tuple(spec.references),
        spp=tuple(sorted(spp)),
        reference_spp=reference_spp,
        settings=_settings(spec.settings, source=source),
        repeats=spec.timing.quick_repeats if quick else spec.timing.repeats,
        budget_s=float(spec.timing.budget_s),
        threads=spec.timing.threads,
        seed=spec.timing.seed,
        quick=quick,
        side_px=spec.quick.side if quick else None,
    )


def _find_scenes(globs: list[str], *, source: Path, key: str) -> dict[str, Path]:
    base = source.parent
    found: list[Path] = []
    for i, pattern in enumerate(globs):
        full = pattern if Path(pattern).is_absolute() else str(base / pattern)
        matches = sorted(Path(p) for p in glob.glob(full) if Path(p).is_file())
        if not matches:
            raise InputError(
                source, f"{key}[{i}]", f"expected scene files, none match {pattern!r} (relative to {base})"
            )
        found += [m for m in matches if m not in found]
    try:
        return scene_ids(found)
    except InputError as error:
        raise InputError(source, key, error.expected) from None


def _settings(axes: dict[str, list], *, source: Path) -> tuple[dict, ...]:
    """Every combination of the axes, each checked as scanline.RenderOptions would take it."""
    import scanline

    option_names = {f.name for f in dataclasses.fields(scanline.RenderOptions)}
    axes = {"scale": [1.0], **axes}  # scale first, 1 when not given
    for name, values in axes.items():
        key = f"settings.{name}"
        if not values:
            raise InputError(source, key, "expected at least one value")
        if name == "scale":
            for j, v in enumerate(values):
                if isinstance(v, bool) or not isinstance(v, int | float) or not (0 < v <= 1) or not math.isfinite(v):
                    raise InputError(source, f"{key}[{j}]", f"expected a number in (0, 1], got {v!r}")
        elif name in FIXED_OPTIONS or name not in option_names:
            allowed = sorted(option_names - set(FIXED_OPTIONS)) + ["scale"]
            raise InputError(source, key, f"expected a setting axis among {', '.join(allowed)}")
        else:
            for j, v in enumerate(values):
                try:
                    scanline.RenderOptions(**{name: _option_value(v)})
                except InputError as error:
                    raise InputError(source, f"{key}[{j}]", error.expected) from None
        if len({repr(v) for v in values}) != len(values):
            raise InputError(source, key, f"expected distinct values, got {values}")
    names = list(axes)
    return tuple(dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes.values()))


def _option_value(v):
    """A TOML value as RenderOptions takes it (arrays as tuples)."""
    return tuple(v) if isinstance(v, list) else v


def render_options(settings: dict) -> dict:
    """The scanline.RenderOptions keywords of a setting (everything but ``scale``)."""
    return {k: _option_value(v) for k, v in settings.items() if k != "scale"}


def sweep_json_schema() -> dict:
    """The JSON Schema of the sweep file (published as ``docs/sweep-schema.json``)."""
    schema = SweepSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "crosscheck sweep file (TOML)"
    schema["description"] = (
        "Generated from crosscheck.sweep.spec by `python -m crosscheck.sweep.schema`; see docs/sweeps.md. "
        f"spp and reference_spp take {', '.join(map(str, SPP_VALUES))}; every spp is below reference_spp."
    )
    return schema
