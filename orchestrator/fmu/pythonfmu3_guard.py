"""A guard for Model Exchange FMUs built by PythonFMU3, whose binary crashes the host when the model raises
(docs/design.md, trap F21).

PythonFMU3 (0.3.4) runs the FMU's Python class in the importing process.  When the class's
``get_continuous_state_derivatives`` raises, its binary prints the traceback (``PyErr_Print``, which
also clears the error), then finds no error to report and reads the derivatives from the NULL result:
a segmentation fault of the host, with nothing written (``pythonfmu-export/src/pythonfmu/
PySlaveInstance.cpp``, ``GetContinuousStateDerivatives``).  The other calls report an exception as an
error status, as they should.

:func:`guard_instance` wraps that one method of the FMU's slave class in this process (the class is
found through the module the binary imported, named in ``resources/slavemodule.txt``): an exception
becomes NaN derivatives plus a recorded message, so the integrator stops at once
(:class:`~orchestrator.fmu.solvers.NonFiniteModel`) and the participant reports the FMU's own error in one
line, with the rows up to then kept.
"""

from __future__ import annotations

import functools
import math
import sys
from pathlib import Path
from typing import Any

#: the method whose exception PythonFMU3's binary does not survive
METHOD = "get_continuous_state_derivatives"
#: what a guarded method raised last, by class (read and cleared by :func:`take_error`)
_RAISED: dict[type, str] = {}


def is_pythonfmu3(generation_tool: str | None) -> bool:
    """Whether a description's ``generationTool`` names PythonFMU3."""
    return "pythonfmu3" in (generation_tool or "").lower()


def guard_instance(unzipdir: Path, n_states: int) -> list[type]:
    """Guard the slave class(es) of the PythonFMU3 FMU extracted at ``unzipdir`` (once instantiated: its
    module is imported then); the classes guarded (none if the module is not found)."""
    try:
        name = (Path(unzipdir) / "resources" / "slavemodule.txt").read_text(encoding="utf-8").strip()
    except OSError:
        return []
    module = sys.modules.get(name)
    if module is None:
        return []
    guarded = []
    for obj in vars(module).values():
        if isinstance(obj, type) and METHOD in vars(obj):
            method = vars(obj)[METHOD]
            if not getattr(method, "_iqv_guarded", False):
                setattr(obj, METHOD, _guarded(obj, method, n_states))
            guarded.append(obj)
    return guarded


def _guarded(cls: type, method: Any, n_states: int) -> Any:
    @functools.wraps(method)
    def derivatives(self: Any) -> Any:
        try:
            return method(self)
        except Exception as exc:  # noqa: BLE001  (it must not reach PythonFMU3's binary)
            _RAISED[cls] = f"its {METHOD} raised {type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
            return [math.nan] * n_states

    derivatives._iqv_guarded = True  # type: ignore[attr-defined]
    return derivatives


def take_error(classes: list[type]) -> str:
    """What a guarded method of ``classes`` raised since the last call ('' if nothing); clears it."""
    for cls in classes:
        said = _RAISED.pop(cls, None)
        if said:
            return said
    return ""
