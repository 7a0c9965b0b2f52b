"""The vessel plant as a PythonFMU co-simulation slave (one FMU per vehicle).

The slave is a thin wrapper around the kernels of :mod:`plant_fmu.kernels` (with the
constants of :class:`plant_fmu.model.VesselDynamics`; compiled when numba is installed in the
host, pure Python otherwise): it holds the state [x, y, psi, u, v, r], saturates the commanded
force and torque (the actuator limits live in the plant, as in the paper), and advances with
fixed-step RK4, ``n_substeps`` substeps per communication step, holding commanded and
disturbance forces constant over the step.

Variables (units in the model description):

* inputs  ``tau_u`` [N], ``tau_r`` [N.m] (commanded), ``f_u``, ``f_v`` [N], ``f_r`` [N.m] (disturbance)
* outputs ``x``, ``y`` [m], ``psi`` [rad], ``u``, ``v`` [m/s], ``r`` [rad/s],
  ``tau_u_applied``, ``tau_r_applied`` (saturated force applied over the last step; 0 before the first),
  ``zeta1..3``, ``delta_zeta1..2`` (IQV, eq. 5), ``K``, ``K1..3`` [J]
* parameters: every model parameter of the vehicle data file, the initial
  state ``x0 .. r0``, ``n_substeps`` and ``s23`` (c23 sign, A3)

Bad input never raises (a Python exception is fmi2Fatal): parameters that
make M non-positive-definite, NaN/inf inputs, a non-positive step or substep
count and a non-finite state are logged with status error naming the
variable, and ``doStep`` returns fmi2Discard, keeping the last good state.
"""

from __future__ import annotations

import math
from typing import Any

from pythonfmu.default_experiment import DefaultExperiment

from . import DIVERGED_LOG_CATEGORY
from .initial_state import PAPER_INITIAL_STATE
from .kernels import vessel_observe, vessel_step
from .model import VesselDynamics, saturate
from .slave_base import INPUT, OUTPUT, PARAMETER, IqvSlave
from .vehicles import (
    MODEL_PARAMETER_NAMES,
    PARAMETER_DESCRIPTIONS,
    PARAMETER_UNITS,
    ParameterError,
    load_vehicle,
)

STATE_NAMES = ("x", "y", "psi", "u", "v", "r")
STATE_UNITS = ("m", "m", "rad", "m/s", "m/s", "rad/s")
STATE_DESCRIPTIONS = ("north/x position", "east/y position", "heading", "surge velocity",
                      "sway velocity", "yaw rate")
INPUT_NAMES = ("tau_u", "tau_r", "f_u", "f_v", "f_r")
OUTPUT_NAMES = STATE_NAMES + ("tau_u_applied", "tau_r_applied", "zeta1", "zeta2", "zeta3",
                              "delta_zeta1", "delta_zeta2", "K", "K1", "K2", "K3")


class VesselPlant(IqvSlave):
    """3-DOF vessel plant of Herman (2025), eqs. (1)-(2); subclassed once per vehicle."""

    #: name of the vehicle data file in plant_fmu/data (set by the generated FMU script)
    VEHICLE = "cranger"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=80.0, step_size=0.05)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        vehicle = load_vehicle(self.resource_path("plant_fmu", "data", f"{self.VEHICLE}.json"))
        self.vehicle = vehicle
        self.description = f"3-DOF plant: {vehicle.title}"
        for n, val in vehicle.numeric().items():
            setattr(self, n, val)
        for n, val in zip(("x0", "y0", "psi0", "u0", "v0", "r0"), PAPER_INITIAL_STATE):
            setattr(self, n, val)
        self.n_substeps = 10
        self.s23 = 1
        for n in INPUT_NAMES:
            setattr(self, n, 0.0)
        for n in OUTPUT_NAMES:
            setattr(self, n, 0.0)
        self.dyn: VesselDynamics | None = None

        for n in MODEL_PARAMETER_NAMES:
            self.declare(n, PARAMETER, PARAMETER_UNITS[n], PARAMETER_DESCRIPTIONS[n])
        for n, unit, d in zip(STATE_NAMES, STATE_UNITS, STATE_DESCRIPTIONS):
            self.declare(n + "0", PARAMETER, unit, f"initial {d}")
        self.declare("n_substeps", PARAMETER, None, "RK4 substeps per communication step (>= 1)",
                     integer=True)
        self.declare("s23", PARAMETER, None,
                     "sign of m13 in c23 = m11 u + s23 m13 r: +1 Fossen (default), -1 paper print",
                     integer=True)
        self.declare("tau_u", INPUT, "N", "commanded surge force (saturated to tau_u_max)")
        self.declare("tau_r", INPUT, "N.m", "commanded yaw moment (saturated to tau_r_max)")
        self.declare("f_u", INPUT, "N", "external surge disturbance force, added to tau")
        self.declare("f_v", INPUT, "N", "external sway disturbance force")
        self.declare("f_r", INPUT, "N.m", "external yaw disturbance moment")
        for n, unit, d in zip(STATE_NAMES, STATE_UNITS, STATE_DESCRIPTIONS):
            self.declare(n, OUTPUT, unit, d)
        self.declare("tau_u_applied", OUTPUT, "N", "surge force applied over the last step (saturated)")
        self.declare("tau_r_applied", OUTPUT, "N.m", "yaw moment applied over the last step (saturated)")
        self.declare("zeta1", OUTPUT, "m/s", "inertial quasi-velocity zeta1 = u - Phi13 r (eq. 5)")
        self.declare("zeta2", OUTPUT, "m/s", "inertial quasi-velocity zeta2 = v - Phi23 r (eq. 5)")
        self.declare("zeta3", OUTPUT, "rad/s", "inertial quasi-velocity zeta3 = r (eq. 5)")
        self.declare("delta_zeta1", OUTPUT, "m/s", "zeta1 - u")
        self.declare("delta_zeta2", OUTPUT, "m/s", "zeta2 - v")
        self.declare("K", OUTPUT, "J", "kinetic energy K = K1 + K2 + K3 = nu^T M nu / 2")
        self.declare("K1", OUTPUT, "J", "K1 = N1 zeta1^2 / 2")
        self.declare("K2", OUTPUT, "J", "K2 = N2 zeta2^2 / 2")
        self.declare("K3", OUTPUT, "J", "K3 = N3 zeta3^2 / 2")
        self._initialise()  # outputs start at the initial state (XML start values = first outputs)

    # -- life cycle ----------------------------------------------------------
    def rebuild(self) -> None:
        try:
            p = self.vehicle.replace(**{n: getattr(self, n) for n in MODEL_PARAMETER_NAMES})
        except ParameterError as exc:
            self.dyn = None
            self.fail(str(exc))
            return
        if self.n_substeps < 1:
            self.fail(f"parameter n_substeps = {self.n_substeps} must be >= 1")
            return
        if self.s23 not in (1, -1):
            self.fail(f"parameter s23 = {self.s23} must be +1 or -1")
            return
        self.check_finite(("x0", "y0", "psi0", "u0", "v0", "r0"), "initial state")
        self.dyn = VesselDynamics(p, self.s23)

    def start(self) -> None:
        self.x, self.y, self.psi = self.x0, self.y0, self.psi0
        self.u, self.v, self.r = self.u0, self.v0, self.r0
        self.tau_u_applied = 0.0  # no force has been applied before the first step
        self.tau_r_applied = 0.0

    def compute_outputs(self) -> None:
        assert self.dyn is not None  # rebuilt from valid parameters (the base class steps no failed instance)
        u, v, r = self.u, self.v, self.r
        (self.zeta1, self.zeta2, self.zeta3, self.K, self.K1, self.K2, self.K3) = vessel_observe(
            self.dyn.kernel_constants, u, v, r)
        self.delta_zeta1 = self.zeta1 - u
        self.delta_zeta2 = self.zeta2 - v

    def advance(self, current_time: float, step_size: float) -> bool:
        tau_u, tau_r, f_u, f_v, f_r = self.tau_u, self.tau_r, self.f_u, self.f_v, self.f_r
        if not math.isfinite(tau_u + tau_r + f_u + f_v + f_r) and not self.check_finite(INPUT_NAMES, "input"):
            return False
        tu = saturate(tau_u, self.tau_u_max)
        tr = saturate(tau_r, self.tau_r_max)
        assert self.dyn is not None  # (as in compute_outputs)
        try:
            new = vessel_step(self.dyn.kernel_constants, self.x, self.y, self.psi, self.u, self.v, self.r,
                              tu + f_u, f_v, tr + f_r, step_size, self.n_substeps)
        except (ValueError, OverflowError) as exc:  # pure Python: e.g. cos(inf) in an RK4 stage (compiled: nan)
            return self.fail(f"the state left the finite range in the step from t = {current_time:.6g} s "
                             f"({exc}; plant blew up; last finite state kept)", DIVERGED_LOG_CATEGORY)
        if not math.isfinite(sum(new)):
            for n, val in zip(STATE_NAMES, new):
                if not math.isfinite(val):
                    return self.fail(f"state {n} became {val!r} in the step from t = {current_time:.6g} s "
                                     f"(plant blew up; last finite state kept)", DIVERGED_LOG_CATEGORY)
        self.x, self.y, self.psi, self.u, self.v, self.r = new
        self.tau_u_applied, self.tau_r_applied = tu, tr
        self.compute_outputs()
        return True
