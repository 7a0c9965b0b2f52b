"""One PythonFMU wrapper for every control law of :mod:`controller_fmu` (thin by design).

It serves any class that follows :class:`controller_fmu.contract.ControlLaw`: the variables below
are derived from the law's declarations, and the per-step work is one ``law.step``.

Variables (units in the model description):

* inputs: the measurement ``x, y, psi, u, v, r`` and the reference
  ``x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot``;
* outputs: ``tau_u`` [N], ``tau_r`` [N.m] and the law's monitors
  (``x_e``, ``y_e``, sliding surfaces, desired velocities, adaptive estimates, and the paper laws'
  ``tau_u_demand``, ``tau_r_demand``: the command before the law's own saturation, so windup shows);
* parameters: the law's gains (default: the paper's preset for C-Ranger and
  the linear path), its integer options, ``W`` (relative model inaccuracy
  bound), ``s23``, and the *nominal* model the controller believes: the same
  names as the plant's parameters (``m11``, ``X_u``, ..., ``tau_u_max``), by
  default C-Ranger's data file.

Timing: ``doStep(t_k, h)`` reads the inputs at t_k, outputs the command for
[t_k, t_k + h] and advances the law's internal state to t_k + h.  A master that
steps the controller before the plant (Gauss-Seidel) applies it with no extra
delay; a Jacobi master (libcosim) applies it one step later.  At the end of
initialisation the outputs already hold the command for the initial inputs.

The law's internal state (its ``STATES``) is serialised with the FMU state and checked by
``law.state_from`` when it is set again; ``fmi2Reset`` restores the initial state
(``law.reset()``) and the parameters' start values.
"""

from __future__ import annotations

import math
from typing import Any

from pythonfmu.default_experiment import DefaultExperiment

from ._plant import (
    INPUT,
    MODEL_PARAMETER_NAMES,
    OUTPUT,
    PARAMETER,
    PARAMETER_DESCRIPTIONS,
    PARAMETER_UNITS,
    IqvSlave,
    ParameterError,
    load_vehicle,
)
from .common import MEAS_DOC, MEAS_NAMES, MEAS_UNITS, REF_DOC, REF_NAMES, REF_UNITS
from .contract import COMMANDS, INPUTS
from .laws import gain_preset, law_class


class ControllerSlave(IqvSlave):
    """Tracking controller FMU; ``LAW`` names the module in :mod:`controller_fmu` (set per FMU)."""

    LAW = "bsiqv"
    #: nominal model and gain preset used for the start values
    DEFAULT_VEHICLE = "cranger"
    DEFAULT_TRAJECTORY = "linear"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=80.0, step_size=0.05)
    hidden_state = ("xc",)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.law_class = law_class(self.LAW)
        L = self.law_class
        self.description = f"{L.TITLE} tracking controller (iqv-cosim)"
        nominal = load_vehicle(self.resource_path("plant_fmu", "data", f"{self.DEFAULT_VEHICLE}.json"))
        self.nominal_base = nominal
        gains = gain_preset(self.LAW, self.DEFAULT_VEHICLE, self.DEFAULT_TRAJECTORY, self.resource_path())
        for n in L.GAINS:
            setattr(self, n, gains[n])
        for n, (default, _doc) in L.OPTIONS.items():
            setattr(self, n, int(default))
        self.W = 0.2
        self.s23 = 1
        for n, val in nominal.numeric().items():
            setattr(self, n, val)
        for n in INPUTS + COMMANDS:
            setattr(self, n, 0.0)
        for n in L.MONITORS:
            setattr(self, n, 0.0)
        self.law: Any = None
        #: the law's state (its STATES), serialised with the FMU state; None until the first start()
        self.xc: tuple[float, ...] | None = None

        for n, unit, doc in zip(MEAS_NAMES, MEAS_UNITS, MEAS_DOC):
            self.declare(n, INPUT, unit, doc)
        for n, unit, doc in zip(REF_NAMES, REF_UNITS, REF_DOC):
            self.declare(n, INPUT, unit, doc)
        self.declare("tau_u", OUTPUT, "N", "commanded surge force for [t, t+h] (saturated by the law)")
        self.declare("tau_r", OUTPUT, "N.m", "commanded yaw moment for [t, t+h] (saturated by the law)")
        for n in L.MONITORS:
            self.declare(n, OUTPUT, L.MONITOR_UNITS[n], L.MONITOR_DOC[n])
        for n in L.GAINS:
            self.declare(n, PARAMETER, L.GAIN_UNITS[n], L.GAIN_DOC[n])
        for n, (_default, doc) in L.OPTIONS.items():
            self.declare(n, PARAMETER, None, doc, integer=True)
        self.declare("W", PARAMETER, "1", "relative model-inaccuracy bound of the nominal parameters")
        self.declare("s23", PARAMETER, None,
                     "sign of m13 in c23 = m11 u + s23 m13 r (same as the plant): +1 Fossen, -1 paper print",
                     integer=True)
        for n in MODEL_PARAMETER_NAMES:
            self.declare(n, PARAMETER, PARAMETER_UNITS[n], "nominal (controller's) " + PARAMETER_DESCRIPTIONS[n])
        self._initialise()

    def rebuild(self) -> None:
        L = self.law_class
        try:
            nominal = self.nominal_base.replace(**{n: getattr(self, n) for n in MODEL_PARAMETER_NAMES})
            options = {n: int(getattr(self, n)) for n in L.OPTIONS}
            self.law = L(nominal, {n: getattr(self, n) for n in L.GAINS}, W=self.W, s23=self.s23, **options)
        except (ParameterError, ValueError) as exc:
            self.law = None
            self.fail(str(exc))
            return
        if self.xc is not None:  # a state being restored (fmi2SetFMUstate), or the last run's before start()
            try:
                self.xc = self.law.state_from(self.xc)
            except (TypeError, ValueError) as exc:
                self.fail(f"FMU state: {exc}")

    def start(self) -> None:
        self.xc = self.law.reset()

    def _sample(self) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
        """The inputs (measurement, reference), or None after :meth:`fail` naming a non-finite one."""
        meas = (self.x, self.y, self.psi, self.u, self.v, self.r)
        ref = (self.x_d, self.y_d, self.xd_dot, self.yd_dot, self.xd_ddot, self.yd_ddot)
        if not math.isfinite(sum(meas) + sum(ref)) and not self.check_finite(INPUTS, "input"):
            return None
        return meas, ref

    def _publish(self, tau_u: float, tau_r: float, monitors: tuple[float, ...]) -> None:
        self.tau_u, self.tau_r = tau_u, tau_r
        for n, val in zip(self.law_class.MONITORS, monitors):
            setattr(self, n, val)

    def compute_outputs(self) -> None:
        # the command for the current inputs, without advancing the state (initialisation)
        sample = self._sample()
        if sample is not None:
            out = self.law.step(*sample, self.xc, 0.0)
            self._publish(out.tau_u, out.tau_r, out.monitors)

    def advance(self, current_time: float, step_size: float) -> bool:
        sample = self._sample()
        if sample is None:
            return False
        out = self.law.step(*sample, self.xc, step_size)
        values = (out.tau_u, out.tau_r, *out.state, *out.monitors)
        if not math.isfinite(sum(values)) and not all(math.isfinite(v) for v in values):
            return self.fail(f"the control law produced a non-finite value at t = {current_time:.6g} s "
                             f"(tau_u={out.tau_u!r}, tau_r={out.tau_r!r}, state={dict(out.state._asdict())})")
        self.xc = out.state
        self._publish(out.tau_u, out.tau_r, out.monitors)
        return True
