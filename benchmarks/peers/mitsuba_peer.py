"""Peer renderer: Mitsuba 3 (``llvm_ad_rgb``, CPU) on our scenes, timed at several spp.

The scene is converted by the crosscheck harness, not here: :func:`crosscheck.to_mitsuba.
scene_dict` gives the Mitsuba scene whose plugins (``thesis_bsdf``, ``thesis_light``,
``thesis_direct``) evaluate the thesis' illumination model, on the same polygons and corner
normals as the scanline renderer (``reference="same-mesh"``) or on the true surfaces
(``"true-surface"``). This module only loads that scene once (setup) and times
``mi.render`` at each sample count (per frame), so the benchmark measures what a ray tracer
pays for the same local model: one ray cast and one shading evaluation per sample.

Sampler: the converter's ``stratified`` sampler. Without jitter (the converter's default) the
``spp = m^2`` samples sit at the centres of an ``m x m`` grid of sub-pixel strata, which is
CONVENTIONS' subpixel grid; with ``jitter=True`` each sample is jittered inside its stratum
(seeded), the usual Monte Carlo estimate of the box-filtered pixel. The choice is recorded.

Per frame: ``mi.render`` and the copy of its tensor into a NumPy ``(H, W, 3)`` float32 array
(Dr.Jit evaluates lazily: the copy is what waits for the kernel). Setup: the conversion,
``mi.load_dict`` (Embree's BVH) and, per sample count, the first render (Dr.Jit traces and
compiles the kernel, or takes it from its disk cache). Threads: Dr.Jit's pool
(``drjit.thread_count()``, every core by default), recorded.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.peers import PeerUnavailable
from benchmarks.peers.timing import FrameTimes, lap, peer_parser, run_command_line, time_repeated
from crosscheck.environment import machine_info

SPP_LEVELS = (1, 4, 16, 64)


def load_mitsuba():
    """The ``mitsuba`` module on ``llvm_ad_rgb`` with crosscheck's thesis plugins registered.

    Raises
    ------
    PeerUnavailable
        When Mitsuba is not installed or its LLVM variant cannot start (no libLLVM).
    """
    try:
        from crosscheck import to_mitsuba
    except ImportError as error:
        raise PeerUnavailable(f"Mitsuba or the crosscheck converter is missing ({error})") from None
    try:
        return to_mitsuba.mi()  # sets llvm_ad_rgb and registers the thesis plugins
    except Exception as error:  # Dr.Jit reports a missing LLVM in several ways
        raise PeerUnavailable(f"Mitsuba's llvm_ad_rgb variant cannot start ({error})") from None


class MitsubaPeer:
    """A scene loaded into Mitsuba 3 once, rendered at any sample count.

    Parameters
    ----------
    scene : scanline.scene.Scene, dict or mitsuba.Scene
        Our scene (converted by :func:`crosscheck.to_mitsuba.scene_dict`), a ready Mitsuba
        scene dict (loaded with ``mi.load_dict``) or a loaded ``mi.Scene``.
    width, height : int or None
        Image size (our scene only; None keeps the camera's).
    shading : {"flat", "gouraud", "phong"} or None
        Technique override given to the converter (``same-mesh``: decides the normals).
    reference : {"same-mesh", "true-surface"}
        Which geometry the converter builds (see :mod:`crosscheck.to_mitsuba`).
    jitter : bool
        Jitter the stratified samples inside their strata (our scene or a dict only).
    threads : int or None
        Dr.Jit's thread pool size (None keeps it: every core).
    """

    def __init__(
        self,
        scene,
        width: int | None = None,
        height: int | None = None,
        *,
        shading: str | None = None,
        reference: str = "same-mesh",
        jitter: bool = False,
        threads: int | None = None,
    ) -> None:
        self._mi = load_mitsuba()
        import drjit as dr

        from crosscheck import to_mitsuba

        if threads is not None:
            dr.set_thread_count(int(threads))
        self.reference = reference
        self.shading = shading
        self.jitter = jitter
        setup: dict[str, float] = {}
        clock = time.perf_counter()
        if isinstance(scene, self._mi.Scene):
            self.scene = scene
            self.jitter = None  # unknown: the sampler is whatever the scene was built with
        else:
            if isinstance(scene, dict):
                scene_dict = dict(scene)
            else:
                scene_dict = to_mitsuba.scene_dict(
                    scene, reference=reference, shading=shading, width_px=width, height_px=height
                )
            setup["convert_s"], clock = lap(clock)
            sampler = scene_dict["sensor"].get("sampler")
            if isinstance(sampler, dict) and sampler.get("type") == "stratified":
                scene_dict["sensor"] = {
                    **scene_dict["sensor"],
                    "sampler": {**sampler, "jitter": jitter},
                }
            self.scene = self._mi.load_dict(scene_dict)
            setup["load_s"], clock = lap(clock)
        self.setup_seconds = setup
        self.first_render_seconds: dict[int, float] = {}

    def render(self, spp: int, *, seed: int = 0) -> np.ndarray:
        """Render at ``spp`` samples per pixel.

        Returns
        -------
        rgb_linear : (H, W, 3) float32
            Linear RGB, row 0 at the top (Mitsuba's film order).
        """
        if spp not in self.first_render_seconds:
            start = time.perf_counter()
            image = self._render(spp, seed)
            self.first_render_seconds[spp] = time.perf_counter() - start
            return image
        return self._render(spp, seed)

    def _render(self, spp: int, seed: int) -> np.ndarray:
        image = self._mi.render(self.scene, spp=int(spp), seed=int(seed))
        return np.array(image, dtype=np.float32)[..., :3]

    def time_spp(self, spp: int, *, repeats: int = 5, warmup: int = 1) -> FrameTimes:
        """Per-frame time at ``spp``: render and copy into NumPy, a new seed every run."""
        seeds = iter(range(1, 1 + warmup + repeats))
        self.render(spp, seed=0)  # records the first (compiling) render
        return time_repeated(lambda: self._render(spp, next(seeds)), repeats=repeats, warmup=warmup)

    def info(self) -> dict:
        """What ran: versions, variant, threads, sampler and the setup times."""
        import drjit as dr

        return {
            "peer": "mitsuba",
            "mitsuba": self._mi.__version__,
            "drjit": dr.__version__,
            "variant": self._mi.variant(),
            "threads": dr.thread_count(),
            "reference": self.reference,
            "shading": self.shading or "scene",
            "sampler": "stratified",
            "jitter": self.jitter,
            "setup": dict(self.setup_seconds),
            "first_render_s": {str(k): v for k, v in sorted(self.first_render_seconds.items())},
        }


# --- command line: one measurement in its own process ------------------------------------------


def measure(
    scene_path: str | Path,
    *,
    spp_levels: tuple[int, ...] = SPP_LEVELS,
    repeats: int = 5,
    warmup: int = 1,
    image_dir: str | Path | None = None,
    **options,
) -> dict:
    """Load once, time every sample count and return one JSON-ready record.

    ``options`` are the keyword arguments of :class:`MitsubaPeer` (``width``, ``height``,
    ``shading``, ``reference``, ``jitter``, ``threads``). The record holds
    :meth:`MitsubaPeer.info`, ``frames`` (``{spp: FrameTimes.as_dict()}``) and ``machine``.
    With ``image_dir``, the image of each sample count (seed 0) is saved there as
    ``mitsuba_spp{N}.npy`` for the image comparisons.
    """
    from scanline.scene import load_scene

    peer = MitsubaPeer(load_scene(scene_path), **options)
    frames, images = {}, {}
    for spp in spp_levels:
        frames[str(spp)] = peer.time_spp(spp, repeats=repeats, warmup=warmup).as_dict()
        if image_dir is not None:
            path = Path(image_dir) / f"mitsuba_spp{spp}.npy"
            np.save(path, peer.render(spp, seed=0))
            images[str(spp)] = str(path)
    record = {**peer.info(), "scene": str(scene_path), "frames": frames, "machine": machine_info()}
    if images:
        record["images"] = images
    return record


def main(argv: list[str] | None = None) -> int:
    description = "Time one scene in Mitsuba 3 (llvm_ad_rgb) at several spp; print JSON."
    parser = peer_parser("mitsuba_peer", description, repeats=5, warmup=1)
    parser.add_argument("--spp", dest="spp_levels", type=int, nargs="+", default=list(SPP_LEVELS))
    parser.add_argument("--reference", choices=("same-mesh", "true-surface"), default="same-mesh")
    parser.add_argument("--jitter", action="store_true", help="jitter the stratified samples")
    parser.add_argument("--threads", type=int, help="Dr.Jit threads (default: every core)")
    parser.add_argument("--image-dir", help="save each spp's image here (.npy)")
    return run_command_line("mitsuba", parser, measure, argv)


if __name__ == "__main__":
    sys.exit(main())
