"""What a measurement ran on: the machine, and the versions of the crosscheck's software.

:func:`machine_info` is the one description of the machine that every timing of the project
records (the crosscheck report, ``benchmarks/``); it needs only the standard library, so it
imports without Mitsuba, NumPy or Numba. :func:`crosscheck_environment` adds the versions the
report depends on and the date.
"""

from __future__ import annotations

import datetime
import os
import platform


def machine_info() -> dict:
    """The machine the numbers were measured on.

    Returns
    -------
    dict
        ``cpu`` (model name, from ``/proc/cpuinfo`` where there is one), ``cpu_count`` (logical
        CPUs), ``cpus_usable`` (those this process may run on; None where unknown),
        ``platform``, ``python`` (version), ``load_average`` (the 1, 5 and 15 minute load
        averages: other work on the machine while measuring; None where unknown).
    """
    model = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": model,
        "cpu_count": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def crosscheck_environment() -> dict:
    """:func:`machine_info` with the versions of NumPy, Numba, Mitsuba and Dr.Jit, the Mitsuba
    variant and the date (UTC): the ``environment`` of the report's ``metrics.json``."""
    import drjit
    import mitsuba
    import numba
    import numpy

    from .plugins import VARIANT

    return {
        **machine_info(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "mitsuba": mitsuba.__version__,
        "drjit": drjit.__version__,
        "variant": VARIANT,
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
    }
