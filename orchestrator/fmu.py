"""A small, safe layer over FMPy's ``FMU2Slave``: read description -> instantiate -> step.

:class:`Fmu` wraps one co-simulation instance of one FMU and adds what a
master needs and FMPy leaves to the caller:

* checks on load, each failing with one line that says which FMU and why:
  missing file, not an FMU, FMI 1.0, Model Exchange only, no linux64 binary;
* variables by name (unknown names fail with the closest matches);
* the FMU's log collected per instance, so an error status is reported with
  the FMU's own reason (``FmuError``);
* a fatal status is remembered and ``close`` then neither terminates nor frees
  the instance (freeing a PythonFMU instance after fmi2Fatal crashes the host:
  ``docs/design.md``, trap F6);
* a fast path for the master loop (:meth:`Fmu.real_getter`,
  :meth:`Fmu.real_setter`) with preallocated ctypes buffers.
"""

from __future__ import annotations

import ctypes
import dataclasses
import difflib
import math
import shutil
import weakref
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from fmpy import calloc, extract, free, read_model_description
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
from .identity import FmuIdentity, read_identity

__all__ = ["Fmu", "FmuDescription", "FmuError", "describe_fmu", "exit_process", "inspect_fmu"]

STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")


@dataclasses.dataclass(frozen=True)
class FmuDescription:
    """An FMU's model description, read once: FMPy's ``ModelDescription``, our identity, variables by name."""

    path: Path
    md: Any
    identity: FmuIdentity | None
    variables: dict[str, Any]


def inspect_fmu(path: str | Path) -> Any:
    """Read and check an FMU's model description; returns FMPy's ``ModelDescription`` (see :func:`describe_fmu`)."""
    return describe_fmu(path).md


def describe_fmu(path: str | Path) -> FmuDescription:
    """Read and check an FMU's model description; raise :class:`FmuError` with one clear line."""
    path = Path(path)
    if not path.is_file():
        raise FmuError(f"{path}: no such FMU file")
    if not zipfile.is_zipfile(path):
        raise FmuError(f"{path}: not an FMU (not a zip archive)")
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        if "modelDescription.xml" not in names:
            raise FmuError(f"{path}: not an FMU (no modelDescription.xml)")
        try:
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
        except ElementTree.ParseError as exc:
            raise FmuError(f"{path}: unreadable modelDescription.xml ({exc})") from None
    version = root.get("fmiVersion", "?")
    if not version.startswith("2."):
        raise FmuError(f"{path}: FMI {version} FMU; only FMI 2.0 co-simulation FMUs are supported")
    cs = root.find("CoSimulation")
    if cs is None:
        kinds = "Model Exchange only" if root.find("ModelExchange") is not None else "no CoSimulation element"
        raise FmuError(f"{path}: {kinds}; only FMI 2.0 co-simulation FMUs are supported")
    ident = cs.get("modelIdentifier", "")
    if f"binaries/linux64/{ident}.so" not in names:
        have = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
        raise FmuError(f"{path}: no linux64 binary binaries/linux64/{ident}.so "
                       f"(platforms in the FMU: {', '.join(have) or 'none'})")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # noqa: BLE001  (FMPy raises plain Exceptions)
        raise FmuError(f"{path}: invalid model description: {str(exc).splitlines()[0]}") from None
    return FmuDescription(path, md, read_identity(root), {v.name: v for v in md.modelVariables})


# FMPy's native logger proxy (which formats printf-style messages) keeps ONE Python callback for
# the whole process, so every instance shares one callback structure and the dispatcher routes
# each message by its instance name (instance names are made unique per process).
_INSTANCES: weakref.WeakValueDictionary[str, Fmu] = weakref.WeakValueDictionary()


def _dispatch(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    name = instance.decode("utf-8", "replace") if instance else ""
    text = message.decode("utf-8", "replace") if message else ""
    target = _INSTANCES.get(name)
    if target is not None:
        target.on_log(status, text)


_CALLBACKS = fmi2CallbackFunctions()
_CALLBACKS.logger = fmi2CallbackLoggerTYPE(_dispatch)
_CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
_CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
try:
    from fmpy.logging import addLoggerProxy

    addLoggerProxy(ctypes.byref(_CALLBACKS))
except Exception:  # noqa: BLE001, S110  (without the proxy, messages arrive unformatted)
    pass


def _register(fmu: Fmu) -> str:
    name, n = fmu.name, 1
    while name in _INSTANCES:
        n += 1
        name = f"{fmu.name}#{n}"
    _INSTANCES[name] = fmu
    return name


class Fmu:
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
    """

    def __init__(self, path: str | Path, name: str | None = None,
                 echo: Callable[[str], None] | None = None, description: FmuDescription | None = None) -> None:
        self.path = Path(path)
        self.name = name or self.path.stem
        self.description = description if description is not None else describe_fmu(self.path)
        self.md = self.description.md
        self.variables = self.description.variables
        self.log: list[tuple[int, str]] = []
        self.echo = echo
        self.fatal = False
        self.instantiated = False
        self.initialised = False
        self._unzipdir = extract(str(self.path))
        self.name = _register(self)
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self._unzipdir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=self.name)

    # -- logging and errors ----------------------------------------------------
    def on_log(self, status: int, text: str) -> None:
        """Receive one log message of this instance (called by the module's dispatcher)."""
        self.log.append((status, text))
        if self.echo is not None:
            self.echo(f"[{self.name}] {STATUS_LABELS[status] if 0 <= status < 6 else status}: {text}")

    def last_error(self) -> str:
        """The last message the FMU logged with status error or fatal ('' if none)."""
        for status, text in reversed(self.log):
            if status >= 3:
                return " ".join(text.split())
        return ""

    def _fail(self, what: str, exc: BaseException) -> FmuError:
        return self._status_error(what, getattr(exc, "status", None))

    def _status_error(self, what: str, status: int | None) -> FmuError:
        if status == 4:
            self.fatal = True
        label = STATUS_LABELS[status] if isinstance(status, int) and 0 <= status < 6 else "failed"
        reason = self.last_error()
        return FmuError(f"{self.name} ({self.path.name}): {what} returned {label}"
                        + (f": {reason}" if reason else ""))

    def _call(self, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        if self.fatal:
            raise FmuError(f"{self.name} ({self.path.name}): {what} refused: the FMU reported fmi2Fatal earlier")
        try:
            return fn(*args)
        except FMICallException as exc:
            raise self._fail(what, exc) from None

    # -- variables -------------------------------------------------------------
    def variable(self, name: str) -> Any:
        """The model variable ``name``; unknown names fail with the closest matches."""
        try:
            return self.variables[name]
        except KeyError:
            near = difflib.get_close_matches(name, self.variables, n=3)
            hint = f"; did you mean {', '.join(near)}?" if near else ""
            raise FmuError(f"{self.name} ({self.path.name}): no variable named '{name}'{hint}") from None

    def names(self, causality: str | None = None) -> list[str]:
        """Variable names, optionally of one causality ('input', 'output', 'parameter', ...)."""
        return [n for n, v in self.variables.items() if causality is None or v.causality == causality]

    def start_values(self, causality: str | None = "parameter") -> dict[str, float]:
        """Start values from the model description (Real and Integer variables)."""
        out: dict[str, float] = {}
        for n in self.names(causality):
            v = self.variables[n]
            if v.start is not None and v.type in ("Real", "Integer"):
                out[n] = float(v.start) if v.type == "Real" else int(v.start)
        return out

    # -- life cycle ------------------------------------------------------------
    def instantiate(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Instantiate and set up the experiment (before parameters are set)."""
        try:
            self.slave.instantiate(callbacks=_CALLBACKS, loggingOn=True)
        except Exception as exc:  # noqa: BLE001  (FMPy raises plain Exception here)
            reason = self.last_error() or str(exc)
            raise FmuError(f"{self.name} ({self.path.name}): instantiation failed: {reason}") from None
        self.instantiated = True
        # the fast paths call the C functions directly (FMPy's argtypes, without its Python wrapper)
        self._component = self.slave.component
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

    def initialise(self, values: dict[str, float] | None = None) -> None:
        """Enter initialisation, set ``values`` by name, exit initialisation."""
        self.enter_initialization()
        if values:
            self.set(values)
        self.exit_initialization()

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

    def _real_vr(self, name: str) -> int:
        if not self.instantiated:  # the fast paths bind the component pointer: never a NULL one
            raise FmuError(f"{self.name}: not instantiated yet")
        v = self.variable(name)
        if v.type != "Real":
            raise FmuError(f"{self.name}: {name} is {v.type}, not Real")
        return v.valueReference

    def do_step(self, t: float, h: float) -> None:
        """One communication step from ``t`` to ``t + h``; an error status raises :class:`FmuError`."""
        if self.fatal:
            raise FmuError(f"{self.name} ({self.path.name}): doStep refused: the FMU reported fmi2Fatal earlier")
        status = self._fmi2DoStep(self._component, t, h, 1)
        if status > 1:
            raise self._status_error(f"fmi2DoStep at t = {t:.6g} s", status)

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

    def close(self) -> None:
        """Terminate and free the instance and the library; never frees after fmi2Fatal."""
        if self.instantiated and not self.fatal:
            try:
                if self.initialised:
                    self.slave.terminate()
            except FMICallException:
                pass
            try:
                self.slave.freeInstance()  # also unloads the library
            except FMICallException:
                pass
        self.instantiated = False
        _INSTANCES.pop(self.name, None)
        shutil.rmtree(self._unzipdir, ignore_errors=True)

    def __enter__(self) -> Fmu:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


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
