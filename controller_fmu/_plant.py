"""What controller_fmu uses of its sibling package plant_fmu: the one place that knows where it is.

Installed, ``plant_fmu`` is a top-level package; inside an FMU both packages are vendored under a
private root package (``iqvlib_<hash>.plant_fmu`` beside ``iqvlib_<hash>.controller_fmu``), and the
FMU must use its own copy, never an installed one.  So every module of controller_fmu imports these
names from here (``from ._plant import jit, saturate``) and this module finds the sibling package of
the copy it belongs to.

The names are resolved on first use (PEP 562 ``__getattr__``), each from its module of plant_fmu, so a
law that imports ``jit`` does not import :mod:`plant_fmu.slave_base` (and PythonFMU with it): only the
FMU wrappers ask for ``IqvSlave``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # what a type checker sees: the same names, from the installed package
    from plant_fmu.compiled import field_index, jit, kernel_constants  # noqa: F401
    from plant_fmu.kernels import saturate  # noqa: F401
    from plant_fmu.model import iqv_coefficients  # noqa: F401
    from plant_fmu.slave_base import INPUT, OUTPUT, PARAMETER, IqvSlave  # noqa: F401
    from plant_fmu.vehicles import (  # noqa: F401
        DRAG_NAMES,
        MODEL_PARAMETER_NAMES,
        PARAMETER_DESCRIPTIONS,
        PARAMETER_UNITS,
        ParameterError,
        load_vehicle,
        vehicle_from_dict,
    )

#: the package plant_fmu of this copy: ``plant_fmu`` installed, ``iqvlib_<hash>.plant_fmu`` in an FMU
PLANT_PACKAGE = ".".join((*__name__.split(".")[:-2], "plant_fmu"))

#: name -> the module of plant_fmu that defines it
SOURCES = {
    "field_index": "compiled", "jit": "compiled", "kernel_constants": "compiled",
    "saturate": "kernels",
    "iqv_coefficients": "model",
    "INPUT": "slave_base", "OUTPUT": "slave_base", "PARAMETER": "slave_base", "IqvSlave": "slave_base",
    "DRAG_NAMES": "vehicles", "MODEL_PARAMETER_NAMES": "vehicles", "PARAMETER_DESCRIPTIONS": "vehicles",
    "PARAMETER_UNITS": "vehicles", "ParameterError": "vehicles", "load_vehicle": "vehicles",
    "vehicle_from_dict": "vehicles",
}

__all__ = sorted(SOURCES)


def __getattr__(name: str) -> Any:
    if name not in SOURCES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r} (add it to SOURCES)")
    value = getattr(importlib.import_module(f"{PLANT_PACKAGE}.{SOURCES[name]}"), name)
    globals()[name] = value  # the next lookup is a plain global
    return value
