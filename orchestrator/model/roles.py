"""The parts a closed-loop run is made of, and the names our FMUs give their signals.

A run has four roles (:data:`ROLES`, in the Gauss-Seidel order of a scenario: the controller
first).  The plant's start state is six parameters (:data:`STATE0_NAMES`), its inputs and outputs
the names of :data:`PLANT_INPUTS` and :data:`PLANT_OUTPUTS`; a third-party FMU is presented under
these names by a mapping (:mod:`orchestrator.model.mapping`).
"""

from __future__ import annotations

#: the roles of a closed-loop scenario, in the order a Gauss-Seidel step calls them
ROLES = ("controller", "plant", "reference", "disturbance")
#: the plant's start-state parameters: x, y [m], psi [rad], u, v [m/s], r [rad/s]
STATE0_NAMES = ("x0", "y0", "psi0", "u0", "v0", "r0")
#: the plant's inputs [N, N.m] and outputs (eta [m, m, rad] and nu [m/s, m/s, rad/s])
PLANT_INPUTS, PLANT_OUTPUTS = ("tau_u", "tau_r"), ("x", "y", "psi", "u", "v", "r")
