"""Peer renderers for the benchmark suite (issue 4), each timed in a process of its own.

=================  =================================================  ==========================
module             what                                               image comparable with ours
=================  =================================================  ==========================
``llvmpipe``       OpenGL on Mesa's llvmpipe (moderngl, headless       yes: CONVENTIONS' model in
                   EGL); flat/Gouraud/Phong, optional 4x MSAA           its shaders, linear float
``llvmpipe_shadows`` the same with two-pass shadow maps (depth from  yes: Phong, the same map
                   each light, then a ``sampler2DShadow`` lookup)      faces; the shadows suite
``mitsuba_peer``   Mitsuba 3 ``llvm_ad_rgb`` on crosscheck's            yes: crosscheck's plugins
                   converted scene, at 1, 4, 16, 64 spp                 of the thesis model
``pyrender_peer``  pyrender offscreen (headless EGL)                   no: its own PBR model,
                                                                        8-bit gamma; timing only
=================  =================================================  ==========================

Each module has a class (``LlvmpipeRenderer``, ``MitsubaPeer``, ``PyrenderRenderer``) that does
its one-time setup on construction and times frames with ``time_frames`` / ``time_spp``, a
``measure(...)`` function returning one JSON-ready record, and a command line
(``python -m benchmarks.peers.llvmpipe SCENE --width 400 --height 400 --shading phong``)
printing that record. :func:`run_peer` runs a command line in a fresh process, so that each
peer's threads, JIT and GL state never share a process with ours or another peer's.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

PEERS = ("llvmpipe", "llvmpipe_shadows", "mitsuba_peer", "pyrender_peer")
ROOT = Path(__file__).resolve().parents[2]  # the repository: benchmarks/ is not installed


class PeerUnavailable(RuntimeError):
    """The peer's package, context or backend is missing on this machine (not a bug)."""


class PeerFailed(RuntimeError):
    """A peer's process ended without a record: ``returncode`` 2 a bad scene, 3 no peer here."""

    def __init__(self, message: str, returncode: int) -> None:
        super().__init__(message)
        self.returncode = returncode


def run_peer(peer: str, *args: str, timeout_s: float = 600.0) -> dict:
    """Run ``python -m benchmarks.peers.<peer> ARGS`` in a new process; return its record.

    Parameters
    ----------
    peer : {"llvmpipe", "mitsuba_peer", "pyrender_peer"}
    *args : str
        The command line of that peer (``--help`` lists them), e.g.
        ``"scenes/thesis/timing-sphere.toml", "--shading", "phong", "--msaa", "4"``.

    Raises
    ------
    PeerFailed
        When the process fails (exit status 3: the peer cannot run on this machine, with
        the reason on the message).
    """
    if peer not in PEERS:
        raise ValueError(f"expected a peer in {PEERS}, got {peer!r}")
    done = subprocess.run(
        [sys.executable, "-m", f"benchmarks.peers.{peer}", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
    if done.returncode != 0:
        reason = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else "no message"
        raise PeerFailed(f"{peer} exited with {done.returncode}: {reason}", done.returncode)
    return json.loads(done.stdout)
