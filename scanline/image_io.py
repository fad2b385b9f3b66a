"""Writing and reading images with OpenImageIO, atomically.

OpenEXR keeps linear float32 and the AOVs as named channels (``R G B``, ``depth.Z``,
``normal.X/Y/Z``, ``object.id``, ``face.id``, ``coverage.count``); PNG gets the sRGB transfer
curve, clipped to [0, 1], 8 bits. Every file is written to a temporary file in the destination
folder and renamed into place, so an interrupted write never leaves a truncated image at the
path; a write that fails (a full disk, a folder that refuses files) raises one
:class:`InputError` naming the output path and the operating system's reason.

Memory: images are encoded and handed to OpenImageIO a block of :data:`BLOCK_PIXELS` pixels
at a time (whole scanlines), so writing adds a few tens of MiB to the frame, whatever its size;
an 8192 x 8192 frame is never copied whole. The 8-bit sRGB codes come from a table of the 255
float32 thresholds between codes (:func:`srgb8_thresholds`), computed from the float64 curve:
the codes are those of ``round(255 * linear_to_srgb(float64(x)))`` for every float32 ``x``,
at the cost of one binary search per value instead of a float64 power.
"""

from __future__ import annotations

import errno
import functools
import os
from pathlib import Path

import numpy as np

from .errors import InputError, os_reason
from .files import atomic_path

IMAGE_SUFFIXES = (".exr", ".png")
BLOCK_PIXELS = 2**20  # pixels encoded and written at a time (whole scanlines, a multiple of 16 rows)
PNG_END = b"\0\0\0\0IEND\xaeB`\x82"  # every PNG file ends with this empty IEND chunk


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer curve (IEC 61966-2-1) of linear values clipped to [0, 1]."""
    c = np.clip(linear, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


def srgb_to_linear(encoded: np.ndarray) -> np.ndarray:
    """Inverse of :func:`linear_to_srgb` on [0, 1]."""
    c = np.clip(encoded, 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, np.power((c + 0.055) / 1.055, 2.4))


@functools.cache
def srgb8_thresholds() -> np.ndarray:
    """(255,) float32: ``t[k - 1]`` is the smallest float32 whose 8-bit sRGB code is ``k`` or more.

    The code of a float32 ``x`` is ``round(255 * linear_to_srgb(float64(x)))``, monotone in
    ``x``; each threshold is found by bisection on the float32 bit patterns of [0, 1] (ordered
    as the values are), all 255 at once.
    """
    codes = np.arange(1, 256)
    lo = np.zeros(255, dtype=np.int64)  # bit pattern of 0.0: its code is 0 < k
    hi = np.full(255, np.float32(1.0).view(np.int32), dtype=np.int64)  # 1.0 has code 255 >= k
    while np.any(hi - lo > 1):
        mid = (lo + hi) // 2
        x = mid.astype(np.int32).view(np.float32).astype(np.float64)
        reached = np.round(linear_to_srgb(x) * 255.0) >= codes
        hi = np.where(reached, mid, hi)
        lo = np.where(reached, lo, mid)
    return hi.astype(np.int32).view(np.float32)


def encode_srgb8(linear: np.ndarray) -> np.ndarray:
    """8-bit sRGB codes of linear values: ``round(255 * linear_to_srgb(x))``, uint8, same shape.

    Values below 0 give 0 and above 1 give 255; NaN gives 0. Works on float32 without a
    float64 temporary (see the module docstring).
    """
    linear = np.asarray(linear, dtype=np.float32)
    codes = np.searchsorted(srgb8_thresholds(), linear, side="right").astype(np.uint8)
    codes[np.isnan(linear)] = 0
    return codes


def _channels(frame) -> tuple[list[np.ndarray], list[str]]:
    """The planes of an EXR, each (H, W), and their channel names; nothing is copied."""
    planes = [frame.rgb[..., 0], frame.rgb[..., 1], frame.rgb[..., 2]]
    names = ["R", "G", "B"]
    aovs = frame.aovs
    if "depth" in aovs:
        planes.append(aovs["depth"])
        names.append("depth.Z")
    if "normal" in aovs:
        planes += [aovs["normal"][..., k] for k in range(3)]
        names += ["normal.X", "normal.Y", "normal.Z"]
    if "object" in aovs:
        planes.append(aovs["object"])
        names.append("object.id")
    if "face" in aovs:
        planes.append(aovs["face"])
        names.append("face.id")
    if "coverage" in aovs:
        planes.append(aovs["coverage"])
        names.append("coverage.count")
    return planes, names


def check_output_path(path: str | Path) -> Path:
    """Refuse an output path we cannot write, before any rendering is done."""
    path = Path(path)
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        raise InputError("<command line>", "output", f"expected a path ending in .exr or .png, got {str(path)!r}")
    if path.is_dir():
        raise InputError("<command line>", "output", f"expected a file path, got the folder {str(path)!r}")
    # a missing folder is created on writing: its nearest existing ancestor must take files
    folder = path.absolute().parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(path, "", f"cannot write the image ({os.strerror(errno.ENOTDIR)}: {str(folder)!r})")
    if not os.access(folder, os.W_OK):
        raise InputError(path, "", f"cannot write the image ({os.strerror(errno.EACCES)}: {str(folder)!r})")
    return path


def write_image(path: str | Path, frame) -> Path:
    """Write a :class:`~scanline.frame.Frame` (or an (H, W, 3) linear array) to EXR or PNG.

    EXR gets every AOV the frame carries as named float32 channels; PNG gets sRGB-encoded RGB
    only. The file appears at ``path`` complete or not at all; a missing folder is created
    (the ``scanline`` command refuses one instead, unless given ``--mkdir``).

    Raises
    ------
    InputError
        The path cannot be written: a bad suffix, a folder, a full disk, no permission. The
        message names ``path`` (never the temporary file) and the operating system's reason.
    """
    import OpenImageIO as oiio

    path = check_output_path(path)
    exr = path.suffix.lower() == ".exr"
    if isinstance(frame, np.ndarray):
        planes, names = [frame[..., k] for k in range(3)], ["R", "G", "B"]
    elif exr:
        planes, names = _channels(frame)
    else:
        planes, names = [frame.rgb[..., k] for k in range(3)], ["R", "G", "B"]
    height, width = planes[0].shape
    spec = oiio.ImageSpec(width, height, len(names), oiio.FLOAT if exr else oiio.UINT8)
    if exr:
        spec.channelnames = tuple(names)
        spec.attribute("compression", "zip")
    rows = max(16, BLOCK_PIXELS // max(width, 1) // 16 * 16)  # whole EXR zip chunks of 16 scanlines
    block = np.empty((min(rows, height), width, len(names)), dtype=np.float32 if exr else np.uint8)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as temp:
            out = oiio.ImageOutput.create(str(temp))
            if out is None or not out.open(str(temp), spec):
                raise _write_error(path, temp, oiio.geterror())
            ok = True
            for y0 in range(0, height, rows):
                y1 = min(y0 + rows, height)
                part = block[: y1 - y0]
                for k, plane in enumerate(planes):  # one plane at a time: float32 (ids converted), or sRGB codes
                    part[..., k] = plane[y0:y1] if exr else encode_srgb8(plane[y0:y1])
                ok = ok and out.write_scanlines(y0, y1, 0, part)
                if not ok:
                    break
            message = out.geterror() if not ok else ""
            ok = out.close() and ok
            if not ok:
                raise _write_error(path, temp, message or oiio.geterror())
            if not exr and not _ends_with(temp, PNG_END):  # libpng's failed writes go unreported
                raise _write_error(path, temp, "the PNG file was cut short")
    except OSError as error:  # mkstemp, chmod, rename: the OS gives the reason
        raise InputError(path, "", f"cannot write the image ({os_reason(error) or error})") from None
    return path


def _ends_with(path: Path, tail: bytes) -> bool:
    with open(path, "rb") as stream:
        stream.seek(0, os.SEEK_END)
        if stream.tell() < len(tail):
            return False
        stream.seek(-len(tail), os.SEEK_END)
        return stream.read() == tail


def _write_error(path: Path, temp: Path, message: str) -> InputError:
    """The one line for an image library's failed write: the OS's reason if it can be found.

    OpenImageIO reports a full disk with an empty message and names the temporary file; the
    reason is found by asking the operating system (free space, then one more write to the
    temporary file), and the temporary file's name is replaced by the output's.
    """
    reason = ""
    try:
        stats = os.statvfs(temp.parent)
        if stats.f_bavail == 0 and os.geteuid() != 0 or stats.f_bfree == 0:
            reason = os.strerror(errno.ENOSPC)
        else:
            with open(temp, "ab") as stream:  # the write that failed, once more, unbuffered
                stream.write(b"\0" * 2**16)
                stream.flush()
                os.fsync(stream.fileno())
    except OSError as error:
        reason = os_reason(error)
    if not reason:
        text = " ".join(message.replace(str(temp), str(path)).split())
        reason = text or "the image library gave no reason"
    return InputError(path, "", f"cannot write the image ({reason})")


def read_image(path: str | Path) -> tuple[np.ndarray, list[str]]:
    """Read an image as float32 (H, W, C) and its channel names (PNG decoded to linear)."""
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise InputError(path, "", "image file not found")
    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise InputError(path, "", f"cannot read image ({oiio.geterror()})")
    spec = image.spec()
    pixels = image.read_image(oiio.FLOAT)
    names = list(spec.channelnames)
    image.close()
    if pixels is None:
        raise InputError(path, "", "cannot read image data")
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    if path.suffix.lower() == ".png":
        pixels = srgb_to_linear(pixels).astype(np.float32)
    return pixels, names
