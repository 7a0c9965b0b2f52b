"""The vessel plant as an FMI 3.0 FMU with both Model Exchange and Co-Simulation (pythonfmu3).

One FMU per vehicle data file, built by ``orchestrator.build.fmi3`` into ``fmus/fmi3/<vehicle>.fmu``.
The FMI 3.0 slave is an adapter around the FMI 2.0 plant slave
(:class:`plant_fmu.plant_slave.VesselPlant`): it holds one ``VesselPlant`` object (a plain Python
object here; no FMI 2.0 binary is involved) and exposes it through pythonfmu3.  So the FMI 3.0 FMU
has, by construction, the FMI 2.0 plant's variable names, value references, descriptions, units,
parameters, start values, error checks and FMU state, and its Co-Simulation step *is* the FMI 2.0
plant's step (saturation, RK4 with ``n_substeps`` substeps, eqs. 1-2 via
:class:`plant_fmu.model.VesselDynamics`).

What the adapter adds:

* **Model Exchange**: the continuous states x, y, psi, u, v, r (eqs. 1-2) with their derivatives
  ``der(x)`` ... ``der(r)`` [m/s, m/s, rad/s, m/s2, m/s2, rad/s2] from
  ``VesselDynamics.derivatives`` at the current state and the saturated inputs (forces
  tau + f_d held as given by the host).  In ME the outputs are functions of the current state and
  inputs: ``tau_u_applied``, ``tau_r_applied`` are the saturated commands now (in CS: over the last
  step, as in the FMI 2.0 plant), ``zeta1..3``, ``K``, ... follow the state.
* **FMI 3.0 units**: ``UnitDefinitions`` from :data:`plant_fmu.slave_base.UNITS`.
* **FMU state** includes the ME time.

Errors never raise (an exception in a pythonfmu3 callback is ``fmi3Fatal`` and the binary drops the
Python instance): they are latched by the FMI 2.0 slave (:meth:`plant_fmu.slave_base.IqvSlave.fail`)
and logged with status error.  In CS ``fmi3DoStep`` then returns ``fmi3Discard``.  pythonfmu3's ME
functions return ``fmi3OK`` whatever Python does, so in ME a latched failure shows as the error
log line, NaN derivatives (CVode stops with an error; a fixed-step solver fills its results with
NaN) and ``terminateSimulation`` from ``fmi3UpdateDiscreteStates``.

Needs ``pythonfmu3`` and, for the FMI 2.0 slave's base class, ``pythonfmu``'s Python files at run
time; the build vendors both into the FMU's ``resources/``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3SlaveBase, Fmi3Status, Fmi3Variability, Int32
from pythonfmu3.cosimulation import CoSimulation
from pythonfmu3.modelexchange import ModelExchange
from pythonfmu3.unit import Unit

from .model import saturate
from .plant_slave import INPUT_NAMES, STATE_DESCRIPTIONS, STATE_NAMES, STATE_UNITS, VesselPlant
from .slave_base import UNITS

#: unit of the time derivative of each state unit
DERIVATIVE_UNITS = {"m": "m/s", "rad": "rad/s", "m/s": "m/s2", "rad/s": "rad/s2"}
#: names of the state derivatives (FMI 3.0 structured naming: ``der(<state>)``)
DERIVATIVE_NAMES = tuple(f"der({n})" for n in STATE_NAMES)

_NAN6 = (math.nan,) * 6


class DiscreteStatesUpdate(NamedTuple):
    """What ``fmi3UpdateDiscreteStates`` returns (attribute names as the pythonfmu3 binary reads them).

    pythonfmu3's own result class spells two of them differently (``discreteStateNeedsUpdate``,
    ``nominalsOfContinuousStatesChanged``), so the binary would leave those outputs unset.
    """

    discreteStatesNeedUpdate: bool = False
    terminateSimulation: bool = False
    nominalContinuousStatesChanged: bool = False
    valuesOfContinuousStatesChanged: bool = False
    nextEventTimeDefined: bool = False
    nextEventTime: float = 0.0


_CORE_CLASSES: dict[tuple[str, str, str], type[VesselPlant]] = {}


def _core_class(name: str, vehicle: str, resource_lib: str) -> type[VesselPlant]:
    """The FMI 2.0 plant slave class for one vehicle and vendored library (made once per process).

    It is named as the FMI 3.0 class ``name``, which then starts every log line, as in the FMI 2.0 FMU.
    """
    key = (name, vehicle, resource_lib)
    cls = _CORE_CLASSES.get(key)
    if cls is None:
        cls = type(name, (VesselPlant,), {"VEHICLE": vehicle, "RESOURCE_LIB": resource_lib, "__module__": __name__})
        _CORE_CLASSES[key] = cls
    return cls


class VesselPlantFmi3(Fmi3SlaveBase, ModelExchange, CoSimulation):
    """3-DOF vessel plant of Herman (2025), eqs. (1)-(2), as an FMI 3.0 ME + CS slave; one subclass per vehicle."""

    #: name of the vehicle data file in plant_fmu/data (set by the generated FMU script)
    VEHICLE = "cranger"
    #: name of the vendored library inside resources/ (set by the generated FMU script)
    RESOURCE_LIB = ""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.time = 0.0  # ME time [s] (set by fmi3SetTime); required by pythonfmu3's ModelExchange
        core = _core_class(type(self).__name__, self.VEHICLE, self.RESOURCE_LIB)(
            instance_name=self.instance_name, resources=self.resources)
        # The FMI 2.0 slave logs through pythonfmu's LogMsg, which the pythonfmu3 binary cannot read
        # (no ``debug`` field): relay its messages into this slave's queue with FMI 3.0 status codes.
        for msg in core.log_queue:
            self.log(msg.msg, Fmi3Status(int(msg.status)), msg.category)
        core.log_queue.clear()
        core.log = self._relay_log
        self.core = core
        # pythonfmu reads these from the class first (as its FMI 2.0 model description does)
        for attr in ("description", "author", "license", "default_experiment"):
            setattr(self, attr, getattr(type(core), attr, None) or getattr(core, attr, None))
        self.me = False              # set by the first Model Exchange call
        self._stale = False          # ME outputs must be refreshed from the state and inputs
        self._forces: tuple[float, float, float, float, float] | None = None  # tu, tr, X, Y, Nz
        self._refused = False        # the refusal to evaluate derivatives has been logged

        self._getters: list[Any] = []    # value reference -> getter of a Float64 (None for Int32)
        self._int_getters: list[Any] = []
        self._inputs = set()             # value references of the inputs (their change invalidates forces)
        used_units: set[str] = set()
        for vr, var in core.vars.items():
            kind = Float64 if var.__class__.__name__ == "Real" else Int32
            args: dict[str, Any] = {}
            if kind is Float64:
                args["unit"] = core.units[var.name]
                used_units.add(core.units[var.name])
            fvar = kind(var.name, causality=Fmi3Causality[var.causality.name],
                        variability=Fmi3Variability[var.variability.name],
                        initial=Fmi3Initial[var.initial.name] if var.initial is not None else None,
                        description=var.description, getter=var.getter, setter=var.setter, **args)
            self.register_variable(fvar)
            if fvar.value_reference != vr:
                raise RuntimeError(f"value reference of {var.name} differs from the FMI 2.0 plant's")
            self._getters.append(var.getter if kind is Float64 else None)
            self._int_getters.append(var.getter if kind is Int32 else None)
            if var.causality.name == "input":
                self._inputs.add(vr)
        self._settable = frozenset(vr for vr, var in core.vars.items() if var.causality.name in ("input", "parameter")
                                   and var.__class__.__name__ == "Real")
        state_vrs = {core.vars[vr].name: vr for vr in core.vars}
        for i, (n, unit, d) in enumerate(zip(STATE_NAMES, STATE_UNITS, STATE_DESCRIPTIONS)):
            der_unit = DERIVATIVE_UNITS[unit]
            used_units.add(der_unit)
            self.register_variable(Float64(DERIVATIVE_NAMES[i], causality=Fmi3Causality.local,
                                           variability=Fmi3Variability.continuous, initial=Fmi3Initial.calculated,
                                           description=f"time derivative of the {d} (eqs. 1-2)", unit=der_unit,
                                           derivative=state_vrs[n], getter=self._derivative_getter(i)))
            self._getters.append(self._derivative_getter(i))
            self._int_getters.append(None)
        # FMI 3.0 wants exactly one independent variable
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, description="simulation time",
                                       unit="s", getter=lambda: self.time))
        self._getters.append(lambda: self.time)
        self._int_getters.append(None)
        used_units.add("s")
        self.register_units([Unit(u, **UNITS[u]) for u in sorted(used_units)])

    # -- helpers ---------------------------------------------------------------
    def _relay_log(self, msg: str, status: int = 0, category: str | None = None, debug: Any = None) -> None:
        self.log(msg, Fmi3Status(int(status)), category)

    def _derivative_getter(self, i: int) -> Any:
        return lambda: self._derivatives()[i]

    def _changed(self, forces: bool) -> None:
        """State, inputs or parameters changed: cached forces (if ``forces``) and ME outputs are stale."""
        if forces:
            self._forces = None
        if self.me:
            self._stale = True

    def _enter_me(self) -> None:
        if not self.me:
            self.me = True
            self._stale = True

    def _applied_forces(self) -> tuple[float, float, float, float, float] | None:
        """(tau_u, tau_r saturated, X = tau_u + f_u, Y = f_v, Nz = tau_r + f_r) as in the FMI 2.0 plant's step."""
        if self._forces is None:
            c = self.core
            if not c.check_finite(INPUT_NAMES, "input"):
                return None
            tu = saturate(c.tau_u, c.tau_u_max)
            tr = saturate(c.tau_r, c.tau_r_max)
            self._forces = (tu, tr, tu + c.f_u, c.f_v, tr + c.f_r)
        return self._forces

    def _derivatives(self) -> tuple[float, ...]:
        """d/dt [x, y, psi, u, v, r] at the current state and inputs (eqs. 1-2); NaN after a failure."""
        c = self.core
        if c.failure or c.dyn is None:
            if not self._refused:
                self._refused = True
                self.log(f"{type(self).__name__}: refusing to evaluate the derivatives: {c.failure}",
                         Fmi3Status.error)
            return _NAN6
        f = self._applied_forces()
        if f is None:
            return _NAN6
        try:
            d = c.dyn.derivatives(c.psi, c.u, c.v, c.r, f[2], f[3], f[4])
        except BaseException as exc:  # noqa: BLE001  (e.g. cos(inf); nothing may escape into the binary)
            c.fail(f"derivatives at t = {self.time:.6g} s: {type(exc).__name__}: {exc}")
            return _NAN6
        for n, val in zip(DERIVATIVE_NAMES, d):
            if not math.isfinite(val):
                c.fail(f"{n} = {val!r} at t = {self.time:.6g} s (state x, y, psi, u, v, r = "
                       f"{c.x!r}, {c.y!r}, {c.psi!r}, {c.u!r}, {c.v!r}, {c.r!r})")
                return _NAN6
        return d

    def _refresh_me_outputs(self) -> None:
        self._stale = False
        c = self.core
        if c.failure or c.dyn is None:
            return
        f = self._applied_forces()
        if f is not None:
            c.tau_u_applied, c.tau_r_applied = f[0], f[1]
        c.compute_outputs()

    # -- FMI: life cycle ----------------------------------------------------------
    def enter_initialization_mode(self) -> None:
        self.core.enter_initialization_mode()  # re-initialises, which clears a latched failure
        self._refused = False
        self._changed(True)

    def exit_initialization_mode(self) -> None:
        self.core.exit_initialization_mode()
        self._refused = False
        self._changed(True)

    def do_step(self, current_time: float, step_size: float) -> bool:
        ok = self.core.do_step(current_time, step_size)
        if ok:
            self.time = current_time + step_size
        self._changed(False)
        return ok

    # -- FMI: variables -----------------------------------------------------------
    def get_float64(self, vrs: list[int]) -> list[float]:
        if self._stale:
            self._refresh_me_outputs()
        try:
            g = self._getters
            return [float(g[vr]()) for vr in vrs]
        except BaseException as exc:  # noqa: BLE001  (nothing may escape into the binary)
            self.core.fail(f"fmi3GetFloat64 {list(vrs)}: {type(exc).__name__}: {exc}")
            return [math.nan] * len(vrs)

    def get_int32(self, vrs: list[int]) -> list[int]:
        try:
            g = self._int_getters
            return [int(g[vr]()) for vr in vrs]
        except BaseException as exc:  # noqa: BLE001
            self.core.fail(f"fmi3GetInt32 {list(vrs)}: {type(exc).__name__}: {exc}")
            return [0] * len(vrs)

    def set_float64(self, vrs: list[int], values: list[float]) -> None:
        if not self._settable.issuperset(vrs):
            bad = [self.vars[vr].name if vr in self.vars else str(vr) for vr in vrs if vr not in self._settable]
            self.core.fail(f"fmi3SetFloat64: {', '.join(bad)} cannot be set (not a Float64 input or parameter)")
            return
        self.core.set_real(vrs, values)  # the FMI 2.0 slave's path: guarded, Initialization Mode re-init
        self._changed(True)

    def set_int32(self, vrs: list[int], values: list[int]) -> None:
        self.core.guard("fmi3SetInt32", self.core.set_integer, vrs, values)
        self._changed(True)

    # -- FMI: Model Exchange ------------------------------------------------------
    def set_time(self, time: float) -> None:
        self._enter_me()
        self.time = time

    def get_number_of_continuous_states(self) -> int:
        return 6

    def get_continuous_states(self) -> list[float]:
        self._enter_me()
        c = self.core
        return [c.x, c.y, c.psi, c.u, c.v, c.r]

    def set_continuous_states(self, values: list[float]) -> None:
        self._enter_me()
        c = self.core
        if len(values) == 6:
            c.x, c.y, c.psi, c.u, c.v, c.r = values
        else:
            c.fail(f"fmi3SetContinuousStates: {len(values)} values given, the plant has 6 states")
        self._stale = True

    def get_continuous_state_derivatives(self) -> list[float]:
        self._enter_me()
        return list(self._derivatives())

    def update_discrete_states(self) -> DiscreteStatesUpdate:
        self._enter_me()
        return DiscreteStatesUpdate(terminateSimulation=bool(self.core.failure))

    # -- FMI: FMU state -----------------------------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        state = self.core.guard("fmi3GetFMUState", self.core._get_fmu_state, default=None)
        if state is None:
            return {"failure": self.core.failure or "fmi3GetFMUState failed"}
        state["time"] = self.time
        return state

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self.core._set_fmu_state(state)  # guarded; a corrupt state latches a failure
        t = state.get("time") if isinstance(state, dict) else None
        if isinstance(t, (int, float)):
            self.time = float(t)
        self._refused = False
        self._changed(True)

    _fmu_state_from_bytes = staticmethod(VesselPlant._fmu_state_from_bytes)
