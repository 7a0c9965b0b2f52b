"""Model Exchange FMUs as co-simulation participants: we integrate them between communication points.

To the master a Model Exchange participant looks like any other: it calls ``do_step(t, h)`` after
setting the inputs, and the participant integrates [t, t + h] with the inputs held (zero-order
hold), the way FMPy's ``simulate_fmu`` runs a Model Exchange FMU:

1. after initialisation, and whenever the inputs changed since the last step (an input event at t),
   an event iteration: Event Mode, ``newDiscreteStates`` (FMI 3: ``updateDiscreteStates``) until no
   further update is needed, Continuous-Time Mode; the integrator restarts at t;
2. integrate towards the next stop, which is the end of the step, the next time event the FMU
   announced, or (fixed-step solvers) the next internal grid point (:mod:`orchestrator.fmu.solvers`);
   a sign change of an event indicator stops the integration at the located crossing;
3. after every integrator step ``completedIntegratorStep`` when the FMU needs it (a fixed-step
   solver's internal step; for CVode, as in FMPy, each call that reaches a stop, not each of CVODE's
   internal steps); a time event, a state event or a step event asked for by the FMU there triggers
   an event iteration and a restart;
4. repeat until t + h; the outputs read next are those at t + h (after any event at t + h).

A request to terminate (``terminateSimulation``) raises :class:`~orchestrator.fmu.base.SimulationEnded`
at the time of the event (the FMU's values there can be read; the master ends the run there).  An event
iteration that does not settle in :data:`MAX_EVENT_ITERATIONS`, more than :data:`MAX_EVENTS_PER_STEP`
events in one communication step, and solver failures raise :class:`~orchestrator.errors.FmuError`.
A NaN or infinite derivative or state is this participant's divergence (``FmuError.diverged``), named
with the variable and the time it appeared.  Every event handled is logged in
:attr:`ModelExchangeParticipant.events` (time and kind); :attr:`ModelExchangeParticipant.model_events`
counts the time, state and step events (the run's summary warns when they come at nearly every step).
The saved state (``get_state``) carries the participant's
own time and next time event along with the FMU's state; ``serialize_state`` prefixes them.

:class:`ModelExchangeParticipant` is the version-independent part; :class:`Fmu2ModelExchange` adds
the FMI 2.0 calls and :class:`orchestrator.fmu.fmi3.Fmu3ModelExchange` the FMI 3.0 ones.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import struct
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model

from plant_fmu import DIVERGED_LOG_CATEGORY

from ..errors import FmuError
from .base import FmuParticipant, SimulationEnded
from .description import ME
from .fmi2 import Fmi2Participant
from .solvers import ModelAccess, NonFiniteModel, SolverOptions, make_integrator

if TYPE_CHECKING:
    from .archive import ArchiveLimits
    from .description import FmuDescription

__all__ = ["MAX_EVENTS_PER_STEP", "MAX_EVENT_ITERATIONS", "EventUpdate", "Fmu2ModelExchange", "MeState",
           "ModelExchangeParticipant"]

MAX_EVENT_ITERATIONS = 1000
MAX_EVENTS_PER_STEP = 10_000
#: the events a participant keeps in :attr:`ModelExchangeParticipant.events` (it counts them all)
MAX_LOGGED_EVENTS = 100_000
_MAGIC = b"IQVME\x01"
_HEADER = struct.Struct("<dBd")


@dataclasses.dataclass(frozen=True)
class EventUpdate:
    """What one ``newDiscreteStates`` / ``updateDiscreteStates`` call reported."""

    again: bool                 #: another update is needed at the same time instant
    terminate: bool             #: the FMU asks to end the simulation
    next_time: float | None     #: the next time event, if any


@dataclasses.dataclass(frozen=True)
class MeState:
    """A saved state of a Model Exchange participant: the FMU's own state plus our time and next time event."""

    fmu_state: Any
    time: float
    next_event: float | None


class ModelExchangeParticipant(FmuParticipant):
    """The co-simulation step of a Model Exchange FMU, over version-specific primitives (see module doc)."""

    interface = ME
    #: the solver settings, set in ``__init__`` (never None here)
    integration: dict[str, Any]
    #: FMI call names used in messages, set by the subclasses
    _names = {"event": "EnterEventMode", "update": "NewDiscreteStates"}
    #: the FMI version a subclass runs ("2.0", "3.0") and FMPy's Model Exchange class for it
    FMI_VERSION = ""
    MODEL_CLASS: Any = None

    def __init__(self, path: str | Path, name: str | None = None, echo: Callable[[str], None] | None = None,
                 description: FmuDescription | None = None, solver: SolverOptions | None = None,
                 limits: ArchiveLimits | None = None) -> None:
        FmuParticipant.__init__(self, path, name, echo, description, limits)
        if self.description.fmi_version != self.FMI_VERSION or ME not in self.description.interfaces:
            self._discard_extraction()
            raise FmuError(f"{self.path}: not an FMI {self.FMI_VERSION} Model Exchange FMU with a binary for this "
                           "platform")
        self._setup_me(solver)
        self._load(self.MODEL_CLASS)

    def _setup_me(self, solver: SolverOptions | None) -> None:
        self.solver = solver if solver is not None else SolverOptions()
        self.integration = {"interface": ME, **self.solver.settings()}
        self._time = 0.0
        self._t_start = 0.0
        self._next_event: float | None = None
        self._integrator: Any = None
        self._continuous = False
        self._inputs_changed = False
        #: the events handled since the last initialisation: (time [s], "time"/"state"/"step"/"input"), the first
        #: :data:`MAX_LOGGED_EVENTS`; ``event_count`` counts them all
        self.events: list[tuple[float, str]] = []
        self.event_count = 0
        #: the time, state and step events since the last initialisation (not the input changes)
        self.model_events = 0

    def _log_event(self, t: float, kind: str) -> None:
        self.event_count += 1
        if len(self.events) < MAX_LOGGED_EVENTS:
            self.events.append((t, kind))

    # -- version-specific primitives ---------------------------------------------
    def _enter_event_mode(self) -> None:
        raise NotImplementedError

    def _update_discrete_states(self) -> EventUpdate:
        raise NotImplementedError

    def _enter_continuous_time_mode(self) -> None:
        raise NotImplementedError

    def _completed_integrator_step(self) -> tuple[bool, bool]:
        """(enter event mode, terminate simulation)"""
        raise NotImplementedError

    def _needs_completed_integrator_step(self) -> bool:
        raise NotImplementedError

    def _model_access(self) -> ModelAccess:
        raise NotImplementedError

    def _raw_set(self, values: Mapping[str, Any]) -> None:
        raise NotImplementedError

    def _raw_real_setter(self, names: Sequence[str]) -> tuple[Callable[[], None], ctypes.Array]:
        raise NotImplementedError

    def _raw_get_state(self) -> Any:
        raise NotImplementedError

    def _raw_set_state(self, state: Any) -> None:
        raise NotImplementedError

    def _raw_free_state(self, state: Any) -> None:
        raise NotImplementedError

    def _raw_serialize(self, state: Any) -> bytes:
        raise NotImplementedError

    def _raw_deserialize(self, data: bytes) -> Any:
        raise NotImplementedError

    # -- events --------------------------------------------------------------------
    def _where(self) -> str:
        return f"{self.name} ({self.path.name})"

    def _settle(self, t: float) -> None:
        """Event Mode -> iterate the discrete states -> Continuous-Time Mode; remember the next time event."""
        for _ in range(MAX_EVENT_ITERATIONS):
            u = self._update_discrete_states()
            if u.terminate:
                self._time = t
                update = "fmi2NewDiscreteStates" if self.FMI_VERSION == "2.0" else "fmi3UpdateDiscreteStates"
                raise SimulationEnded(self.name, t, f"{update} returned terminateSimulation")
            if not u.again:
                break
        else:
            raise FmuError(f"{self._where()}: the event iteration at t = {t:.9g} s did not settle in "
                           f"{MAX_EVENT_ITERATIONS} rounds")
        self._next_event = u.next_time
        self._enter_continuous_time_mode()
        self._continuous = True

    def _event(self, t: float) -> None:
        self._continuous = False
        self._enter_event_mode()
        self._settle(t)
        self._integrator.reset(t)

    # -- life cycle ------------------------------------------------------------------
    def _after_exit_initialization(self) -> None:
        self.initialised = True
        self.events, self.event_count = [], 0
        reason = self.last_error()
        if reason:
            raise FmuError(f"{self._where()}: initialisation failed: {reason}")
        self._settle(self._time)  # exitInitializationMode leaves a Model Exchange FMU in Event Mode
        if self._integrator is not None:
            self._integrator.close()
        self._integrator = make_integrator(self.solver, self._model_access(), self._time)
        self._inputs_changed = False
        self.model_events = 0

    def do_step(self, t: float, h: float) -> None:
        """Integrate [t, t + h] with the inputs held, handling every event inside (see the module docstring)."""
        self._refuse_if_fatal("doStep")
        if self._integrator is None or not self._continuous:
            raise FmuError(f"{self._where()}: do_step before initialisation")
        if not (h > 0 and math.isfinite(h)):
            raise FmuError(f"{self._where()}: step size h = {h!r} must be a positive number")
        tol = 1e-9 * max(1.0, abs(t), h)
        if abs(t - self._time) > tol:
            raise FmuError(f"{self._where()}: do_step at t = {t:.12g} s, but the FMU is at t = {self._time:.12g} s")
        t_end = t + h
        eps = 1e-12 * max(1.0, abs(t_end))
        integ = self._integrator
        if self._inputs_changed:
            self._inputs_changed = False
            self._log_event(t, "input")
            self._event(t)
        integ.set_grid(t, h)
        needs_step_call = self._needs_completed_integrator_step()
        now, events = t, 0
        while t_end - now > eps:
            target = integ.next_stop(now, t_end)
            nxt = self._next_event
            time_event = nxt is not None and nxt <= target + eps
            if time_event:
                assert nxt is not None  # time_event implies it (for the type checker)
                target = max(nxt, now)
            state_event = step_event = False
            if target - now > eps:
                try:
                    end = integ.advance(now, target)
                except NonFiniteModel as exc:
                    raise self._diverged(exc) from None
                now, state_event = end.t, end.state_event
                if needs_step_call:
                    step_event, terminate = self._completed_integrator_step()
                    if terminate:
                        self._time = now
                        raise SimulationEnded(self.name, now, f"fmi{self.FMI_VERSION[0]}CompletedIntegratorStep "
                                              "returned terminateSimulation")
                time_event = time_event and now >= target - eps
            if time_event or state_event or step_event:
                self._log_event(now, "time" if time_event else "state" if state_event else "step")
                events += 1
                self.model_events += 1
                if events > MAX_EVENTS_PER_STEP:
                    raise FmuError(f"{self._where()}: more than {MAX_EVENTS_PER_STEP} events between t = {t:.9g} "
                                   f"and {t_end:.9g} s (chattering or Zeno behaviour)")
                self._event(now)
        self._time = t_end

    def _diverged(self, exc: NonFiniteModel) -> FmuError:
        """This participant's divergence, naming the derivative or state (and what the FMU said, if anything)."""
        names = [(u.variable.name, getattr(u.variable.derivative, "name", None) or f"state {i}")
                 for i, u in enumerate(self.md.derivatives)]
        if exc.index < len(names):
            name = names[exc.index][0] if exc.what == "derivative" else names[exc.index][1]
        else:
            name = f"{exc.what} {exc.index}"
        raised = self._model_error()
        if raised:  # the FMU's own code failed (and said so); not a divergence of the model
            return FmuError(f"{self._where()}: {raised} (at t = {exc.t:.9g} s)")
        head = f"{self._where()}: non-finite {exc.what} {name} = {exc.value} at t = {exc.t:.9g} s"
        entry = self._last_error_entry()
        if entry is not None:  # the FMU logged why (e.g. a bad input it latched): its words, its category
            return FmuError(f"{head}: {' '.join(entry.text.split())}", diverged=entry.category == DIVERGED_LOG_CATEGORY)
        return FmuError(f"{head}: the model diverged", diverged=True)

    def _model_error(self) -> str:
        """What the FMU's own code reported for the last call, if anything ('' here; FMI 3 may say more)."""
        return ""

    # -- inputs ----------------------------------------------------------------------
    def set(self, values: Mapping[str, Any]) -> None:
        """Set variables by name; in Continuous-Time Mode a discrete or tunable one goes through Event Mode."""
        if not self._continuous:
            self._raw_set(values)
            return
        later = {k: v for k, v in values.items() if self.variable(k).variability != "continuous"}
        now = {k: v for k, v in values.items() if k not in later}
        if now:
            self._raw_set(now)
            self._inputs_changed = True
        if later:
            self._continuous = False
            self._enter_event_mode()
            self._raw_set(later)
            self._settle(self._time)
            self._integrator.reset(self._time)

    def real_setter(self, names: Sequence[str]) -> tuple[Callable[[], None], ctypes.Array]:
        """A fast writer of Real variables; a change of an input value marks an input event for the next step."""
        put_raw, buf = self._raw_real_setter(names)
        if all(self.variable(n).variability == "continuous" for n in names):
            last: list[float] = []

            def put() -> None:
                put_raw()
                if self._continuous:
                    cur = buf[:]
                    if cur != last:
                        self._inputs_changed = True
                        last[:] = cur
            return put, buf

        def put_in_event_mode() -> None:
            if not self._continuous:
                put_raw()
                return
            self._continuous = False
            self._enter_event_mode()
            put_raw()
            self._settle(self._time)
            self._integrator.reset(self._time)
        return put_in_event_mode, buf

    def typed_setter(self, names: Sequence[str]) -> Callable[[Sequence[Any]], None]:
        """A writer of variables of one type: a changed continuous input marks an input event for the next step,
        a changed discrete one is set in Event Mode (an event iteration at the current time); unchanged values
        are not set again."""
        put_raw = self._raw_typed_setter(names)
        continuous = all(self.variable(n).variability == "continuous" for n in names)
        last: list[Any] = []

        def put(values: Sequence[Any]) -> None:
            cur = list(values)
            if not self._continuous:
                put_raw(cur)
                last[:] = cur
                return
            if cur == last:
                return
            last[:] = cur
            if continuous:
                put_raw(cur)
                self._inputs_changed = True
                return
            self._continuous = False
            self._enter_event_mode()
            put_raw(cur)
            self._log_event(self._time, "input")
            self._settle(self._time)
            self._integrator.reset(self._time)
        return put

    # -- FMU state ----------------------------------------------------------------
    def get_state(self) -> MeState:
        return MeState(self._raw_get_state(), self._time, self._next_event)

    def set_state(self, state: MeState) -> None:
        if not isinstance(state, MeState):
            raise FmuError(f"{self._where()}: not a state of this participant: {type(state).__name__}")
        self._raw_set_state(state.fmu_state)
        self._time, self._next_event = state.time, state.next_event
        if self._integrator is not None:
            self._integrator.reset(state.time)
        self._inputs_changed = True  # settle the restored discrete state with the inputs of the next step

    def free_state(self, state: MeState) -> None:
        self._raw_free_state(state.fmu_state)

    def serialize_state(self, state: MeState) -> bytes:
        nxt = state.next_event
        head = _HEADER.pack(state.time, nxt is not None, nxt if nxt is not None else 0.0)
        return _MAGIC + head + self._raw_serialize(state.fmu_state)

    def deserialize_state(self, data: bytes) -> MeState:
        n = len(_MAGIC) + _HEADER.size
        if len(data) < n or not data.startswith(_MAGIC):
            raise FmuError(f"{self._where()}: not a serialized state of a Model Exchange participant")
        time, has_next, nxt = _HEADER.unpack(data[len(_MAGIC):n])
        return MeState(self._raw_deserialize(bytes(data[n:])), time, nxt if has_next else None)

    def _discard_integrator(self) -> None:
        if self._integrator is not None:
            self._integrator.close()
            self._integrator = None
        self._continuous = False

    def close(self) -> None:
        self._discard_integrator()
        super().close()


class Fmu2ModelExchange(ModelExchangeParticipant, Fmi2Participant):
    """One instance of an FMI 2.0 Model Exchange FMU, stepped like a co-simulation FMU.

    Parameters
    ----------
    path, name, echo, description, limits
        As for :class:`orchestrator.fmu.Fmu`.
    solver : SolverOptions, optional
        The integrator (default: CVode with rtol 1e-8; :mod:`orchestrator.fmu.solvers`).
    """

    FMI_VERSION = "2.0"
    MODEL_CLASS = FMU2Model

    def instantiate(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Instantiate and set up the experiment (the solver's rtol is passed as the tolerance for CVode)."""
        self._instantiate()
        self._experiment = (start_time, stop_time)
        self._time = self._t_start = start_time
        self._setup_experiment()

    def _setup_experiment(self) -> None:
        tol = self.integration.get("rtol")
        self._call("fmi2SetupExperiment", self.slave.setupExperiment, tol, *self._experiment)

    def enter_initialization(self) -> None:
        self._call("fmi2EnterInitializationMode", self.slave.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._call("fmi2ExitInitializationMode", self.slave.exitInitializationMode)
        self._after_exit_initialization()

    def reset(self, start_time: float | None = None, stop_time: float | None = None) -> None:
        """fmi2Reset and the experiment again (the same one unless times are given; parameters back to
        their start values); initialise next."""
        self._discard_integrator()
        self._call("fmi2Reset", self.slave.reset)
        self.initialised = False
        self.log.clear()
        if start_time is not None:
            self._experiment = (start_time, stop_time)
            self._t_start = start_time
        self._time, self._next_event, self._inputs_changed = self._t_start, None, False
        self._setup_experiment()

    # -- the FMI 2.0 primitives -------------------------------------------------------
    def _enter_event_mode(self) -> None:
        self._call("fmi2EnterEventMode", self.slave.enterEventMode)

    def _update_discrete_states(self) -> EventUpdate:
        again, terminate, _, _, defined, nxt = self._call("fmi2NewDiscreteStates", self.slave.newDiscreteStates)
        return EventUpdate(again, terminate, nxt if defined else None)

    def _enter_continuous_time_mode(self) -> None:
        self._call("fmi2EnterContinuousTimeMode", self.slave.enterContinuousTimeMode)

    def _completed_integrator_step(self) -> tuple[bool, bool]:
        return self._call("fmi2CompletedIntegratorStep", self.slave.completedIntegratorStep)

    def _needs_completed_integrator_step(self) -> bool:
        return bool(self.md.modelExchange.needsCompletedIntegratorStep)

    def _model_access(self) -> ModelAccess:
        return _raw_access(self, "fmi2", self.md.numberOfContinuousStates, self.md.numberOfEventIndicators,
                           {"get_dx": "fmi2GetDerivatives"})

    _raw_set = Fmi2Participant.set
    _raw_real_setter = Fmi2Participant.real_setter
    _raw_get_state = Fmi2Participant.get_state
    _raw_set_state = Fmi2Participant.set_state
    _raw_free_state = Fmi2Participant.free_state
    _raw_serialize = Fmi2Participant.serialize_state
    _raw_deserialize = Fmi2Participant.deserialize_state


def _raw_access(p: FmuParticipant, prefix: str, nx: int, nz: int, special: dict[str, str]) -> ModelAccess:
    """The integrator's FMU calls on the library's functions directly (the per-RHS path is hot)."""
    dll, comp = p.slave.dll, p.slave.component
    names = {"set_time": f"{prefix}SetTime", "get_x": f"{prefix}GetContinuousStates",
             "set_x": f"{prefix}SetContinuousStates", "get_z": f"{prefix}GetEventIndicators",
             "get_nominals": f"{prefix}GetNominalsOfContinuousStates", **special}
    calls: dict[str, Callable[..., None]] = {}
    for key, fname in names.items():
        fn = getattr(dll, fname)

        def call(*args: Any, fn: Any = fn, fname: str = fname) -> None:
            status = fn(comp, *args)
            if status > 1:
                raise p._fail(fname, FMICallException(fname, status))
        calls[key] = call
    return ModelAccess(nx=nx, nz=nz, **calls)
