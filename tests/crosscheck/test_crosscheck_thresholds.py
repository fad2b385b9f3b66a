"""CI thresholds: every scene x technique x reference against ``thresholds.toml``.

Tolerance model (STYLE.md principle 9): both renderers are deterministic (the reference's noise
floor is checked to be exactly zero), so each comparison has fixed lower bounds on PSNR (whole
image and inside the silhouettes), SSIM and an upper bound on the max error, all LDR on
sRGB-encoded images at the ``--quick`` resolution. An entry with ``shadows = "map"`` renders the
scene with shadow maps (its ``[render] shadow_map`` settings) instead of its own shadow technique,
against ``exact-shadows``: a few scenes with shadows carry one. On failure the evidence (scanline,
reference, difference) is written and its paths printed. A second set of tests renders
deliberately broken images (specular term dropped, shading normals flipped) and proves that
the same thresholds reject them.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
from crosscheck_testing import ROOT, THRESHOLDS

from scanline.scene import load_scene

BOUNDS = ("psnr_db_min", "interior_psnr_db_min", "ssim_min", "max_abs_max")
_thresholds = __import__("tomllib").loads(THRESHOLDS.read_text())["threshold"]


def _id(entry: dict) -> str:
    shadows = f":{entry['shadows']}" if "shadows" in entry else ""
    return f"{entry['scene']}:{entry['technique']}:{entry['reference']}{shadows}"


def violations(row, entry: dict) -> list[str]:
    """The bounds of ``entry`` that ``row`` breaks, as readable lines (empty: all kept)."""
    out = []
    if not row.psnr_db >= entry["psnr_db_min"]:
        out.append(f"PSNR {row.psnr_db:.2f} dB < {entry['psnr_db_min']}")
    if not row.interior_psnr_db >= entry["interior_psnr_db_min"]:
        out.append(f"interior PSNR {row.interior_psnr_db:.2f} dB < {entry['interior_psnr_db_min']}")
    if not row.ssim >= entry["ssim_min"]:
        out.append(f"SSIM {row.ssim:.5f} < {entry['ssim_min']}")
    if not row.max_abs <= entry["max_abs_max"]:
        out.append(f"max abs {row.max_abs:.4f} > {entry['max_abs_max']}")
    return out


def write_evidence(row, entry: dict, folder: Path) -> list[Path]:
    """Scanline, reference and difference images of a failed comparison (paths returned)."""
    from crosscheck import figures, metrics

    folder.mkdir(parents=True, exist_ok=True)
    stem = _id(entry).replace("/", "-").replace(":", "_")
    paths = []
    for name, data in (
        ("scanline", figures.to_png(row.images["scanline"])),
        ("reference", figures.to_png(row.images["mitsuba"])),
        ("triptych", row.triptych_png),
    ):
        path = folder / f"{stem}-{name}.png"
        path.write_bytes(data)
        paths.append(path)
    diff = metrics.difference_map(row.images["scanline"], row.images["mitsuba"])
    np.save(folder / f"{stem}-difference.npy", diff)
    return paths + [folder / f"{stem}-difference.npy"]


def scene_path(scene_name: str) -> Path:
    return ROOT / "scenes" / f"{scene_name}.toml"


_good_rows: dict[tuple[str, Path], object] = {}


def measure(entry: dict, cache: Path, *, frame=None):
    """The entry's comparison (of ``frame`` when given, else of the scanline render, memoised)."""
    from crosscheck import evaluate

    if frame is None and (_id(entry), cache) in _good_rows:
        return _good_rows[(_id(entry), cache)]

    scene = load_scene(scene_path(entry["scene"]))
    width, height = evaluate.image_size(scene, quick=True)
    row = evaluate.compare_one(
        scene, scene_name=entry["scene"], technique=entry["technique"],
        reference=entry["reference"], width=width, height=height, cache=cache, frame=frame,
        shadows=entry.get("shadows"),
    )  # fmt: skip
    if frame is None:
        _good_rows[(_id(entry), cache)] = row
    return row


# --- the table itself --------------------------------------------------------------------------


def test_table_covers_every_scene_technique_and_reference_once(mitsuba):
    from crosscheck import evaluate
    from crosscheck import to_mitsuba as tm

    expected, shadowed = set(), set()
    for path in evaluate.discover_scenes(ROOT / "scenes"):
        scene = load_scene(path)
        # same-mesh (exact-shadows on a scene with shadows), and true-surface unless a mesh file
        kinds = tm.reference_kinds(scene)
        for technique in evaluate.TECHNIQUES:
            for kind in kinds:
                expected.add((evaluate.scene_id(path), technique, kind, None))
        if tm.scene_shadows(scene) != "none":
            shadowed.add(evaluate.scene_id(path))
    keys = [(e["scene"], e["technique"], e["reference"], e.get("shadows")) for e in _thresholds]
    assert len(keys) == len(set(keys)), "duplicate entries"
    own = {k for k in keys if k[3] is None}
    assert own == expected, f"missing: {sorted(expected - own)}; extra: {sorted(own - expected)}"
    # the shadow-map entries: scenes with shadows, against exact shadow rays
    maps = set(keys) - own
    assert maps and all(s in shadowed and r == "exact-shadows" and sh == "map" for s, _, r, sh in maps), sorted(maps)


@pytest.mark.parametrize("entry", _thresholds, ids=_id)
def test_entry_is_complete_with_a_one_line_reason(entry):
    for key in BOUNDS:
        assert isinstance(entry.get(key), int | float), key
    reason = entry.get("reason", "")
    assert reason.strip() and "\n" not in reason and len(reason) <= 120


# --- the thresholds hold -----------------------------------------------------------------------


@pytest.mark.parametrize("entry", _thresholds, ids=_id)
def test_scanline_meets_its_threshold(mitsuba, ref_cache, entry, tmp_path):
    row = measure(entry, ref_cache)
    assert row.noise_floor.get("deterministic") is True  # the tolerance model assumes it
    broken = violations(row, entry)
    if broken:
        folder = Path(os.environ.get("CROSSCHECK_EVIDENCE", tmp_path))
        paths = write_evidence(row, entry, folder)
        pytest.fail(
            f"{_id(entry)}: "
            + "; ".join(broken)
            + " ("
            + entry["reason"]
            + "). Evidence: "
            + ", ".join(str(p) for p in paths),
            pytrace=False,
        )


# --- the thresholds catch real faults ----------------------------------------------------------


def _applies(entry: dict, fault: str) -> bool:
    """Whether the fault changes the entry's render at all (else it is no test of it)."""
    if fault == "no-specular":
        scene = load_scene(scene_path(entry["scene"]))
        return any(np.any(o.material.ks > 0) for o in scene.objects)
    # flat shading reads the face normals (which also decide culling), not the corner normals
    return entry["technique"] != "flat"


def _groups() -> dict[tuple[str, str, str | None], list[dict]]:
    """Threshold entries grouped by (scene, technique, shadows): what CI checks one render against."""
    out: dict[tuple[str, str, str | None], list[dict]] = {}
    for entry in _thresholds:
        out.setdefault((entry["scene"], entry["technique"], entry.get("shadows")), []).append(entry)
    return out


FAULT_CASES = [
    pytest.param(entries, fault, id=f"{scene}:{technique}:{fault}" + (f":{shadows}" if shadows else ""))
    for (scene, technique, shadows), entries in _groups().items()
    for fault in ("no-specular", "flipped-normals")
    if _applies(entries[0], fault)
]


def _broken_frame(entry: dict, fault: str):
    """The scanline render of the entry's scene with a fault injected."""
    import scanline
    from crosscheck import evaluate
    from scanline.prepare import prepare_scene

    scene = load_scene(scene_path(entry["scene"]))
    width, height = evaluate.image_size(scene, quick=True)
    options = scanline.RenderOptions(
        width_px=width, height_px=height, shading=entry["technique"], shadows=entry.get("shadows"), aovs=("object",)
    )
    if fault == "no-specular":
        dark = tuple(
            dataclasses.replace(o, material=dataclasses.replace(o.material, ks=np.zeros(3))) for o in scene.objects
        )
        return scanline.render(dataclasses.replace(scene, objects=dark), options)
    if fault == "flipped-normals":
        prepared = prepare_scene(scene, shading=entry["technique"])
        flipped = dataclasses.replace(prepared, n_corner_world=-prepared.n_corner_world)
        return scanline.render(scene, options, prepared=flipped)
    raise ValueError(fault)


def test_every_scene_is_checked_against_both_faults():
    faults = {fault for _, fault in (case.values for case in FAULT_CASES)}
    assert faults == {"no-specular", "flipped-normals"}
    assert {entries[0]["scene"] for entries, _ in (c.values for c in FAULT_CASES)} == {e["scene"] for e in _thresholds}


#: A fault must be caught where it is a larger error than the most precise comparison's own:
#: its PSNR (broken render against the good one) at least this many dB below that comparison's.
DETECTABLE_MARGIN_DB = 3.0


@pytest.mark.parametrize(("entries", "fault"), FAULT_CASES)
def test_thresholds_reject_a_broken_render(mitsuba, ref_cache, entries, fault):
    """The broken render of a scene and technique breaks at least one of its thresholds.

    Where the fault is smaller than the technique's own error against every reference (flat
    or Gouraud missing a highlight that they barely render anyway), no image metric can tell
    it from the technique; such a case is skipped with its numbers.
    """
    from crosscheck import metrics

    good = [measure(entry, ref_cache) for entry in entries]
    frame = _broken_frame(entries[0], fault)
    visibility = metrics.compare(frame.rgb, good[0].images["scanline"]).psnr_db
    best = max(row.psnr_db for row in good)
    if visibility > best - DETECTABLE_MARGIN_DB:
        pytest.skip(
            f"{entries[0]['scene']} {entries[0]['technique']}: {fault} changes the image by "
            f"{visibility:.1f} dB PSNR, less than the technique's "
            f"own error ({best:.1f} dB against the closest reference): undetectable by design"
        )
    caught, missed = [], []
    for entry in entries:
        row = measure(entry, ref_cache, frame=frame)
        found = violations(row, entry)
        (caught if found else missed).append(f"{entry['reference']}: " + ("; ".join(found) or
                                             f"PSNR {row.psnr_db:.2f} passes"))  # fmt: skip
    assert caught, f"{fault} passed every threshold: " + ", ".join(missed)
