"""FMI 3.0 FMUs as participants of our master: co-simulation, and Model Exchange integrated by us.

Built on FMPy's FMI 3 classes (``fmpy.fmi3.FMU3Slave``, ``FMU3Model``).  Differences from FMI 2.0 that
matter here, handled in this module so that the master sees the same participant interface:

* variables are typed (``Float64``, ``Int32``, ``Boolean``, ...) instead of Real/Integer/Boolean; the
  description shows scalar ``Float64`` as ``Real`` and ``Int32`` as ``Integer``
  (:func:`orchestrator.fmu.describe_fmu`), and :meth:`Fmi3Participant.set` range-checks every integer
  type;
* the experiment (start, stop, tolerance) is given to ``fmi3EnterInitializationMode``;
* log messages carry no instance name: each instance has its own callback;
* binaries live in ``binaries/x86_64-linux`` (the platform tuple).

Co-simulation steps without event mode (``eventModeUsed = false``, no early return); an FMU that asks to
terminate in ``fmi3DoStep`` ends the run there (:class:`~orchestrator.fmu.base.SimulationEnded`).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3Float64, fmi3ValueReference

from ..errors import FmuError
from .base import INSTANCES, FmuParticipant, LoopCalls, SimulationEnded, load_binary, register
from .description import CS
from .model_exchange import EventUpdate, ModelExchangeParticipant, _raw_access
from .pythonfmu3_guard import guard_instance, is_pythonfmu3, take_error
from .solvers import ModelAccess

if TYPE_CHECKING:
    from .archive import ArchiveLimits
    from .description import FmuDescription

__all__ = ["Fmi3Participant", "Fmu3CoSimulation", "Fmu3ModelExchange"]

_INT_RANGES = {"Int8": (-2**7, 2**7), "UInt8": (0, 2**8), "Int16": (-2**15, 2**15), "UInt16": (0, 2**16),
               "Int32": (-2**31, 2**31), "UInt32": (0, 2**32), "Int64": (-2**63, 2**63), "UInt64": (0, 2**64),
               "Enumeration": (-2**63, 2**63)}
_SETTER = {"Enumeration": "Int64"}


class Fmi3Participant(FmuParticipant):
    """The FMI 3.0 calls shared by co-simulation and Model Exchange: load, log, variables, state, free."""

    FMI_PREFIX = "fmi3"

    def _load(self, fmpy_class: type) -> None:
        try:
            self.name = register(self)
            self.slave = load_binary(fmpy_class, self.path, self._unzipdir, self.description.platform_dir,
                                     self.description.identifiers[self.interface], self.md.guid, self.name,
                                     f"FMI 3.0 {self.interface}")
        except BaseException:
            INSTANCES.pop(self.name, None)
            self._discard_extraction()
            raise

    def _on_fmi3_log(self, env: Any, status: int, category: bytes | None, message: bytes | None) -> None:
        try:
            self.on_log(int(status), message.decode("utf-8", "replace") if message else "",
                        category.decode("utf-8", "replace") if category else "")
        except Exception:  # noqa: BLE001, S110  (never raise into the FMU)
            pass

    def _call(self, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        self._refuse_if_fatal(what)
        try:
            return fn(*args)
        except FMICallException as exc:
            raise self._fail(what, exc) from None

    def _instantiated(self, start_time: float, stop_time: float | None) -> None:
        self.instantiated = True
        self.instantiations += 1
        self._experiment = (start_time, stop_time)

    def _instantiate_failed(self, exc: BaseException) -> FmuError:
        reason = self.last_error() or str(exc)
        return FmuError(f"{self.name} ({self.path.name}): instantiation failed: {reason}")

    def _enter_initialization(self, tolerance: float | None) -> None:
        start, stop = self._experiment
        self._call("fmi3EnterInitializationMode", self.slave.enterInitializationMode, tolerance, start, stop)

    # -- variables -------------------------------------------------------------
    def _type(self, name: str) -> str:
        v = self.variable(name)
        if v.dimensions:
            raise FmuError(f"{self.name}: {name} is an array variable; only scalars are supported")
        return getattr(v, "fmi3_type", v.type)

    def set(self, values: Mapping[str, Any]) -> None:
        """Set variables by name: every FMI 3 type but Clock, scalars and arrays (checked against the type)."""
        self._set_values(values)

    def get(self, names: Sequence[str]) -> list[float]:
        """Values of scalar numeric or Boolean variables by name, as floats."""
        out = []
        for n in names:
            v, kind = self.variable(n), self._type(n)
            getter = "Boolean" if kind == "Boolean" else _SETTER.get(kind, kind)
            if getter not in ("Float64", "Float32", "Boolean") and getter not in _INT_RANGES:
                raise FmuError(f"{self.name}: cannot read {n} of type {kind}")
            out.append(float(self._call(f"fmi3Get{getter}({n})", getattr(self.slave, f"get{getter}"),
                                        [v.valueReference])[0]))
        return out

    def _float64_vr(self, name: str) -> int:
        vr = self._real_vr(name)
        if self._type(name) != "Float64":
            raise FmuError(f"{self.name}: {name} is {self._type(name)}, not Float64")
        return vr

    def real_getter(self, names: Sequence[str]) -> Callable[[], ctypes.Array]:
        """A fast reader of the Float64 variables ``names``: returns the same ctypes buffer each call."""
        vrs = [self._float64_vr(n) for n in names]
        n = len(vrs)
        vr = (fmi3ValueReference * n)(*vrs)
        buf = (fmi3Float64 * n)()
        fn, inst = self.slave.dll.fmi3GetFloat64, self.slave.component

        def get() -> ctypes.Array:
            status = fn(inst, vr, n, buf, n)
            if status > 1:
                raise self.call_failed(False, status)
            return buf
        return get

    def real_setter(self, names: Sequence[str]) -> tuple[Callable[[], None], ctypes.Array]:
        """A fast writer of the Float64 variables ``names``: fill the returned buffer, then call."""
        vrs = [self._float64_vr(n) for n in names]
        n = len(vrs)
        vr = (fmi3ValueReference * n)(*vrs)
        buf = (fmi3Float64 * n)()
        fn, inst = self.slave.dll.fmi3SetFloat64, self.slave.component

        def put() -> None:
            status = fn(inst, vr, n, buf, n)
            if status > 1:
                raise self.call_failed(True, status)
        return put, buf

    def call_failed(self, setter: bool, status: int) -> FmuError:
        """The error of a Float64 fast path's call (:meth:`real_setter` or :meth:`real_getter`) for ``status``."""
        what = "fmi3SetFloat64" if setter else "fmi3GetFloat64"
        return self._fail(what, FMICallException(what, status))

    # -- FMU state -------------------------------------------------------------
    def get_state(self) -> Any:
        return self._call("fmi3GetFMUState", self.slave.getFMUState)

    def set_state(self, state: Any) -> None:
        self._call("fmi3SetFMUState", self.slave.setFMUState, state)

    def free_state(self, state: Any) -> None:
        self._call("fmi3FreeFMUState", self.slave.freeFMUState, state)

    def serialize_state(self, state: Any) -> bytes:
        return bytes(self._call("fmi3SerializeFMUState", self.slave.serializeFMUState, state))

    def deserialize_state(self, data: bytes) -> Any:
        return self._call("fmi3DeserializeFMUState", self.slave.deserializeFMUState, bytes(data))

    def _terminate_and_free(self) -> None:
        try:
            if self.initialised:
                self.slave.terminate()
        except FMICallException:
            pass
        self.slave.freeInstance()  # also unloads the library


class Fmu3CoSimulation(Fmi3Participant):
    """One instance of an FMI 3.0 co-simulation FMU (no event mode, no early return).

    Parameters
    ----------
    path, name, echo, description, limits
        As for :class:`orchestrator.fmu.Fmu`.
    """

    interface = CS

    def __init__(self, path: str | Path, name: str | None = None, echo: Callable[[str], None] | None = None,
                 description: FmuDescription | None = None, limits: ArchiveLimits | None = None) -> None:
        super().__init__(path, name, echo, description, limits)
        if self.description.fmi_version != "3.0" or CS not in self.description.interfaces:
            self._discard_extraction()
            raise FmuError(f"{self.path}: not an FMI 3.0 co-simulation FMU with a binary for this platform")
        self._load(FMU3Slave)

    def instantiate(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Instantiate (the experiment is passed on entering initialisation)."""
        try:
            self.slave.instantiate(loggingOn=True, eventModeUsed=False, earlyReturnAllowed=False,
                                   logMessage=self._on_fmi3_log)
        except Exception as exc:  # noqa: BLE001  (FMPy raises plain Exception here)
            raise self._instantiate_failed(exc) from None
        self._instantiated(start_time, stop_time)

    def enter_initialization(self) -> None:
        self._enter_initialization(None)

    def exit_initialization(self) -> None:
        self._call("fmi3ExitInitializationMode", self.slave.exitInitializationMode)
        self.initialised = True
        reason = self.last_error()
        if reason:
            raise FmuError(f"{self.name} ({self.path.name}): initialisation failed: {reason}")

    def do_step(self, t: float, h: float) -> None:
        """One communication step from ``t`` to ``t + h``; an error status or a termination request raises."""
        self._refuse_if_fatal("fmi3DoStep")
        try:
            _, terminate, _, last = self.slave.doStep(t, h, True)
        except FMICallException as exc:
            raise self._fail(f"fmi3DoStep at t = {t:.6g} s", exc) from None
        if terminate:
            self.step_failed(t, h, 0, terminate, last)

    def step_failed(self, t: float, h: float, status: int, terminate: bool = False, last: float = 0.0) -> None:
        """After fmi3DoStep from ``t``: the error of a ``status`` > fmi3Warning, else :class:`SimulationEnded`
        at ``last`` (the end of the step if ``last`` lies outside it) when the FMU asked to ``terminate``."""
        if status > 1:
            raise self._fail(f"fmi3DoStep at t = {t:.6g} s", FMICallException("fmi3DoStep", status))
        if terminate:
            end = last if t <= last <= t + h else t + h
            raise SimulationEnded(self.name, end, "fmi3DoStep returned terminateSimulation")

    def loop_calls(self) -> LoopCalls:
        """fmi3DoStep, fmi3GetFloat64 and fmi3SetFloat64 of this instance, for the compiled stepping loop."""
        if not self.instantiated:
            raise FmuError(f"{self.name}: not instantiated yet")
        dll = self.slave.dll
        return LoopCalls(3, self.slave.component, *(ctypes.cast(getattr(dll, f), ctypes.c_void_p).value or 0
                                                    for f in ("fmi3DoStep", "fmi3GetFloat64", "fmi3SetFloat64")))

    def reset(self, start_time: float | None = None, stop_time: float | None = None) -> None:
        """fmi3Reset: back to just instantiated (parameters at their start values; the experiment the same
        unless times are given); initialise next."""
        self._call("fmi3Reset", self.slave.reset)
        self.initialised = False
        self.log.clear()
        if start_time is not None:
            self._experiment = (start_time, stop_time)


class Fmu3ModelExchange(ModelExchangeParticipant, Fmi3Participant):
    """One instance of an FMI 3.0 Model Exchange FMU, stepped like a co-simulation FMU.

    Parameters
    ----------
    path, name, echo, description, limits
        As for :class:`orchestrator.fmu.Fmu`.
    solver : SolverOptions, optional
        The integrator (default: CVode with rtol 1e-8; :mod:`orchestrator.fmu.solvers`).
    """

    FMI_VERSION = "3.0"
    MODEL_CLASS = FMU3Model

    def instantiate(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Instantiate (the experiment and the solver's rtol are passed on entering initialisation)."""
        try:
            self.slave.instantiate(loggingOn=True, logMessage=self._on_fmi3_log)
        except Exception as exc:  # noqa: BLE001  (FMPy raises plain Exception here)
            raise self._instantiate_failed(exc) from None
        self._instantiated(start_time, stop_time)
        self._time = self._t_start = start_time
        if is_pythonfmu3(self.md.generationTool):  # its binary does not survive an exception in the derivatives
            self._guarded = guard_instance(self._unzipdir, len(self.md.derivatives))

    def _model_error(self) -> str:
        return take_error(getattr(self, "_guarded", []))

    def enter_initialization(self) -> None:
        self._enter_initialization(self.integration.get("rtol"))

    def exit_initialization(self) -> None:
        self._call("fmi3ExitInitializationMode", self.slave.exitInitializationMode)
        self._after_exit_initialization()

    def reset(self, start_time: float | None = None, stop_time: float | None = None) -> None:
        """fmi3Reset: back to just instantiated (parameters at their start values; the experiment the same
        unless times are given); initialise next."""
        self._discard_integrator()
        self._call("fmi3Reset", self.slave.reset)
        self.initialised = False
        self.log.clear()
        if start_time is not None:
            self._experiment = (start_time, stop_time)
            self._t_start = start_time
        self._time, self._next_event, self._inputs_changed = self._t_start, None, False

    # -- the FMI 3.0 primitives -------------------------------------------------------
    def _enter_event_mode(self) -> None:
        self._call("fmi3EnterEventMode", self.slave.enterEventMode)

    def _update_discrete_states(self) -> EventUpdate:
        again, terminate, _, _, defined, nxt = self._call("fmi3UpdateDiscreteStates", self.slave.updateDiscreteStates)
        return EventUpdate(bool(again), bool(terminate), nxt if defined else None)

    def _enter_continuous_time_mode(self) -> None:
        self._call("fmi3EnterContinuousTimeMode", self.slave.enterContinuousTimeMode)

    def _completed_integrator_step(self) -> tuple[bool, bool]:
        enter, terminate = self._call("fmi3CompletedIntegratorStep", self.slave.completedIntegratorStep)
        return bool(enter), bool(terminate)

    def _needs_completed_integrator_step(self) -> bool:
        return bool(self.md.modelExchange.needsCompletedIntegratorStep)

    def _model_access(self) -> ModelAccess:
        nx = self._call("fmi3GetNumberOfContinuousStates", self.slave.getNumberOfContinuousStates)
        nz = self._call("fmi3GetNumberOfEventIndicators", self.slave.getNumberOfEventIndicators)
        return _raw_access(self, "fmi3", nx, nz, {"get_dx": "fmi3GetContinuousStateDerivatives"})

    _raw_set = Fmi3Participant.set
    _raw_real_setter = Fmi3Participant.real_setter
    _raw_get_state = Fmi3Participant.get_state
    _raw_set_state = Fmi3Participant.set_state
    _raw_free_state = Fmi3Participant.free_state
    _raw_serialize = Fmi3Participant.serialize_state
    _raw_deserialize = Fmi3Participant.deserialize_state
