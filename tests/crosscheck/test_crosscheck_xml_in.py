"""XML in against Mitsuba itself: the scanline render of a Mitsuba XML scene and Mitsuba's own
``direct`` integrator on the very same file.

The scenes (``tests/mitsuba_scenes.py``, ``AGREEMENT_SCENES``) use only what the thesis model
maps: point, spot and directional lights and a ``constant`` sky; ``diffuse``, ``plastic``,
``roughplastic`` and a ``twosided`` diffuse; shapes ``sphere``, ``cube``, ``rectangle``,
``disk``, ``cylinder`` and meshes in PLY (written by Mitsuba), OBJ and serialized;
perspective (every ``fov_axis`` kind but diagonal) and orthographic sensors. Those with one
direct light have one centre ray per pixel (``stratified``, one sample, no jitter, ``box``
filter), so Mitsuba's render is deterministic: its noise floor, Mitsuba against itself at
another seed, is infinite PSNR (checked, not assumed). The noisy cases (:data:`NOISY`: the
sky of ``constant-sphere``, and Mitsuba's Cornell box, ``mi.cornell_box()`` written as XML
with the ``direct`` integrator, whose area light and shadows map only approximately) take
256 samples spread over each pixel; they are scored inside the silhouettes (:func:`interior`:
the one-pixel band where those samples blend both sides is left out), with Mitsuba's floor
measured on the same pixels. The gap that remains is the model mapping
(``docs/mitsuba-xml.md``): the tessellated silhouettes of analytic shapes, plastic's Fresnel
factors taken at normal incidence, Blinn lobes for microfacet ones, the Warn cone half-way
across the spot's linear ramp, and for the Cornell box the shadows.

Tolerance model: PSNR of the sRGB-encoded, clipped images (LDR), whole image (inside the
silhouettes for the noisy cases), at least the floor in :data:`THRESHOLDS`, and the mean of
the linear images within a relative tolerance. Measured with
``.venv/bin/python -m tests.crosscheck.test_crosscheck_xml_in`` (it prints this table;
llvm_ad_rgb, Mitsuba 3.9.1, 2026-12-16); each floor sits 1 dB or so under the measurement:

==================  =====  ======  ======  =======  =======  ========  ==========================
case                PSNR   inside  floor   inside   max |d|  ours/ref  what is left
                    (dB)   (dB)    (dB)    (dB)     (LDR)    (mean)
==================  =====  ======  ======  =======  =======  ========  ==========================
diffuse-point       53.07  73.67   inf     inf      0.239    0.9993    silhouettes (64 x 32
                                                                       sphere, PLY mesh)
plastic-point       39.96  46.69   inf     inf      0.137    1.043     Fresnel off normal
                                                                       incidence, Blinn lobes
spot-wall           22.15  21.98   inf     inf      0.344    0.999     the ramp 14-18 deg drawn
                                                                       as a cone at 16
spot-wall beam=18   47.19  57.94   inf     inf      0.244    1.002     silhouettes
directional-ortho   41.22  44.20   inf     inf      0.093    1.022     rough plastic off normal
                                                                       incidence; tube edges
constant-sphere     31.54  49.58   45.1    46.6     0.311    0.9987    Mitsuba's noise (below
                                                                       its own floor)
cornell-box         21.15  25.47   46.9    47.4     1.000    0.928     shadows (not drawn), the
                                                                       area light as 16 points
exported-spheres    37.81  37.72   inf     inf      0.338    0.960     the PLY files' normals
                                                                       (not read: flat facets),
exported-cylinder-  32.56  32.45   inf     inf      0.304    0.993     blendbsdf's mixed lobes
point                                                                  as one Blinn lobe
==================  =====  ======  ======  =======  =======  ========  ==========================

(max |d|: the largest difference of one pixel's channel; the means are of the linear images.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.mitsuba_scenes import AGREEMENT_SCENES, dict_to_xml, write_agreement_scene

ROOT = Path(__file__).resolve().parents[2]

#: (scene, $parameters): the cases, each scene as written, the spot's hard-edged variant, and
#: Mitsuba's Cornell box (its area light, 16 point lights here, and the shadows the scanline
#: renderer does not draw)
CASES = [(name, {}) for name in AGREEMENT_SCENES] + [("spot-wall", {"beam": "18"}), ("cornell-box", {})]
#: and scenes of the project written by the XML export with built-in plugins only
#: (``crosscheck export --builtin``: blendbsdf, srgb colours, inverse-square lights, ambient as a
#: never-sampled area emitter), read back here: what Mitsuba renders of the file, not the
#: original scene (the export's own approximations are measured by its tests)
EXPORTED = {
    "exported-spheres": "scenes/thesis/spheres.toml",
    "exported-cylinder-point": "scenes/thesis/cylinder-point.toml",
}
CASES += [(name, {}) for name in EXPORTED]
EXPORT_SIDE_PX = 160
NOISY = ("constant-sphere", "cornell-box")  # Mitsuba samples their sky or area light
NOISY_SPP = 256  # the Cornell box's samples per pixel; the floor of both (Mitsuba against itself) is measured

#: Lowest accepted PSNR (LDR, dB) and relative tolerance of the mean linear value, per case
THRESHOLDS = {
    "diffuse-point": (52.0, 0.01),
    "plastic-point": (39.0, 0.06),
    "spot-wall": (21.0, 0.02),
    "spot-wall beam=18": (46.0, 0.01),
    "directional-ortho": (40.0, 0.04),
    "constant-sphere": (48.0, 0.01),
    "cornell-box": (24.5, 0.10),
    "exported-spheres": (36.5, 0.06),
    "exported-cylinder-point": (31.5, 0.02),
}


def case_id(name: str, parameters: dict) -> str:
    return " ".join([name, *(f"{k}={v}" for k, v in parameters.items())])


def measure(mi, folder: Path, name: str, parameters: dict) -> dict:
    """Render one case both ways; the metrics and the images (linear RGB)."""
    from crosscheck.metrics import psnr
    from scanline.image_io import linear_to_srgb
    from scanline.mitsuba_xml import load_xml_scene
    from scanline.pipeline import RenderOptions, render

    spp = NOISY_SPP if name in NOISY else 1
    if name == "cornell-box":
        path = cornell_box_xml(mi, folder)
    elif name in EXPORTED:
        path = exported_xml(folder, EXPORTED[name])
    else:
        path = write_agreement_scene(folder, name)
    frame = render(load_xml_scene(path, parameters=parameters), RenderOptions(aovs=("object",)))
    ours = frame.rgb.astype(np.float64)
    scene = mi.load_file(str(path), **parameters)
    ref = np.array(mi.render(scene, spp=spp, seed=0), dtype=np.float64)[..., :3]
    again = np.array(mi.render(scene, spp=spp, seed=7), dtype=np.float64)[..., :3]

    def ldr(x):
        return np.clip(linear_to_srgb(np.clip(x, 0.0, None)), 0.0, 1.0)

    inside = interior(frame.aovs["object"])
    return {
        "psnr": psnr(ldr(ours), ldr(ref), data_range=1.0),
        "psnr_inside": psnr(ldr(ours)[inside][None], ldr(ref)[inside][None], data_range=1.0),
        "floor": psnr(ldr(again), ldr(ref), data_range=1.0),
        "floor_inside": psnr(ldr(again)[inside][None], ldr(ref)[inside][None], data_range=1.0),
        "max": float(np.abs(ldr(ours) - ldr(ref)).max()),
        "mean_ours": float(ours.mean()),
        "mean_ref": float(ref.mean()),
        "ours": ours,
        "ref": ref,
    }


def interior(object_id: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels whose 8 neighbours show the same object (or background) as they do.

    The rest is the one-pixel band along silhouettes, where a reference that spreads its
    samples over the pixel (the noisy cases) blends the two sides and a centre sample does not.
    """
    padded = np.pad(object_id, 1, mode="edge")
    h, w = object_id.shape
    same = np.ones((h, w), dtype=bool)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            same &= padded[dy : dy + h, dx : dx + w] == object_id
    return same


def exported_xml(folder: Path, scene: str) -> Path:
    """The scene exported with built-in plugins, its film cut to ``EXPORT_SIDE_PX`` square."""
    import re

    from crosscheck.export import export_scene

    path = export_scene(ROOT / scene, folder / "export", plugin_set="builtin")["xml"]
    text = path.read_text()
    for key in ("width", "height"):
        text, count = re.subn(
            rf'<integer name="{key}" value="\d+"/>', f'<integer name="{key}" value="{EXPORT_SIDE_PX}"/>', text
        )
        assert count == 1, f"the exported film's {key}"
    path.write_text(text)
    return path


def cornell_box_xml(mi, folder: Path) -> Path:
    """``mi.cornell_box()`` at 64 x 64 with the ``direct`` integrator and a box filter, as XML."""
    cbox = mi.cornell_box()
    cbox["integrator"] = {"type": "direct"}
    cbox["sensor"]["film"].update(width=64, height=64, rfilter={"type": "box"})
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "cornell-box.xml"
    path.write_text(dict_to_xml(cbox))
    return path


def _write_evidence(folder: Path, m: dict) -> list[Path]:
    from scanline.frame import Frame
    from scanline.image_io import write_image

    out = []
    for key, image in (("ours", m["ours"]), ("ref", m["ref"]), ("diff", np.abs(m["ours"] - m["ref"]))):
        out.append(write_image(folder / f"{key}.exr", Frame(rgb=image.astype(np.float32))))
    return out


@pytest.mark.parametrize(("name", "parameters"), CASES, ids=[case_id(*c) for c in CASES])
def test_xml_scene_agrees_with_mitsuba_direct(mitsuba, tmp_path, name, parameters):
    m = measure(mitsuba, tmp_path, name, parameters)
    lowest, mean_tolerance = THRESHOLDS[case_id(name, parameters)]
    score = m["psnr_inside"] if name in NOISY else m["psnr"]
    if name in NOISY:
        floor = m["floor_inside"]
        assert floor >= 40.0, f"Mitsuba's own noise floor {floor:.1f} dB inside the silhouettes: too noisy to compare"
    else:
        assert m["floor"] == float("inf"), "Mitsuba's centre-ray render should not depend on the seed"
    ok = score >= lowest and abs(m["mean_ours"] / m["mean_ref"] - 1.0) <= mean_tolerance
    if not ok:
        paths = _write_evidence(tmp_path, m)
        pytest.fail(
            f"{case_id(name, parameters)}: PSNR {score:.2f} dB (floor {lowest}), mean {m['mean_ours']:.5f} "
            f"against Mitsuba's {m['mean_ref']:.5f} (tolerance {mean_tolerance:.0%}); evidence: "
            + ", ".join(map(str, paths))
        )


def main() -> int:
    """Print the measurements the thresholds come from (the command in the module docstring)."""
    import tempfile

    import crosscheck.plugins as plugins

    plugins.register()
    print(
        f"{'case':22s} {'PSNR LDR dB':>11s} {'inside':>7s} {'floor':>6s} {'inside':>7s} {'max |d| LDR':>11s} "
        f"{'mean ours':>10s} {'mean ref':>10s}"
    )
    with tempfile.TemporaryDirectory() as folder:
        for name, parameters in CASES:
            m = measure(plugins.mi, Path(folder) / case_id(name, parameters).replace(" ", "_"), name, parameters)
            print(
                f"{case_id(name, parameters):22s} {m['psnr']:11.2f} {m['psnr_inside']:7.2f} {m['floor']:6.1f} {m['floor_inside']:7.1f} "
                f"{m['max']:11.3f} "
                f"{m['mean_ours']:10.5f} {m['mean_ref']:10.5f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
