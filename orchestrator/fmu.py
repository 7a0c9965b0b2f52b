"""A small, safe layer over FMPy: read a description once, open the right kind of participant, step it.

:func:`describe_fmu` reads and checks a model description (one line that says which FMU and why when
it is unusable: missing file, not a zip, a hostile or corrupt archive, FMI 1.0, no binary for this
platform); :func:`open_fmu` picks the participant class from it:

============  ==================  =========================================================
FMI version   interface           class
============  ==================  =========================================================
2.0           Co-Simulation       :class:`Fmu` (this module)
2.0           Model Exchange      :class:`orchestrator.fmu_me.Fmu2ModelExchange`
3.0           Co-Simulation       :class:`orchestrator.fmu3.Fmu3CoSimulation`
3.0           Model Exchange      :class:`orchestrator.fmu3.Fmu3ModelExchange`
============  ==================  =========================================================

All four look alike to the master (``instantiate``, ``set``, ``real_getter``, ``do_step``, the FMU
state functions, ``reset``, ``close``, ...).  A Model Exchange participant is integrated by us between
communication points (:mod:`orchestrator.fmu_solvers`).  What the master needs and FMPy leaves to the
caller:

* variables by name (unknown names fail with the closest matches), in FMI 2 terms for every version
  (an FMI 3 scalar ``Float64`` is ``Real``, ``Int32`` is ``Integer``; see :func:`describe_fmu`);
* the FMU's log collected per instance, so an error status is reported with the FMU's own reason;
* a fatal status is remembered and ``close`` then neither terminates nor frees the instance (freeing a
  PythonFMU instance after fmi2Fatal crashes the host: ``docs/design.md``, trap F6);
* a fast path for the master loop (``real_getter``, ``real_setter``) with preallocated ctypes buffers.
"""

from __future__ import annotations

import collections
import ctypes
import dataclasses
import io
import math
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fmpy import calloc, free, platform, platform_tuple, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Real,
    fmi2ValueReference,
)

from .errors import FmuError
from .fmu_archive import ArchiveLimits, FmuArchive, check_identifier, parse_description
from .fmu_base import INSTANCES, FmuParticipant, load_binary, register
from .identity import FmuIdentity, read_identity

if TYPE_CHECKING:
    from .fmu_solvers import SolverOptions

__all__ = ["Fmu", "FmuDescription", "FmuError", "FmuParticipant", "describe_fmu", "exit_process", "inspect_fmu",
           "open_fmu"]

CS, ME = "CoSimulation", "ModelExchange"
#: FMI 3 scalar types shown under their FMI 2 name (the master connects "Real" to "Real")
_FMI2_NAMES = {"Float64": "Real", "Int32": "Integer"}


@dataclasses.dataclass(frozen=True)
class FmuDescription:
    """An FMU's model description, read once.

    Attributes
    ----------
    path : Path
    md : fmpy.model_description.ModelDescription
        FMPy's description (FMI 3 types under their FMI 3 names).
    identity : FmuIdentity or None
        Ours (``iqv-build``), None for a third-party FMU.
    variables : dict
        Variables by name in FMI 2 terms: an FMI 3 scalar ``Float64`` has ``type == "Real"``, ``Int32``
        ``"Integer"`` (the FMI 3 name stays in ``fmi3_type``); other FMI 3 types and arrays keep theirs.
    fmi_version : str
        "2.0" or "3.0".
    interfaces : tuple of str
        The interfaces that have a binary for this platform ("CoSimulation", "ModelExchange").
    identifiers : dict
        modelIdentifier by interface.
    platform_dir : str
        Folder under ``binaries/`` for this platform ("linux64" for FMI 2, "x86_64-linux" for FMI 3).
    """

    path: Path
    md: Any
    identity: FmuIdentity | None
    variables: dict[str, Any]
    fmi_version: str = "2.0"
    interfaces: tuple[str, ...] = (CS,)
    identifiers: dict[str, str] = dataclasses.field(default_factory=dict)
    platform_dir: str = platform


def inspect_fmu(path: str | Path) -> Any:
    """Read and check an FMU's model description; returns FMPy's ``ModelDescription`` (see :func:`describe_fmu`)."""
    return describe_fmu(path).md


#: descriptions already read in this process, by (file, size, mtime, limits); read-only, at most 64
_DESCRIPTIONS: collections.OrderedDict[tuple[Any, ...], FmuDescription] = collections.OrderedDict()


def describe_fmu(path: str | Path, limits: ArchiveLimits | None = None) -> FmuDescription:
    """Read and check an FMU's model description once per file version in this process (see :func:`read_description`).

    A campaign worker plans thousands of cases on the same files: the description of an unchanged file
    (same path, size and modification time) is read once; the object is shared, so treat it as read-only.
    """
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return read_description(p, limits)
    limits = limits if limits is not None else ArchiveLimits.from_env()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns, limits)
    desc = _DESCRIPTIONS.get(key)
    if desc is None:
        desc = _DESCRIPTIONS[key] = read_description(p, limits)
        while len(_DESCRIPTIONS) > 64:
            _DESCRIPTIONS.popitem(last=False)
    else:
        _DESCRIPTIONS.move_to_end(key)
    return desc


def read_description(path: str | Path, limits: ArchiveLimits | None = None) -> FmuDescription:
    """Read and check an FMU's model description; raise :class:`FmuError` with one clear line.

    The archive's member names and sizes are checked first (:class:`orchestrator.fmu_archive.FmuArchive`),
    the description is parsed with a locked-down parser, every ``modelIdentifier`` must be a C
    identifier, and at least one declared interface must have a binary for this platform.
    """
    path = Path(path)
    archive = FmuArchive(path, limits)
    xml = archive.read_description()
    root = parse_description(path, xml)
    version = root.get("fmiVersion", "?")
    if version.startswith("1."):
        raise FmuError(f"{path}: FMI {version} FMU; only FMI 2.0 and 3.0 FMUs are supported")
    if not (version.startswith("2.") or version.startswith("3.")):
        raise FmuError(f"{path}: fmiVersion {version!r}; only FMI 2.0 and 3.0 FMUs are supported")
    fmi3 = version.startswith("3.")
    plat = platform_tuple if fmi3 else platform
    identifiers = {kind: check_identifier(path, el.get("modelIdentifier"), kind)
                   for kind in (CS, ME) if (el := root.find(kind)) is not None}
    if not identifiers:
        raise FmuError(f"{path}: neither a CoSimulation nor a ModelExchange interface in modelDescription.xml")
    usable = tuple(kind for kind, ident in identifiers.items() if f"binaries/{plat}/{ident}.so" in archive.names)
    if not usable:
        ident = next(iter(identifiers.values()))
        have = sorted({n.split("/")[1] for n in archive.names if n.startswith("binaries/") and n.count("/") >= 2})
        raise FmuError(f"{path}: no {plat} binary binaries/{plat}/{ident}.so "
                       f"(platforms in the FMU: {', '.join(have) or 'none'})")
    try:
        # FMPy parses exactly the bytes checked above (a one-member zip in memory)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as z:
            z.writestr("modelDescription.xml", xml)
        buf.seek(0)
        md = read_model_description(buf, validate=False)
    except Exception as exc:  # noqa: BLE001  (FMPy raises plain Exceptions)
        raise FmuError(f"{path}: invalid model description: {str(exc).splitlines()[0]}") from None
    variables = {v.name: (_fmi2_view(v) if fmi3 else v) for v in md.modelVariables}
    return FmuDescription(path, md, read_identity(root), variables, "3.0" if fmi3 else "2.0", usable,
                          identifiers, plat)


class Fmi3Variable:
    """An FMI 3 variable in FMI 2 terms: FMPy's variable with ``type`` "Real" for a scalar Float64 and
    "Integer" for a scalar Int32; ``fmi3_type`` is the FMI 3 name; every other attribute is FMPy's."""

    __slots__ = ("_v", "type", "fmi3_type")

    def __init__(self, v: Any) -> None:
        self._v, self.fmi3_type = v, v.type
        self.type = v.type if v.dimensions else _FMI2_NAMES.get(v.type, v.type)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._v, name)

    def __repr__(self) -> str:
        return f"Fmi3Variable({self._v!r}, type={self.type!r})"


def _fmi2_view(v: Any) -> Fmi3Variable:
    return Fmi3Variable(v)


def open_fmu(path: str | Path, name: str | None = None, echo: Callable[[str], None] | None = None,
             description: FmuDescription | None = None, solver: SolverOptions | None = None,
             interface: str = "auto", limits: ArchiveLimits | None = None) -> FmuParticipant:
    """The participant for one FMU: FMI 2.0 or 3.0, co-simulation or Model Exchange.

    Parameters
    ----------
    path, name, echo, description
        As for :class:`Fmu`.
    solver : SolverOptions, optional
        How a Model Exchange participant is integrated (default: CVode, rtol 1e-8).
    interface : {"auto", "CoSimulation", "ModelExchange"}
        ``auto``: Model Exchange when the FMU has only that interface, or has both and ``solver`` is
        given (so that a solver option is never silently ignored); co-simulation otherwise.
    limits : ArchiveLimits, optional
        Size limits for reading and extracting the file (default: from the environment).
    """
    desc = description if description is not None else describe_fmu(path, limits)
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
        from .fmu3 import Fmu3CoSimulation, Fmu3ModelExchange

        if chosen == CS:
            return Fmu3CoSimulation(path, name=name, echo=echo, description=desc, limits=limits)
        return Fmu3ModelExchange(path, name=name, echo=echo, description=desc, solver=solver, limits=limits)
    if chosen == CS:
        return Fmu(path, name=name, echo=echo, description=desc, limits=limits)
    from .fmu_me import Fmu2ModelExchange

    return Fmu2ModelExchange(path, name=name, echo=echo, description=desc, solver=solver, limits=limits)


# FMPy's native logger proxy (which formats printf-style messages) keeps ONE Python callback for
# the whole process, so every FMI 2 instance shares one callback structure and the dispatcher routes
# each message by its instance name (instance names are made unique per process).
def _dispatch(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    name = instance.decode("utf-8", "replace") if instance else ""
    text = message.decode("utf-8", "replace") if message else ""
    target = INSTANCES.get(name)
    if target is not None:
        target.on_log(status, text)


CALLBACKS = fmi2CallbackFunctions()
CALLBACKS.logger = fmi2CallbackLoggerTYPE(_dispatch)
CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
try:
    from fmpy.logging import addLoggerProxy

    addLoggerProxy(ctypes.byref(CALLBACKS))
except Exception:  # noqa: BLE001, S110  (without the proxy, messages arrive unformatted)
    pass


class Fmi2Participant(FmuParticipant):
    """The FMI 2.0 calls shared by co-simulation and Model Exchange: variables, state, free."""

    def _load(self, fmpy_class: type) -> None:
        try:
            self.name = register(self)
            self.slave = load_binary(fmpy_class, self.path, self._unzipdir, self.description.platform_dir,
                                     self.description.identifiers[self.interface], self.md.guid, self.name,
                                     f"FMI 2.0 {self.interface}")
        except BaseException:
            INSTANCES.pop(self.name, None)
            self._discard_extraction()
            raise

    def _call(self, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        self._refuse_if_fatal(what)
        try:
            return fn(*args)
        except FMICallException as exc:
            raise self._fail(what, exc) from None

    def _instantiate(self) -> None:
        try:
            self.slave.instantiate(callbacks=CALLBACKS, loggingOn=True)  # the kind follows FMPy's class
        except Exception as exc:  # noqa: BLE001  (FMPy raises plain Exception here)
            reason = self.last_error() or str(exc)
            raise FmuError(f"{self.name} ({self.path.name}): instantiation failed: {reason}") from None
        self.instantiated = True
        # the fast paths call the C functions directly (FMPy's argtypes, without its Python wrapper)
        self._component = self.slave.component

    def set(self, values: dict[str, float]) -> None:
        """Set variables by name (Real, Integer or Boolean)."""
        for name, value in values.items():
            v = self.variable(name)
            if v.type == "Real":
                self._call(f"fmi2SetReal({name})", self.slave.setReal, [v.valueReference], [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                ok = isinstance(value, (int, float)) and math.isfinite(value) and float(value) == int(value) \
                    and -2**31 <= int(value) < 2**31
                if not ok:
                    raise FmuError(f"{self.name}: {name} is a 32-bit Integer; got {value!r}")
                self._call(f"fmi2SetInteger({name})", self.slave.setInteger, [v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self._call(f"fmi2SetBoolean({name})", self.slave.setBoolean, [v.valueReference], [bool(value)])
            else:
                raise FmuError(f"{self.name}: cannot set {name} of type {v.type}")

    def get(self, names: Sequence[str]) -> list[float]:
        """Values of Real or Integer variables by name."""
        out = []
        for n in names:
            v = self.variable(n)
            if v.type == "Real":
                out.append(self._call(f"fmi2GetReal({n})", self.slave.getReal, [v.valueReference])[0])
            else:
                out.append(float(self._call(f"fmi2GetInteger({n})", self.slave.getInteger,
                                            [v.valueReference])[0]))
        return out

    def real_getter(self, names: Sequence[str]) -> Callable[[], ctypes.Array]:
        """A fast reader of the Real variables ``names``: returns the same ctypes buffer each call."""
        vrs = [self._real_vr(n) for n in names]
        n = len(vrs)
        vr = (fmi2ValueReference * n)(*vrs)
        buf = (fmi2Real * n)()
        fn, comp = self.slave.dll.fmi2GetReal, self._component

        def get() -> ctypes.Array:
            status = fn(comp, vr, n, buf)
            if status > 1:
                raise self._status_error("fmi2GetReal", status)
            return buf
        return get

    def real_setter(self, names: Sequence[str]) -> tuple[Callable[[], None], ctypes.Array]:
        """A fast writer of the Real variables ``names``: fill the returned buffer, then call."""
        vrs = [self._real_vr(n) for n in names]
        n = len(vrs)
        vr = (fmi2ValueReference * n)(*vrs)
        buf = (fmi2Real * n)()
        fn, comp = self.slave.dll.fmi2SetReal, self._component

        def put() -> None:
            status = fn(comp, vr, n, buf)
            if status > 1:
                raise self._status_error("fmi2SetReal", status)
        return put, buf

    def get_state(self) -> Any:
        return self._call("fmi2GetFMUstate", self.slave.getFMUstate)

    def set_state(self, state: Any) -> None:
        self._call("fmi2SetFMUstate", self.slave.setFMUstate, state)

    def free_state(self, state: Any) -> None:
        self._call("fmi2FreeFMUstate", self.slave.freeFMUstate, state)

    def serialize_state(self, state: Any) -> bytes:
        return bytes(self._call("fmi2SerializeFMUstate", self.slave.serializeFMUstate, state))

    def deserialize_state(self, data: bytes) -> Any:
        return self._call("fmi2DeSerializeFMUstate", self.slave.deSerializeFMUstate, data)

    def _terminate_and_free(self) -> None:
        try:
            if self.initialised:
                self.slave.terminate()
        except FMICallException:
            pass
        try:
            self.slave.freeInstance()  # also unloads the library
        except FMICallException:
            pass


class Fmu(Fmi2Participant):
    """One instance of an FMI 2.0 co-simulation FMU.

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
    limits : ArchiveLimits, optional
        Size limits for reading and extracting the file (default: from the environment).
    """

    interface = CS

    def __init__(self, path: str | Path, name: str | None = None,
                 echo: Callable[[str], None] | None = None, description: FmuDescription | None = None,
                 limits: ArchiveLimits | None = None) -> None:
        super().__init__(path, name, echo, description, limits)
        if self.description.fmi_version != "2.0" or CS not in self.description.interfaces:
            self._discard_extraction()
            raise FmuError(f"{self.path}: not an FMI 2.0 co-simulation FMU with a {platform} binary "
                           "(open_fmu picks the right participant)")
        self._load(FMU2Slave)

    # -- life cycle ------------------------------------------------------------
    def instantiate(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Instantiate and set up the experiment (before parameters are set)."""
        self._instantiate()
        self._fmi2DoStep = self.slave.dll.fmi2DoStep
        self._experiment = (start_time, stop_time)
        self._call("fmi2SetupExperiment", self.slave.setupExperiment, None, start_time, stop_time)

    def enter_initialization(self) -> None:
        self._call("fmi2EnterInitializationMode", self.slave.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._call("fmi2ExitInitializationMode", self.slave.exitInitializationMode)
        self.initialised = True
        reason = self.last_error()
        if reason:  # PythonFMU cannot return an error status here; the log carries it
            raise FmuError(f"{self.name} ({self.path.name}): initialisation failed: {reason}")

    def do_step(self, t: float, h: float) -> None:
        """One communication step from ``t`` to ``t + h``; an error status raises :class:`FmuError`."""
        if self.fatal:
            raise FmuError(f"{self.name} ({self.path.name}): doStep refused: the FMU reported fmi2Fatal earlier")
        status = self._fmi2DoStep(self._component, t, h, 1)
        if status > 1:
            raise self._status_error(f"fmi2DoStep at t = {t:.6g} s", status)

    def reset(self, start_time: float | None = None, stop_time: float | None = None) -> None:
        """fmi2Reset, then set up the experiment again (the same one unless times are given): the
        instance is as if just instantiated (parameters back to their start values); call
        :meth:`initialise` next."""
        self._call("fmi2Reset", self.slave.reset)
        self.initialised = False
        self.log.clear()
        if start_time is not None:
            self._experiment = (start_time, stop_time)
        self._call("fmi2SetupExperiment", self.slave.setupExperiment, None, *self._experiment)


def exit_process(code: int) -> None:
    """End a command-line process that has loaded FMUs: flush, then ``os._exit(code)``.

    PythonFMU 0.7.0 binaries can corrupt the heap while the interpreter shuts down after their
    libraries were loaded and unloaded (seen here as an abort, "corrupted double-linked list", in
    about one of a few hundred runs; upstream NTNU-IHB/PythonFMU#228 reports the same at exit).
    Every FMU is terminated and freed before this is called, and every file is closed, so
    skipping interpreter finalisation loses nothing.  Only for ``__main__`` entry points: never
    call it from library code.
    """
    import os
    import sys

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)
