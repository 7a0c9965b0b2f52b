"""The disturbance FMU: the paper's time-varying f_u, f_v, f_r (§5.4) as a swappable source.

Outputs are the values at the FMU's current time: at the end of initialisation
f_d(t0), after ``doStep(t, h)`` f_d(t + h).  ``enabled = 0`` or ``scale = 0`` gives
zero; a user swaps in a current or wave model by replacing this FMU with one that
has the same three outputs.
"""

from __future__ import annotations

from typing import Any

from pythonfmu.default_experiment import DefaultExperiment

from .disturbance import paper_disturbance
from .slave_base import OUTPUT, PARAMETER, IqvSlave


class DisturbanceSource(IqvSlave):
    """f_d(t) of Herman (2025), §5.4."""

    default_experiment = DefaultExperiment(start_time=0.0, stop_time=80.0, step_size=0.05)
    hidden_state = ("time",)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.description = "Paper disturbance f_d(t) (Herman 2025, Sec. 5.4)"
        self.enabled = 1
        self.scale = 1.0
        self.time = 0.0
        self.f_u = self.f_v = self.f_r = 0.0
        self.declare("enabled", PARAMETER, None, "1: disturbance on, 0: off", integer=True)
        self.declare("scale", PARAMETER, "1", "factor on all three components")
        self.declare("f_u", OUTPUT, "N", "surge disturbance force 15 + 3 sin(0.05 t)")
        self.declare("f_v", OUTPUT, "N", "sway disturbance force 5 sin(0.02 t) - 1.5 cos(0.01 t)")
        self.declare("f_r", OUTPUT, "N.m", "yaw disturbance moment 5 sin(0.02 t) + cos(0.04 t)")
        self._initialise()

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self.time = start_time

    def rebuild(self) -> None:
        if self.enabled not in (0, 1):
            self.fail(f"parameter enabled = {self.enabled} must be 0 or 1")
        self.check_finite(("scale",), "parameter")

    def compute_outputs(self) -> None:
        self.f_u, self.f_v, self.f_r = paper_disturbance(self.time, self.scale * self.enabled)

    def advance(self, current_time: float, step_size: float) -> bool:
        self.time = current_time + step_size
        self.compute_outputs()
        return True
