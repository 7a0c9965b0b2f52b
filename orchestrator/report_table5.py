"""Table 5 of the paper from explicit criteria: the thresholds, their text and the verdicts."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .paper_cases import CONTROLLERS, TRAJECTORIES, VEHICLES
from .report_common import run_of

#: thresholds of the Table 5 verdicts (m); see CRITERIA_TEXT
SETTLED_POSITION_ERROR = 0.10
SETTLED_LATERAL_ERROR = 0.05
MCSR_FACTOR, MCSR_MARGIN = 1.5, 0.02
CIV_FACTOR = 0.9

CRITERIA_TEXT = f"""\
All verdicts use the last 25 % of the horizon ("late": 60-80 s linear, 90-120 s complex).

* **P.Error** (position error) for a controller and a path: a run is *acceptable* when its late mean
  position error ‖η1 − η1d‖ is below {SETTLED_POSITION_ERROR} m. `+` if acceptable on all three vehicles,
  `-/+` on one or two, `-` on none.
* **Error y_e**: `+` if the late mean |y_e| is below {SETTLED_LATERAL_ERROR} m on all three vehicles, else `-`.
* **MCSR** (centre-of-mass-shift robustness): `+` if on every shifted vehicle the RMS error is at most
  {MCSR_FACTOR} × that on its symmetric twin (m13 = m23 = 0) + {MCSR_MARGIN} m, else `-`.
* **CIV** (control input value): BS-IQV is the reference (`+`); a baseline gets `++` if its MIAC τ is below
  {CIV_FACTOR} × BS-IQV's on every vehicle, `+` otherwise.
* **CEBV** (control efficient for both vehicles): `Yes` if the runs are acceptable (P.Error sense) on
  C-Ranger and on both ROPOS cases; `No*` if acceptable only on ROPOS and the path is linear; `No` otherwise.
"""


def table5(results: Mapping[str, Any], vehicles: tuple[str, ...] = VEHICLES) -> dict[str, dict[str, list[str]]]:
    """The Table 5 verdicts per criterion, controller and path, from the runs and CRITERIA_TEXT.

    With a subset of ``vehicles`` (a reduced suite) the verdicts cover those vehicles only and
    CEBV, which needs both vehicle families, is left out.
    """
    out: dict[str, dict[str, list[str]]] = {k: {} for k in ("P.Error", "Error_ye", "MCSR", "CIV", "CEBV")}
    for c in CONTROLLERS:
        for key in out:
            out[key][c] = []
        for traj in TRAJECTORIES:
            runs = {v: run_of(results, "main", v, c, traj) for v in vehicles}
            ok = {v: r is not None and r["complete"] and
                  r["extra"]["late_mean_position_error"] < SETTLED_POSITION_ERROR for v, r in runs.items()}
            n_ok = sum(ok.values())
            out["P.Error"][c].append("+" if n_ok == len(vehicles) else ("-/+" if n_ok else "-"))
            lat = all(r is not None and r["extra"]["late_mean_abs_ye"] < SETTLED_LATERAL_ERROR for r in runs.values())
            out["Error_ye"][c].append("+" if lat else "-")
            robust = True
            for v, r in runs.items():
                twin = run_of(results, "sym", "cranger_sym" if v == "cranger" else "ropos_c1_sym", c, traj)
                if r is None or twin is None:
                    robust = False
                    continue
                robust &= r["metrics"]["RMS_e"] <= MCSR_FACTOR * twin["metrics"]["RMS_e"] + MCSR_MARGIN
            out["MCSR"][c].append("+" if robust else "-")
            if c == "bsiqv":
                out["CIV"][c].append("+")
            else:
                ref = {v: run_of(results, "main", v, "bsiqv", traj) for v in vehicles}
                smaller = all(runs[v] is not None and ref[v] is not None and
                              runs[v]["metrics"]["MIAC_tau"] < CIV_FACTOR * ref[v]["metrics"]["MIAC_tau"]
                              for v in vehicles)
                out["CIV"][c].append("++" if smaller else "+")
            if {"cranger", "ropos_c1", "ropos_c2"} <= set(vehicles):
                rov = ok["ropos_c1"] and ok["ropos_c2"]
                out["CEBV"][c].append("Yes" if ok["cranger"] and rov else
                                      ("No*" if rov and traj == "linear" else "No"))
    if not all(out["CEBV"].values()):
        del out["CEBV"]
    return out


def baselines_at_psi0(results: Mapping[str, Any]) -> dict[str, Any] | None:
    """A results view with the baselines' main and twin runs replaced by their psi0 = 0 runs."""
    view = dict(results)
    for name, r in results.items():
        tag, rest = name.split("/", 1)
        if tag in ("psi0", "sym_psi0") and "-bsiqv-" not in rest:
            view[("main" if tag == "psi0" else "sym") + "/" + rest] = r
    changed = any(n.startswith("psi0/") for n in results)
    return view if changed else None

