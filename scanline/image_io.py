"""Writing and reading images with OpenImageIO, atomically.

OpenEXR keeps linear float32 and the AOVs as named channels (``R G B``, ``depth.Z``,
``normal.X/Y/Z``, ``object.id``, ``face.id``); PNG gets the sRGB transfer curve, clipped to
[0, 1], 8 bits. Every file is written to a temporary file in the destination folder and
renamed into place, so an interrupted write never leaves a truncated image at the path.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import InputError
from .files import atomic_path

IMAGE_SUFFIXES = (".exr", ".png")


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer curve (IEC 61966-2-1) of linear values clipped to [0, 1]."""
    c = np.clip(linear, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


def srgb_to_linear(encoded: np.ndarray) -> np.ndarray:
    """Inverse of :func:`linear_to_srgb` on [0, 1]."""
    c = np.clip(encoded, 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, np.power((c + 0.055) / 1.055, 2.4))


def _channels(frame) -> tuple[np.ndarray, list[str]]:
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
        planes.append(aovs["object"].astype(np.float32))
        names.append("object.id")
    if "face" in aovs:
        planes.append(aovs["face"].astype(np.float32))
        names.append("face.id")
    if "coverage" in aovs:
        planes.append(aovs["coverage"].astype(np.float32))
        names.append("coverage.count")
    return np.stack(planes, axis=-1).astype(np.float32), names


def check_output_path(path: str | Path) -> Path:
    """Refuse an output path we cannot write, before any rendering is done."""
    path = Path(path)
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        raise InputError("<command line>", "output", f"expected a path ending in .exr or .png, got {str(path)!r}")
    if path.is_dir():
        raise InputError("<command line>", "output", f"expected a file path, got the folder {str(path)!r}")
    # the folder is created on writing; its nearest existing ancestor must be writable
    folder = path.absolute().parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        raise InputError("<command line>", "output", f"folder {str(folder)!r} is not writable")
    return path


def write_image(path: str | Path, frame) -> Path:
    """Write a :class:`~scanline.frame.Frame` (or an (H, W, 3) linear array) to EXR or PNG.

    EXR gets every AOV the frame carries as named channels; PNG gets sRGB-encoded RGB only.
    The file appears at ``path`` complete or not at all.
    """
    import OpenImageIO as oiio

    path = check_output_path(path)
    if isinstance(frame, np.ndarray):
        pixels, names = frame.astype(np.float32), ["R", "G", "B"]
    elif path.suffix.lower() == ".exr":
        pixels, names = _channels(frame)
    else:
        pixels, names = frame.rgb, ["R", "G", "B"]
    height, width = pixels.shape[:2]
    if path.suffix.lower() == ".exr":
        spec = oiio.ImageSpec(width, height, len(names), oiio.FLOAT)
        spec.channelnames = tuple(names)
        spec.attribute("compression", "zip")
        data = np.ascontiguousarray(pixels, dtype=np.float32)
    else:
        spec = oiio.ImageSpec(width, height, 3, oiio.UINT8)
        encoded = linear_to_srgb(pixels[..., :3].astype(np.float64))
        data = np.ascontiguousarray(np.round(encoded * 255.0).astype(np.uint8))
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as temp:
        out = oiio.ImageOutput.create(str(temp))
        if out is None or not out.open(str(temp), spec):
            raise OSError(f"cannot write {path}: {oiio.geterror()}")
        ok = out.write_image(data)
        out.close()
        if not ok:
            raise OSError(f"cannot write {path}: {oiio.geterror()}")
    return path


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
