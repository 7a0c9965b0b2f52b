"""What a run is, as the summary and the paper comparison read it: a :class:`RunContext`.

A plan (:meth:`orchestrator.cosim.plan.Plan.context`) or a system file run as written
(:func:`orchestrator.systems.run.run_system`) makes one; :func:`orchestrator.results.summary.assess`
and :func:`orchestrator.paper.case.paper_differences` take it.  The manifest's ``info`` dictionary
is written from the same plan, but nothing reads a run's identity back out of that dictionary.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from .scenario import Scenario


@dataclasses.dataclass(frozen=True)
class RunContext:
    """The identity of one run: the scenario it came from, the FMUs, the law and vehicle, the start used.

    Attributes
    ----------
    scenario : Scenario or None
        The scenario the run was planned from; None for a system file run as written.
    paths : mapping of str to str
        Role (``plant``, ``controller``, ...) -> the FMU file the run used.
    vehicle, law : str or None
        The plant's vehicle and the controller's law, from the FMUs' identity (or ``--vehicle``);
        None for a third-party FMU.
    gain_preset : str
        Which gains the controller got (``"bsiqv / cranger / linear"``, or the FMU's defaults).
    x0 : tuple of float
        The start the run used: x, y [m], psi [rad], u, v [m/s], r [rad/s] (empty when not applied).
    limits : mapping of str to float or None
        ``tau_u_max`` [N] and ``tau_r_max`` [N m] as the run sets them (None: unknown).
    plant_identity : str or None
        The vehicle the plant FMU says it is (its identity), None for a third-party plant.
    system_file : str or None
        The system file of a run as written.
    """

    scenario: Scenario | None
    paths: Mapping[str, str]
    vehicle: str | None = None
    law: str | None = None
    gain_preset: str = ""
    x0: tuple[float, ...] = ()
    limits: Mapping[str, float | None] = dataclasses.field(
        default_factory=lambda: {"tau_u_max": None, "tau_r_max": None})
    plant_identity: str | None = None
    system_file: str | None = None
