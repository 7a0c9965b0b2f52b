"""The paper's closed loop as a scenario: which FMUs, path, horizon, step, start, disturbance, model error.

A :class:`Scenario` is what a user states (the fields of ``iqv-cosim``'s options and of a JSON
scenario file); :mod:`orchestrator.cosim.plan` works out everything a run needs from it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from controller_fmu.reference import FINAL_TIME

from ..errors import ScenarioError
from ..fmu.solvers import SolverOptions
from ..user_files import load_user_json
from .overrides import OverrideValue, overrides_from_data, parse_overrides

#: the master's algorithms: the order in which FMUs are stepped and their outputs passed on
ORDERINGS = ("gauss-seidel", "jacobi")


@dataclasses.dataclass
class Scenario:
    """One closed-loop run (defaults: the paper's C-Ranger / BS-IQV / linear case).

    Attributes
    ----------
    plant, controller, reference, disturbance : str
        The four FMUs: a file, or a bare name looked up in ``fmus/`` (ours are built there if missing).
    trajectory : {"linear", "complex"}
        The desired path p_d(t) of the paper (section 5).
    t_final : float or None
        Final time [s]; None: the paper's, 80 s linear and 120 s complex (:attr:`final_time`).
    h : float
        Communication step [s] (the paper's 0.05 s); t_k = k h.
    x0 : tuple of 6 floats or None
        Initial state (x, y, psi, u, v, r) [m, m, rad, m/s, m/s, rad/s]; None: the paper's start for this
        controller, (0.7, 0.7, psi0, 0, 0, 0) with its calibrated psi0 (:mod:`orchestrator.paper.start`).
    disturbance_on : bool
        Whether the paper's disturbance f_d(t) acts on the plant.
    model_error : float
        Relative error of the controller's nominal model: its inertia and drag are the plant's
        x (1 + model_error) [-].
    ordering : {"gauss-seidel", "jacobi"}
        The master's algorithm (:mod:`orchestrator.cosim.master`).
    vehicle, controller_law : str or None
        The gain preset (vehicle data file name, law); None: recognised from the plant and controller FMUs.
    overrides : dict of str to float or str
        Values set before initialisation (``--set [COMP.]NAME=VALUE``), by name.
    mapping : str or None
        A mapping file for third-party FMUs (:mod:`orchestrator.model.mapping`).
    alias_lines : list of str
        More mapping lines (``--alias``).
    solver : {"cvode", "rk4", "euler"} or None
        How Model Exchange FMUs are integrated (None: CVode).
    rtol, atol : float or None
        CVode's relative and absolute tolerance [-] (None: 1e-8, and rtol x each state's nominal).
    substeps : int or None
        rk4/euler internal steps per communication step (None: 10).
    """

    plant: str = "cranger.fmu"
    controller: str = "bsiqv.fmu"
    reference: str = "reference.fmu"
    disturbance: str = "disturbance.fmu"
    trajectory: str = "linear"
    t_final: float | None = None           # default: 80 s linear, 120 s complex
    h: float = 0.05
    x0: tuple[float, ...] | None = None    # default: the paper's start for this controller (paper_start.py)
    disturbance_on: bool = True
    model_error: float = 0.0
    ordering: str = "gauss-seidel"
    vehicle: str | None = None             # gain preset; default: recognised from the plant
    controller_law: str | None = None      # gain preset; default: recognised from the controller
    overrides: dict[str, OverrideValue] = dataclasses.field(default_factory=dict)  # --set: name -> value
    mapping: str | None = None             # mapping file for third-party FMUs (orchestrator.model.mapping)
    alias_lines: list[str] = dataclasses.field(default_factory=list)  # more mapping lines
    solver: str | None = None              # Model Exchange FMUs: cvode (default), rk4, euler
    rtol: float | None = None              # cvode's relative tolerance (default 1e-8)
    atol: float | None = None              # cvode's absolute tolerance (default rtol, x each state's nominal)
    substeps: int | None = None            # rk4/euler internal steps per communication step (default 10)

    @property
    def final_time(self) -> float:
        return self.t_final if self.t_final is not None else FINAL_TIME[self.trajectory]

    @classmethod
    def from_file(cls, path: str | Path, **fields: Any) -> Scenario:
        """Read a JSON scenario file (:meth:`from_data`); ``fields`` (not None) win over the file's."""
        data = load_user_json(path, "scenario file")  # bounded, UTF-8, no repeated keys
        if not isinstance(data, dict):
            raise ScenarioError(f"scenario file {path}: expected a JSON object with scenario fields")
        return cls.from_data(data, f"scenario file {path}", **fields)

    @classmethod
    def from_data(cls, data: Mapping[str, Any], where: str, **fields: Any) -> Scenario:
        """A scenario from a mapping of field names (a JSON scenario file, a campaign's ``[base]``), checked.

        ``x0`` may be a list (numbers, or texts like ``"pi/4"``); the parameter overrides are an
        ``overrides`` mapping and/or ``sets``, a list of ``--set`` texts.  ``fields`` (not None) win.
        """
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known - {"sets"})
        if unknown:
            raise ScenarioError(f"{where}: unknown key(s) {', '.join(unknown)} (scenario fields: "
                                f"{', '.join(sorted(known))})")
        data = dict(data)
        if isinstance(data.get("x0"), list):
            from .mapping import number

            try:
                data["x0"] = tuple(number(v) if isinstance(v, str) else v for v in data["x0"])
            except (ValueError, SyntaxError, ArithmeticError, RecursionError):
                raise ScenarioError(f"{where}: x0 = {data['x0']!r}: six numbers (pi allowed)") from None
        values = overrides_from_data(data.pop("overrides", {}), where)
        if "sets" in data:
            sets = data.pop("sets")
            if not (isinstance(sets, list) and all(isinstance(e, str) for e in sets)):
                raise ScenarioError(f"{where}: sets must be a list of strings like \"controller.k=1.2\", not {sets!r}")
            values.update(parse_overrides(sets, f"{where}: sets:"))
        data["overrides"] = values
        data.update({k: v for k, v in fields.items() if v is not None})
        sc = cls(**data)
        sc.check(where)
        return sc

    def check(self, where: str = "scenario") -> None:
        """Raise :class:`ScenarioError` naming the first field of the wrong type or out of range."""
        num = (int, float)
        for name in ("plant", "controller", "reference", "disturbance", "trajectory", "ordering"):
            if not isinstance(getattr(self, name), str):
                raise ScenarioError(f"{where}: {name} must be a string, not {getattr(self, name)!r}")
        for name in ("vehicle", "controller_law", "mapping"):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), str):
                raise ScenarioError(f"{where}: {name} must be a string, not {getattr(self, name)!r}")
        for name in ("h", "model_error") + (("t_final",) if self.t_final is not None else ()):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, num) or not math.isfinite(v):
                raise ScenarioError(f"{where}: {name} must be a finite number, not {v!r}")
        from controller_fmu.reference import TRAJECTORIES

        for name, allowed in (("ordering", ORDERINGS), ("trajectory", TRAJECTORIES)):
            if getattr(self, name) not in allowed:
                raise ScenarioError(f"{where}: {name} must be one of {', '.join(allowed)}, not {getattr(self, name)!r}")
        if self.h <= 0:
            raise ScenarioError(f"{where}: h must be > 0, not {self.h!r}")
        if self.model_error <= -1:
            raise ScenarioError(f"{where}: model_error {self.model_error!r} must be a fraction > -1 (0.2 for +20 %)")
        if self.t_final is not None and self.t_final <= 0:
            raise ScenarioError(f"{where}: t_final must be > 0, not {self.t_final!r}")
        if not isinstance(self.disturbance_on, bool):
            raise ScenarioError(f"{where}: disturbance_on must be true or false, not {self.disturbance_on!r}")
        if self.x0 is not None and not (isinstance(self.x0, tuple) and len(self.x0) == 6 and
                all(isinstance(v, num) and not isinstance(v, bool) and math.isfinite(v) for v in self.x0)):
            raise ScenarioError(f"{where}: x0 must be six finite numbers x, y, psi, u, v, r; got {self.x0!r}")
        if not isinstance(self.alias_lines, list) or not all(isinstance(e, str) for e in self.alias_lines):
            raise ScenarioError(f"{where}: alias_lines must be a list of mapping lines like \"plant.psi = heading\", "
                                f"not {self.alias_lines!r}")
        overrides_from_data(self.overrides, where)  # a mapping of names to numbers or texts
        self.solver_options()  # raises with one line on a bad combination

    def solver_options(self) -> SolverOptions | None:
        """How Model Exchange participants are integrated, or None (CVode defaults; CS where possible)."""
        if self.solver is None and self.rtol is None and self.atol is None and self.substeps is None:
            return None
        if self.solver is None and self.substeps is not None:
            raise ScenarioError("substeps applies to the rk4 and euler solvers only: give --solver rk4 or "
                                "--solver euler with it")
        return SolverOptions(self.solver or "cvode", self.rtol, self.atol, self.substeps)


def parse_x0(text: str) -> tuple[float, ...]:
    """``--x0 x,y,psi,u,v,r`` (``pi`` allowed, e.g. ``pi/4``) as six finite floats; one line if not."""
    from .mapping import number

    try:
        vals = tuple(number(v) for v in text.split(","))
    except (ValueError, SyntaxError, ArithmeticError, RecursionError):
        raise ScenarioError(f"--x0 {text!r}: expected six numbers x,y,psi,u,v,r (pi allowed, e.g. pi/4)") from None
    if len(vals) != 6 or not all(map(math.isfinite, vals)):
        raise ScenarioError(f"--x0 {text!r}: expected six finite numbers x,y,psi,u,v,r, got {len(vals)}")
    return vals
