"""The reference FMU: the paper's desired trajectories (eqs. 56-57) and their derivatives.

Outputs are the values at the FMU's current time: at the end of initialisation
p_d(t0), after ``doStep(t, h)`` p_d(t + h).
"""

from __future__ import annotations

from typing import Any

from pythonfmu.default_experiment import DefaultExperiment

from ._plant import OUTPUT, PARAMETER, IqvSlave
from .common import REF_DOC, REF_NAMES, REF_UNITS
from .reference import path_at


class ReferenceSource(IqvSlave):
    """p_d(t), its velocity and acceleration for the linear (0) or complex (1) path."""

    default_experiment = DefaultExperiment(start_time=0.0, stop_time=80.0, step_size=0.05)
    hidden_state = ("time",)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.description = "Desired trajectory of Herman (2025), eqs. (56)-(57)"
        self.trajectory = 0
        self.t_start = 0.0
        self.x_off = 0.0
        self.y_off = 0.0
        self.time = 0.0
        for n in REF_NAMES:
            setattr(self, n, 0.0)
        self.declare("trajectory", PARAMETER, None, "0: linear path (eq. 56), 1: complex path (eq. 57)",
                     integer=True)
        self.declare("t_start", PARAMETER, "s", "time shift: the path is p_d(t - t_start)")
        self.declare("x_off", PARAMETER, "m", "offset added to x_d")
        self.declare("y_off", PARAMETER, "m", "offset added to y_d")
        for n, unit, doc in zip(REF_NAMES, REF_UNITS, REF_DOC):
            self.declare(n, OUTPUT, unit, doc)
        self._initialise()

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self.time = start_time

    def rebuild(self) -> None:
        if self.trajectory not in (0, 1):
            self.fail(f"parameter trajectory = {self.trajectory} must be 0 (linear) or 1 (complex)")
            return
        self.check_finite(("t_start", "x_off", "y_off"), "parameter")

    def compute_outputs(self) -> None:
        (self.x_d, self.y_d, self.xd_dot, self.yd_dot, self.xd_ddot, self.yd_ddot) = path_at(
            self.trajectory, self.time, self.t_start, self.x_off, self.y_off)

    def advance(self, current_time: float, step_size: float) -> bool:
        self.time = current_time + step_size
        self.compute_outputs()
        return True
