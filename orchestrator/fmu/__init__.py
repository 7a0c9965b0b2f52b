"""A small, safe layer over FMPy: read a description once, open the right kind of participant, step it.

:func:`describe_fmu` reads and checks a model description (one line that says which FMU and why when
it is unusable: missing file, not a zip, a hostile or corrupt archive, FMI 1.0, no binary for this
platform); :func:`open_fmu` picks the participant class from it:

============  ==================  =========================================================
FMI version   interface           class
============  ==================  =========================================================
2.0           Co-Simulation       :class:`Fmu` (this module)
2.0           Model Exchange      :class:`orchestrator.fmu.model_exchange.Fmu2ModelExchange`
3.0           Co-Simulation       :class:`orchestrator.fmu.fmi3.Fmu3CoSimulation`
3.0           Model Exchange      :class:`orchestrator.fmu.fmi3.Fmu3ModelExchange`
============  ==================  =========================================================

All four look alike to the master (``instantiate``, ``set``, ``real_getter``, ``do_step``, the FMU
state functions, ``reset``, ``close``, ...).  A Model Exchange participant is integrated by us between
communication points (:mod:`orchestrator.fmu.solvers`).  What the master needs and FMPy leaves to the
caller:

* variables by name (unknown names fail with the closest matches), in FMI 2 terms for every version
  (an FMI 3 scalar ``Float64`` is ``Real``, ``Int32`` is ``Integer``; see :func:`describe_fmu`);
* the FMU's log collected per instance, so an error status is reported with the FMU's own reason;
* a fatal status is remembered and ``close`` then neither terminates nor frees the instance (freeing a
  PythonFMU instance after fmi2Fatal crashes the host: ``docs/design.md``, trap F6);
* a fast path for the master loop (``real_getter``, ``real_setter``) with preallocated ctypes buffers.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import FmuError
from .base import FmuParticipant
from .description import CS, ME, FmuDescription, describe_fmu, inspect_fmu, read_description
from .fmi2 import Fmi2Participant, Fmu

if TYPE_CHECKING:
    from .archive import ArchiveLimits
    from .solvers import SolverOptions

__all__ = ["CS", "ME", "Fmi2Participant", "Fmu", "FmuDescription", "FmuError", "FmuParticipant", "describe_fmu",
           "inspect_fmu", "open_fmu", "read_description"]


def open_fmu(path: str | Path, name: str | None = None, echo: Callable[[str], None] | None = None,
             description: FmuDescription | None = None, solver: SolverOptions | None = None,
             interface: str = "auto", limits: ArchiveLimits | None = None) -> FmuParticipant:
    """The participant for one FMU: FMI 2.0 or 3.0, co-simulation or Model Exchange.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    name : str, optional
        Instance name (default: the file stem); used in every message.
    echo : callable, optional
        Called with each log line of the FMU (default: collected only).
    description : FmuDescription, optional
        The FMU's description if already read (:func:`describe_fmu`); read here otherwise.
    solver : SolverOptions, optional
        How a Model Exchange participant is integrated (default: CVode, rtol 1e-8).
    interface : {"auto", "CoSimulation", "ModelExchange"}
        ``auto``: Model Exchange when the FMU has only that interface, or has both and ``solver`` is
        given (so that a solver option is never silently ignored); co-simulation otherwise.
    limits : ArchiveLimits, optional
        Size limits for reading and extracting the file (default: from the environment).

    Returns
    -------
    FmuParticipant
        :class:`Fmu`, :class:`~orchestrator.fmu.model_exchange.Fmu2ModelExchange`,
        :class:`~orchestrator.fmu.fmi3.Fmu3CoSimulation` or :class:`~orchestrator.fmu.fmi3.Fmu3ModelExchange`,
        extracted and loaded, not yet instantiated.
    """
    desc = description if description is not None else describe_fmu(path, limits)
    clocks = [n for n, v in desc.variables.items() if getattr(v, "fmi3_type", v.type) == "Clock"]
    if clocks:
        raise FmuError(f"{path}: declares the Clock variable(s) {', '.join(clocks[:3])}; FMI 3 clocks (Event Mode, "
                       "Scheduled Execution) are not supported")
    if interface == "auto":
        chosen = ME if ME in desc.interfaces and (CS not in desc.interfaces or solver is not None) else CS
    elif interface in (CS, ME):
        if interface not in desc.interfaces:
            raise FmuError(f"{path}: no {interface} interface with a {desc.platform_dir} binary "
                           f"(it has: {', '.join(desc.interfaces)})")
        chosen = interface
    else:
        raise FmuError(f"interface must be auto, {CS} or {ME}, not {interface!r}")
    if desc.fmi_version == "3.0":
        from .fmi3 import Fmu3CoSimulation, Fmu3ModelExchange

        if chosen == CS:
            return Fmu3CoSimulation(path, name=name, echo=echo, description=desc, limits=limits)
        return Fmu3ModelExchange(path, name=name, echo=echo, description=desc, solver=solver, limits=limits)
    if chosen == CS:
        return Fmu(path, name=name, echo=echo, description=desc, limits=limits)
    from .model_exchange import Fmu2ModelExchange

    return Fmu2ModelExchange(path, name=name, echo=echo, description=desc, solver=solver, limits=limits)
