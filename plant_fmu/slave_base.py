"""Shared PythonFMU scaffolding for every iqv-cosim FMU (plant, controllers, sources).

What PythonFMU 0.7.0 does not do and we need (``docs/design.md``, section 8):

* units: PythonFMU has no unit API, so :meth:`IqvSlave.declare` records a unit
  per variable and the build step (``orchestrator.build.targets``) writes them into
  ``modelDescription.xml`` together with ``UnitDefinitions`` (:data:`UNITS`);
* errors: a Python exception in any callback becomes ``fmi2Fatal`` and freeing
  such an instance can crash the host (docs/design.md, trap F6).  So slaves never raise for
  bad input: :meth:`IqvSlave.fail` logs the reason with status ``error``,
  latches it, and ``do_step`` returns ``False`` (``fmi2Discard``), which
  masters report and can terminate and free safely;
* FMU state: PythonFMU serialises registered variables only (docs/design.md, trap F4); names
  listed in ``hidden_state`` are added, and :meth:`IqvSlave.rebuild` re-derives
  caches after a restore;
* the exit order: an FMU built without the loader shim gets the fix of trap F12 from
  :mod:`plant_fmu.exit_order` at its first instantiation.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from . import DIVERGED_LOG_CATEGORY
from .exit_order import order_pythonfmu_exit

#: FMI unit name -> SI base-unit exponents (FMI 2.0 §2.2.2 BaseUnit attributes).
UNITS: dict[str, dict[str, int]] = {
    "s": {"s": 1},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s2": {"rad": 1, "s": -2},
    "1/s": {"s": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.s": {"kg": 1, "m": 1, "s": -1},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "kg": {"kg": 1},
    "kg.m": {"kg": 1, "m": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "kg/s": {"kg": 1, "s": -1},
    "kg/m": {"kg": 1, "m": -1},
    "kg.m/s": {"kg": 1, "m": 1, "s": -1},
    "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
    "m/N": {"kg": -1, "s": 2},                       # BS-IQV's mu1: dw1_hat/dt = |S1|/mu1 (eq. 46)
    "rad/(N.m)": {"rad": 1, "kg": -1, "m": -2, "s": 2},  # BS-IQV's mu2
    "1": {},
}

_GLOBALS_KEPT_ALIVE: list[dict[str, Any]] = []

PARAMETER = Fmi2Causality.parameter
INPUT = Fmi2Causality.input
OUTPUT = Fmi2Causality.output


class IqvSlave(Fmi2Slave):
    """Base class of all iqv-cosim slaves: declared units, latched errors, full FMU state.

    Subclasses set attributes, then call :meth:`declare` for each variable,
    implement :meth:`rebuild` (derive caches from parameters; may call
    :meth:`fail`) and :meth:`compute_outputs`, and do their work in
    :meth:`advance`, returning ``False`` after :meth:`fail` to stop.
    """

    author = "iqv-cosim developers"
    license = "MIT"
    log_categories = {**Fmi2Slave.log_categories,
                      DIVERGED_LOG_CATEGORY: "an error that is a divergence: a state or output left the finite range"}
    #: attribute names that are state but not FMI variables (serialised too)
    hidden_state: tuple[str, ...] = ()
    #: name of the vendored library inside resources/ (set by the generated FMU script)
    RESOURCE_LIB = ""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        # Work around a reference-count bug of the PythonFMU 0.7.0 binary: every instantiation
        # releases one reference to the FMU script module's globals too many (measured: the
        # globals dict of a module without functions was freed on the first instantiation and
        # the second one crashed).  Hold one reference per instance for the life of the process.
        module = sys.modules.get(type(self).__module__)
        if module is not None:
            _GLOBALS_KEPT_ALIVE.append(module.__dict__)
        # PythonFMU prepends this instance's resources/ to sys.path and never removes it (trap F2):
        # one entry per instance in a long-lived process, most of them deleted folders.  The vendored
        # library is imported by now (modules are cached), so the entry has done its job.
        res = kwargs.get("resources")
        if res and kwargs.get("instance_name") != "dummyInstance":  # PythonFMU's builder removes its own entry
            while res in sys.path:
                sys.path.remove(res)
            order_pythonfmu_exit(res)  # only an FMU built without the loader shim (trap F12)
        self.units: dict[str, str] = {}
        self.failure = ""
        self.in_initialization = False
        #: value reference -> attribute name, per FMI type (the fast accessors below use them)
        self._names: dict[type, dict[int, str]] = {Real: {}, Integer: {}}
        #: value references of the inputs, per FMI type (setting only inputs in Initialization Mode
        #: recomputes the outputs, not the parameters' caches: see :meth:`_after_set`)
        self._inputs: dict[type, set[int]] = {Real: set(), Integer: set()}
        #: the FMU state was set since the last :meth:`_initialise` (leaving Initialization Mode derives again;
        #: parameters are derived when set in it, and on entering it)
        self._changed = True

    def resource_path(self, *parts: str) -> Path:
        """A file of the vendored library: in this instance's ``resources/`` when running in an
        FMU, next to the package sources otherwise (the build's probe instance, direct use).

        Module-relative paths are not safe inside an FMU: a module cached in ``sys.modules``
        still points at the first instance's unzip directory, which a master may have deleted.
        """
        res = getattr(self, "resources", None)
        if res and self.RESOURCE_LIB:
            return Path(res) / self.RESOURCE_LIB / Path(*parts)
        return Path(__file__).resolve().parents[1] / Path(*parts)

    # -- declaration -----------------------------------------------------
    # PythonFMU's variable table (``vars``: value reference -> ScalarVariable with a getter and a setter bound to
    # this instance) is made when it is first read: by the build's XML, the FMU state, a probe.  Stepping never
    # reads it (the accessors below use ``_names``), and fmi2Reset makes a new slave (its ``__init__`` again),
    # so a warm campaign worker's next case no longer builds ~70 variable objects per FMU it does not use.
    @property
    def vars(self) -> dict[int, Any]:
        d = self.__dict__
        if d.get("_pending"):
            pending, d["_pending"] = d["_pending"], []
            for cls, name, kwargs in pending:  # in declaration order: the value references stay len(vars)
                Fmi2Slave.register_variable(self, cls(name, **kwargs))
        return d["_vars_table"]

    @vars.setter
    def vars(self, table: dict[int, Any]) -> None:  # Fmi2Slave.__init__ sets an empty table
        self.__dict__["_vars_table"] = table
        self.__dict__["_pending"] = []

    def register_variable(self, var: Any, nested: bool = True) -> None:
        self.vars  # noqa: B018  (the declared variables first, so that value references keep their order)
        super().register_variable(var, nested)

    def declare(self, name: str, causality: Fmi2Causality, unit: str | None, description: str,
                integer: bool = False) -> None:
        """Register ``name`` (attribute must exist) with a causality, a unit and a description.

        Parameters are ``fixed``; inputs and outputs are ``continuous`` Reals
        (``discrete`` for Integers), and outputs are ``initial="exact"`` so that
        ``fmpy validate`` needs no InitialUnknowns (docs/design.md, trap F3).
        """
        if causality == PARAMETER:
            variability = Fmi2Variability.fixed
        else:
            variability = Fmi2Variability.discrete if integer else Fmi2Variability.continuous
        initial = Fmi2Initial.exact if causality == OUTPUT else None
        cls = Integer if integer else Real
        d = self.__dict__
        if not hasattr(self, name):
            raise AttributeError(f"declare({name!r}): set the attribute first")
        # the value reference register_variable will give it (declared variables wait in _pending)
        vr = len(d["_vars_table"]) + len(d["_pending"])
        self._names[cls][vr] = name
        if causality == INPUT:
            self._inputs[cls].add(vr)
        d["_pending"].append((cls, name, {"causality": causality, "variability": variability, "initial": initial,
                                          "description": description}))
        if not integer:
            if unit not in UNITS:
                raise KeyError(f"unit {unit!r} of {name} is not in plant_fmu.slave_base.UNITS")
            self.units[name] = unit

    # -- errors ----------------------------------------------------------
    def fail(self, message: str, category: str | None = None) -> bool:
        """Latch a failure: log it with status error (under ``category``, if given) and return ``False``.

        ``category`` :data:`~plant_fmu.DIVERGED_LOG_CATEGORY` says that the failure is a divergence.
        """
        if not self.failure:
            self.failure = message
        self.log(f"{self.__class__.__name__}: {message}", status=Fmi2Status.error, category=category)
        return False

    def check_finite(self, names: tuple[str, ...], what: str) -> bool:
        """``fail`` naming the first attribute in ``names`` that is NaN or infinite."""
        for n in names:
            val = getattr(self, n)
            if not math.isfinite(val):
                return self.fail(f"{what} {n} = {val!r} is not finite")
        return True

    # -- life cycle ------------------------------------------------------
    def rebuild(self) -> None:
        """Derive caches from the parameters (called at initialisation and after a state restore)."""

    def start(self) -> None:
        """Set the internal state to its initial value (called at initialisation only)."""

    def compute_outputs(self) -> None:
        """Refresh the outputs from the current state and inputs."""

    def advance(self, current_time: float, step_size: float) -> bool:
        """One communication step; return ``False`` (after :meth:`fail`) to stop."""
        return True

    def guard(self, what: str, fn: Any, *args: Any, default: Any = None) -> Any:
        """Call ``fn(*args)``; turn any exception into :meth:`fail` (an exception would be fmi2Fatal).

        ``KeyboardInterrupt`` included: a Ctrl-C that lands inside a callback ends this call with an
        error status the host can handle, instead of an fmi2Fatal after which the instance cannot be
        freed (docs/design.md, trap F6).
        """
        try:
            return fn(*args)
        except BaseException as exc:  # noqa: BLE001  (nothing may escape into the C++ wrapper)
            self.fail(f"{what}: {type(exc).__name__}: {exc}")
            return default

    def enter_initialization_mode(self) -> None:
        self.guard("initialisation", self._initialise)
        self.in_initialization = True

    def exit_initialization_mode(self) -> None:
        self.in_initialization = False
        if self.failure or self._changed:  # else the outputs are those of the current inputs (_after_set)
            self.guard("initialisation", self._initialise)

    # -- variable access: one dict lookup per value, every failure latched, never an exception ----
    def _get(self, cls: type, what: str, vrs: list[int]) -> list[Any]:
        names, values = self._names[cls], self.__dict__
        try:
            return [values[names[vr]] for vr in vrs]
        except BaseException:  # noqa: BLE001
            bad = [vr for vr in vrs if vr not in names]
            self.fail(f"{what}: value reference(s) {bad} are not {cls.__name__} variables of this FMU" if bad
                      else f"{what}: cannot read {[names[vr] for vr in vrs]}")
            return [0] * len(vrs)

    def _set(self, cls: type, what: str, vrs: list[int], values: list[Any]) -> None:
        names, attrs = self._names[cls], self.__dict__
        try:
            for vr, value in zip(vrs, values):
                attrs[names[vr]] = value
        except BaseException:  # noqa: BLE001
            bad = [vr for vr in vrs if vr not in names]
            self.fail(f"{what}: value reference(s) {bad} are not {cls.__name__} variables of this FMU")

    def get_real(self, vrs: list[int]) -> list[float]:
        return self._get(Real, "fmi2GetReal", vrs)

    def get_integer(self, vrs: list[int]) -> list[int]:
        return self._get(Integer, "fmi2GetInteger", vrs)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        self.fail(f"fmi2GetBoolean: this FMU has no Boolean variables (value references {list(vrs)})")
        return [False] * len(vrs)

    def get_string(self, vrs: list[int]) -> list[str]:
        self.fail(f"fmi2GetString: this FMU has no String variables (value references {list(vrs)})")
        return [""] * len(vrs)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._set(Integer, "fmi2SetInteger", vrs, values)
        if self.in_initialization:
            self._after_set(Integer, vrs)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        self.fail(f"fmi2SetBoolean: this FMU has no Boolean variables (value references {list(vrs)})")

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        self.fail(f"fmi2SetString: this FMU has no String variables (value references {list(vrs)})")

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        self._set(Real, "fmi2SetReal", vrs, values)
        if self.in_initialization:  # (the per-step path: nothing else)
            self._after_set(Real, vrs)

    def _after_set(self, cls: type, vrs: list[int]) -> None:
        """In Initialization Mode the outputs follow the inputs and parameters, so that a master's initial
        fixed-point exchange (libcosim iterates it) converges to consistent values.

        A parameter re-derives everything (:meth:`_initialise`).  Only inputs: the outputs are computed again
        from the same caches and initial state, which depend on the parameters only (no step is taken in
        Initialization Mode), as :meth:`_initialise` would give them, without rebuilding the caches (the
        master sets each FMU's inputs once per source).  After a failure everything is derived again.
        (Parameters set before Initialization Mode are derived on entering it.)
        """
        inputs = self._inputs[cls]
        if self.failure or not all(vr in inputs for vr in vrs):
            self.guard("initialisation", self._initialise)
        else:
            self.guard("initialisation", self.compute_outputs)

    def _initialise(self) -> None:
        # outputs are needed in Initialization Mode by some masters (docs/design.md, trap F7)
        self._changed = False
        self.failure = ""
        self.rebuild()
        if not self.failure:
            self.start()
        if not self.failure:
            self.compute_outputs()

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.failure:
            self.log(f"{self.__class__.__name__}: refusing to step: {self.failure}", status=Fmi2Status.error)
            return False
        if not 0.0 < step_size < math.inf:
            return self.fail(f"communication step size {step_size!r} must be > 0")
        try:  # the per-step path: no message is formatted unless something failed
            return bool(self.advance(current_time, step_size))
        except BaseException as exc:  # noqa: BLE001  (nothing may escape into the C++ wrapper)
            return self.fail(f"doStep at t = {current_time:.6g} s (state left at the last good step): "
                             f"{type(exc).__name__}: {exc}")

    # -- FMU state (get/set/serialize) -------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        state = super()._get_fmu_state()
        state["failure"] = self.failure
        for n in self.hidden_state:
            state[n] = getattr(self, n)
        return state

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        def restore() -> None:
            self._changed = True
            super(IqvSlave, self)._set_fmu_state(state)
            failure = self.failure
            self.rebuild()
            self.failure = failure or self.failure
        self.guard("fmi2SetFMUstate", restore)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        try:
            out = json.loads(state.decode("utf-8"))
            if not isinstance(out, dict):
                raise ValueError("not a JSON object")
            return out
        except (ValueError, UnicodeDecodeError) as exc:  # setting this state latches the failure
            return {"failure": f"cannot deserialize an FMU state: {exc}"}
