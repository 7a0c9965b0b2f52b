"""The runs of the paper suite (``iqv-paper``): which cases, their names and their scenarios.

3 controllers x {C-Ranger, ROPOS Case 1, ROPOS Case 2} x {linear 80 s, complex 120 s}, with the
paper's gains, limits, disturbance and W = 0.2 (Herman 2025, §5-§7), every controller started from the
calibrated ψ0 (:mod:`orchestrator.paper.start`; a case gives no x0), plus the runs the report needs as
evidence: the symmetric twins, the whole set again at a 0.005 s communication step, anti-windup, the
Δ/Π22 alternative, BS-IQV's option (b) and literal Λ2, and the main cases and twins from the former default
ψ0 = π/4 and from the per-controller fit (the calibration's sensitivity).

A run's name is ``<tag>/<vehicle>-<controller>-<trajectory>`` (e.g. ``main/cranger-bsiqv-linear``); the
report finds its runs by these names.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from controller_fmu.laws import law_names, law_title
from plant_fmu.initial_state import PAPER_INITIAL_STATE

from ..model.scenario import Scenario
from ..paper.start import sensitivity_psi0
from ..results.metrics import TABLE_INDICES

CONTROLLERS = law_names()
TITLES = {c: law_title(c) for c in CONTROLLERS}
VEHICLES = ("cranger", "ropos_c1", "ropos_c2")
VEHICLE_TITLES = {"cranger": "C-Ranger", "ropos_c1": "ROPOS Case 1", "ropos_c2": "ROPOS Case 2"}
TRAJECTORIES = ("linear", "complex")
INDICES = TABLE_INDICES  # the six indices of Tables 2-4 (results.metrics is their one definition)
ENERGIES = ("mean_K", "mean_K1", "mean_K2", "mean_K3")
#: the share of the horizon at its end over which "steady" quantities are averaged
LATE = 0.25
#: a run tracks when its late mean position error is below this [m] (Table 5's a(v), the calibration's constraint)
SETTLED_POSITION_ERROR = 0.10
#: the initial state of the "pi4" evidence runs: the former default for every controller (psi0 = pi/4)
PSI0_PI_4 = tuple(PAPER_INITIAL_STATE)


@dataclasses.dataclass(frozen=True)
class Case:
    """One run of the suite."""

    vehicle: str
    controller: str
    trajectory: str
    h: float = 0.05
    overrides: tuple[tuple[str, float], ...] = ()   #: (name, value) pairs, as --set name=value
    x0: tuple[float, ...] | None = None
    tag: str = "main"

    @property
    def name(self) -> str:
        return f"{self.tag}/{self.vehicle}-{self.controller}-{self.trajectory}"

    def scenario(self) -> Scenario:
        """The iqv-cosim scenario of this run."""
        fields: dict[str, Any] = dict(plant=f"{self.vehicle}.fmu", controller=f"{self.controller}.fmu",
                                      trajectory=self.trajectory, h=self.h, overrides=dict(self.overrides))
        if self.x0 is not None:
            fields["x0"] = self.x0
        return Scenario(**fields)


def main_cases(h: float = 0.05, tag: str = "main") -> list[Case]:
    """The paper's 18 cases."""
    return [Case(v, c, t, h, tag=tag) for t in TRAJECTORIES for v in VEHICLES for c in CONTROLLERS]


def evidence_cases() -> list[Case]:
    """The runs behind the report's explanations (symmetric twins, 0.005 s, variations)."""
    cases = [Case(v, c, t, tag="sym") for t in TRAJECTORIES for v in ("cranger_sym", "ropos_c1_sym")
             for c in CONTROLLERS]
    # a 0.005 s communication step with the same 0.005 s RK4 step inside the plant
    cases += [dataclasses.replace(c, h=0.005, overrides=(("plant.n_substeps", 1.0),), tag="h0005")
              for c in main_cases()]
    cases += [Case(v, "bsiqv", t, overrides=(("controller.anti_windup", 1.0),), tag="antiwindup")
              for t in TRAJECTORIES for v in VEHICLES]
    cases += [
        Case("ropos_c1", "bsiqv", "linear", overrides=(("controller.delta_sign", -1.0),), tag="deltasign"),
        Case("ropos_c1", "bsiqv", "complex", overrides=(("controller.delta_sign", -1.0),), tag="deltasign"),
        Case("cranger", "bsiqv", "linear", overrides=(("controller.delta_sign", -1.0),), tag="deltasign"),
    ]
    # the former default start psi0 = pi/4 for every controller (what the report compared before the calibration)
    cases += [dataclasses.replace(c, x0=PSI0_PI_4, tag="pi4") for c in main_cases()]
    cases += [dataclasses.replace(c, x0=PSI0_PI_4, tag="sym_pi4") for c in cases if c.tag == "sym"]
    # BS-IQV's readings of eq. (51)/A12 the calibrated result depends on: option (b), the literal Lambda2
    cases += [Case(v, "bsiqv", t, overrides=((name, 1.0),), tag=tag) for tag, name in
              (("zetadot_b", "controller.zeta_dot_method"), ("lambda2_literal", "controller.lambda2_literal"))
              for t in TRAJECTORIES for v in VEHICLES]
    # the per-controller fit (the calibration's sensitivity): each controller from its own psi0
    own = {c: sensitivity_psi0(c) for c in CONTROLLERS}
    for tag, base in (("perlaw", main_cases()), ("sym_perlaw", [c for c in cases if c.tag == "sym"])):
        cases += [dataclasses.replace(c, x0=_start(own[c.controller]), tag=tag) for c in base
                  if own[c.controller] is not None]
    return cases


def _start(psi0: float | None) -> tuple[float, ...]:
    x0 = list(PAPER_INITIAL_STATE)
    x0[2] = float(psi0) if psi0 is not None else x0[2]
    return tuple(x0)
