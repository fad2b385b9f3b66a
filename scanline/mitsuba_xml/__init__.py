"""Mitsuba 3 XML scenes, read as thesis scenes: preview a Mitsuba scene with the scanline renderer.

    >>> import scanline
    >>> scene = scanline.load_scene("cbox.xml")          # doctest: +SKIP
    >>> scene.load_warnings                              # doctest: +SKIP
    ("cbox.xml: line 7 <film type=\\"hdrfilm\\">: reconstruction filter 'gaussian' ...", ...)

:func:`load_xml_scene` is what :func:`scanline.scene.load_scene` calls for a file ending in
``.xml``. The modules, by job:

==============  ===========================================================================
``parse``       the XML as plugin nodes: includes, ``<default>`` and ``$name``, ``<ref>``,
                ``<transform>`` steps, line numbers for every message
``serialized``  Mitsuba's compressed ``.serialized`` mesh format (versions 3 and 4)
``mapping``     each plugin kind as the thesis model's camera, materials, objects, lights
==============  ===========================================================================

``docs/mitsuba-xml.md`` lists what is read and how each plugin maps, with every
approximation and its size. What cannot be mapped is one warning line each
(``Scene.load_warnings``, printed by the ``scanline`` command as ``scanline: warning: ...``);
what is malformed is one :class:`~scanline.errors.InputError` (exit status 2).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..errors import InputError
from ..scene.model import Scene
from .mapping import AREA_SAMPLES, SMOOTH_EXPONENT, SPHERE_TESSELLATION
from .parse import parse_file
from .serialized import read_serialized, write_serialized

__all__ = [
    "AREA_SAMPLES", "SMOOTH_EXPONENT", "SPHERE_TESSELLATION", "load_xml_scene", "read_serialized",
    "write_serialized",
]  # fmt: skip


def load_xml_scene(path: str | Path, *, parameters: dict[str, str] | None = None) -> Scene:
    """Read a Mitsuba 3 XML scene file as a :class:`~scanline.scene.Scene`.

    Parameters
    ----------
    path : str or Path
        The ``.xml`` file; mesh files and includes are resolved against the folder of the
        file that names them, then the ``<path>`` folders.
    parameters : dict of str to str, optional
        Values of ``$name`` (what ``mitsuba -D name=value`` passes); they win over the
        file's ``<default>`` elements.

    Returns
    -------
    Scene
        With ``load_warnings``: one line per element or property that could not be mapped.

    Raises
    ------
    InputError
        Malformed XML, an unknown plugin, a missing file, a bad transform or number, an include
        cycle: naming the file, the element with its line, and what was expected.
    """
    path = Path(path)
    from .mapping import scene_from_tree

    try:
        root, parser = parse_file(path, parameters=parameters)
        scene, warnings = scene_from_tree(root, search=parser.search, spectra=parser.spectra_approximated, source=path)
    except RecursionError:  # nesting within the limits of each file, multiplied by includes and refs
        raise InputError(path, "", "expected objects nested less deeply (through includes and refs)") from None
    return dataclasses.replace(scene, load_warnings=warnings)
