"""Our closed loop with the thruster FMU between controller and plant (Co-Simulation, our master).

:func:`thruster_cosimulation` takes a :class:`~orchestrator.model.scenario.Scenario` and inserts the
thruster: the scenario's own connections, with ``controller.tau_u -> plant.tau_u`` (and ``tau_r``)
replaced by ``controller.tau_u -> thruster.tau_u_cmd`` and ``thruster.tau_u -> plant.tau_u``.
Matching by name cannot do this (both the controller and the thruster have outputs ``tau_u``), so
the connections are explicit.  The Gauss-Seidel order is controller, thruster, plant, sources: the
thruster integrates [t_k, t_k + h] on the command for t_k and the plant gets the thrust at t_k + h,
so with the lag -> 0 (and no dead-band, no rate limit) the loop becomes the loop without it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from orchestrator.cosim.master import Connection, CoSimulation
from orchestrator.cosim.plan import build_cosimulation
from orchestrator.fmu.solvers import SolverOptions
from orchestrator.model.roles import ROLES
from orchestrator.model.scenario import Scenario

CHANNELS = ("tau_u", "tau_r")


def thruster_connections(connections: list[Connection]) -> list[Connection]:
    """The scenario's connections with the thruster inserted on ``tau_u`` and ``tau_r``."""
    out = []
    for c in connections:
        if c.src == "controller" and c.dst == "plant" and c.dst_var in CHANNELS:
            out.append(Connection(c.src, c.src_var, "thruster", f"{c.dst_var}_cmd"))
            out.append(Connection("thruster", c.dst_var, c.dst, c.dst_var, c.gain, c.offset))
        else:
            out.append(c)
    missing = [ch for ch in CHANNELS if not any(c.src == "thruster" and c.src_var == ch for c in out)]
    if missing:
        raise ValueError(f"the scenario has no connection controller -> plant for {', '.join(missing)}")
    return out


def thruster_cosimulation(sc: Scenario, thruster: str | Path,
                          thruster_parameters: Mapping[str, float] | None = None,
                          solver: SolverOptions | None = None) -> tuple[CoSimulation, dict[str, Any]]:
    """The scenario's :class:`CoSimulation` with the thruster FMU inserted (see the module docstring).

    With ``solver`` the thruster (which has both interfaces) takes part as a Model Exchange FMU that
    our master integrates, locating its dead-band switches as state events; without, as co-simulation.
    """
    base, info = build_cosimulation(sc)
    try:
        connections = thruster_connections(list(base.connections))
        paths = {r: info["paths"][r] for r in ROLES}
        parameters = {k: dict(v) for k, v in info["parameters"].items()}
    finally:
        base.close()
    components = {"controller": paths["controller"], "thruster": str(thruster), "plant": paths["plant"],
                  "reference": paths["reference"], "disturbance": paths["disturbance"]}
    if thruster_parameters:
        parameters["thruster"] = dict(thruster_parameters)
    cosim = CoSimulation(components, connections, parameters, plant="plant", aliases=info["aliases"], solver=solver)
    return cosim, info
