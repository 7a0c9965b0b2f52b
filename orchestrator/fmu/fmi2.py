"""FMI 2.0 participants over FMPy: the calls co-simulation and Model Exchange share, and :class:`Fmu`.

:class:`Fmu` is one instance of an FMI 2.0 co-simulation FMU, with a fast path for the master loop
(``real_getter``, ``real_setter``: preallocated ctypes buffers and the C functions called directly).
A fatal status is remembered and ``close`` then neither terminates nor frees the instance (freeing a
PythonFMU instance after fmi2Fatal crashes the host: ``docs/design.md``, trap F6).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fmpy import calloc, free, platform
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Discard,
    fmi2LastSuccessfulTime,
    fmi2Real,
    fmi2Terminated,
    fmi2ValueReference,
)

from ..errors import FmuError
from .base import INSTANCES, FmuParticipant, LoopCalls, SimulationEnded, load_binary, register
from .description import CS, FmuDescription

if TYPE_CHECKING:
    from .archive import ArchiveLimits

__all__ = ["CALLBACKS", "Fmi2Participant", "Fmu"]


# FMPy's native logger proxy (which formats printf-style messages) keeps ONE Python callback for
# the whole process, so every FMI 2 instance shares one callback structure and the dispatcher routes
# each message by its instance name (instance names are made unique per process).
def _dispatch(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    name = instance.decode("utf-8", "replace") if instance else ""
    text = message.decode("utf-8", "replace") if message else ""
    target = INSTANCES.get(name)
    if target is not None:
        target.on_log(status, text, category.decode("utf-8", "replace") if category else "")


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

    FMI_PREFIX = "fmi2"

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
        self.instantiations += 1
        # the fast paths call the C functions directly (FMPy's argtypes, without its Python wrapper)
        self._component = self.slave.component

    def set(self, values: Mapping[str, Any]) -> None:
        """Set variables by name: Real, Integer, Enumeration, Boolean or String (checked against the type)."""
        self._set_values(values)

    def get(self, names: Sequence[str]) -> list[float]:
        """Values of Real or Integer variables by name (Reals alone: one fmi2GetReal call)."""
        vs = [self.variable(n) for n in names]
        if len(vs) > 1 and all(v.type == "Real" for v in vs):
            return list(self._call(f"fmi2GetReal({', '.join(names)})", self.slave.getReal,
                                   [v.valueReference for v in vs]))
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
                raise self.call_failed(False, status)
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
                raise self.call_failed(True, status)
        return put, buf

    def call_failed(self, setter: bool, status: int) -> FmuError:
        """The error of a Real fast path's call (:meth:`real_setter` or :meth:`real_getter`) for ``status``."""
        return self._status_error("fmi2SetReal" if setter else "fmi2GetReal", status)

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
            self.step_failed(t, h, status)

    def step_failed(self, t: float, h: float, status: int, terminate: bool = False, last: float = 0.0) -> None:
        """After fmi2DoStep from ``t`` returned ``status`` > fmi2Warning: :class:`SimulationEnded` if the slave
        terminated (:meth:`_ended`), else the error naming the FMU and its log."""
        if status == fmi2Discard:
            self._ended(t, h)
        raise self._status_error(f"fmi2DoStep at t = {t:.6g} s", status)

    def loop_calls(self) -> LoopCalls:
        """fmi2DoStep, fmi2GetReal and fmi2SetReal of this instance, for the compiled stepping loop."""
        if not self.instantiated:
            raise FmuError(f"{self.name}: not instantiated yet")
        dll = self.slave.dll
        return LoopCalls(2, self._component, *(ctypes.cast(getattr(dll, f), ctypes.c_void_p).value or 0
                                               for f in ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal")))

    def _ended(self, t: float, h: float) -> None:
        """After fmi2Discard: raise :class:`SimulationEnded` if the slave says it terminated (FMI 2.0 section 4.2.3).

        A discard that came with an error message is a failure whatever the status says: PythonFMU's
        binary reports fmi2Terminated for every discard, also for the refusals of our slaves.
        """
        if self._last_error_entry() is not None:
            return
        try:
            terminated = self.slave.getBooleanStatus(fmi2Terminated)
        except FMICallException:
            return  # no status to ask: the discard is a failure
        if not terminated:
            return
        try:
            end = self.slave.getRealStatus(fmi2LastSuccessfulTime)
        except FMICallException:
            end = t + h
        if not (t <= end <= t + h):
            end = t + h
        raise SimulationEnded(self.name, end, "fmi2DoStep returned fmi2Discard with fmi2Terminated")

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
