"""Table 5 of the paper from explicit criteria: single runs, and the evidence (CoM-shift maps, Monte-Carlo).

Notation, for a controller c and a path p (LT linear, CT complex), over the vehicles V = {C-Ranger,
ROPOS Case 1, ROPOS Case 2}; "late" = the last 25 % of the horizon; e(v) its mean position error
‖η1 − η1d‖, |y_e|(v) its mean |y_e|, MIAC_τ(v) the whole run's; a(v) = [run complete and e(v) < 0.10 m]:

* P.Error(c, p) = ``+`` if Σ_v a(v) = 3, ``-/+`` if 1 ≤ Σ_v a(v) ≤ 2, ``-`` if Σ_v a(v) = 0;
* Error y_e(c, p) = ``+`` if |y_e|(v) < 0.05 m for every v, else ``-``;
* CIV(c, p) = ``+`` for BS-IQV (the reference); for a baseline ``++`` if MIAC_τ(c, v) < 0.9 · MIAC_τ(BS-IQV, v)
  for every v, else ``+``;
* CEBV(c, p) = ``Yes`` if a(C-Ranger) ∧ a(ROPOS 1) ∧ a(ROPOS 2); ``No*`` if only a(ROPOS 1) ∧ a(ROPOS 2) and
  p = LT; ``No`` otherwise;
* MCSR(c, p) from the maps (campaigns/com_shift.toml: m13, m23 of the plant scaled by s13, s23 ∈ {0, 0.5, …, 3}):
  ``+`` if for every v and every cell the run completes and RMS_e(s13, s23) ≤ 1.5 · RMS_e(0, 0) + 0.02 m, else
  ``-``; read on the maps where the controller's nominal model follows the plant (the setting of the main
  runs); *uncertain* when the maps where it keeps the nominal asymmetry give the other verdict.
* Spread of P.Error, Error y_e, CIV and CEBV: the same formula on each draw k of the model-error Monte-Carlo
  (campaigns/model_error.toml: the same 200 draws for every case); q = share of the draws whose verdict
  equals the main runs' verdict; *uncertain* when q < 0.95 (the verdict flips in more than 5 % of the draws).

:func:`table5_single_runs` is the former criterion set (MCSR from one symmetric-twin run per vehicle, no
spread), kept to show what the main runs alone, or the former ψ0 = π/4 runs, give.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..cases import CONTROLLERS, SETTLED_POSITION_ERROR, TRAJECTORIES, VEHICLES
from .common import run_of

#: thresholds of the Table 5 verdicts (m; SETTLED_POSITION_ERROR from orchestrator.suite.cases); see the docstring
SETTLED_LATERAL_ERROR = 0.05
MCSR_FACTOR, MCSR_MARGIN = 1.5, 0.02
CIV_FACTOR = 0.9
#: a verdict is uncertain when fewer than this share of the Monte-Carlo draws give it
UNCERTAIN_BELOW = 0.95
KEYS = ("P.Error", "Error_ye", "MCSR", "CIV", "CEBV")
TWIN = {"cranger": "cranger_sym", "ropos_c1": "ropos_c1_sym", "ropos_c2": "ropos_c1_sym"}

CRITERIA_TEXT = f"""\
For a controller c and a path p over the vehicles V = {{C-Ranger, ROPOS Case 1, ROPOS Case 2}}, with "late" = the
last 25 % of the horizon (60-80 s linear, 90-120 s complex), e(v) = late mean ‖η1 − η1d‖, |y_e|(v) = late mean
|y_e| and a(v) = [run complete and e(v) < {SETTLED_POSITION_ERROR} m]:

* **P.Error** = `+` if Σ_v a(v) = 3, `-/+` if 1 ≤ Σ_v a(v) ≤ 2, `-` if Σ_v a(v) = 0.
* **Error y_e** = `+` if |y_e|(v) < {SETTLED_LATERAL_ERROR} m for every v, else `-`.
* **CIV** = `+` for BS-IQV (the reference); a baseline gets `++` if MIAC_τ(c, v) < {CIV_FACTOR} · MIAC_τ(BS-IQV, v)
  for every v, else `+`.
* **CEBV** = `Yes` if a(C-Ranger) ∧ a(ROPOS 1) ∧ a(ROPOS 2); `No*` if only a(ROPOS 1) ∧ a(ROPOS 2) and p is
  linear; `No` otherwise.
* **MCSR** (from the centre-of-mass-shift maps, `campaigns/com_shift.toml`: the plant's m13, m23 scaled by
  s13, s23 ∈ {{0, 0.5, …, 3}}) = `+` if for every v and every one of the 49 cells the run completes and
  RMS_e(s13, s23) ≤ {MCSR_FACTOR} · RMS_e(0, 0) + {MCSR_MARGIN} m, else `-`; on the maps where the controller's
  nominal model follows the plant (as in the main runs); marked uncertain (`?`) when the maps where it keeps the
  nominal asymmetry give the other verdict.
* **Spread** of P.Error, Error y_e, CIV and CEBV: the same formula on each of the model-error Monte-Carlo draws
  (`campaigns/model_error.toml`, the same draws for all 18 cases); q = share of draws that give the main runs'
  verdict; the verdict is marked uncertain (`?`) when q < {UNCERTAIN_BELOW}.
"""


class Obs(NamedTuple):
    """What the verdicts read from one run."""

    complete: bool
    late_e: float
    late_ye: float
    miac_tau: float

    @property
    def acceptable(self) -> bool:
        return self.complete and self.late_e < SETTLED_POSITION_ERROR


class Verdict(NamedTuple):
    """One cell of Table 5: the verdict, the share of the spread that agrees with it, uncertain or not."""

    value: str
    agreement: float | None = None   #: share of draws (or map readings) giving the same verdict
    uncertain: bool = False

    def text(self) -> str:
        return self.value + ("?" if self.uncertain else "")


Verdicts = dict[str, dict[str, list[Verdict]]]


def _obs_of_run(r: Mapping[str, Any] | None) -> Obs | None:
    if r is None:
        return None
    e = r.get("extra", {})
    return Obs(bool(r.get("complete")), e.get("late_mean_position_error", math.inf),
               e.get("late_mean_abs_ye", math.inf), r.get("metrics", {}).get("MIAC_tau", math.nan))


def _obs_of_row(r: Mapping[str, Any]) -> Obs:
    ok = r.get("status") == "ok"
    return Obs(ok, r["late_mean_position_error"] if ok else math.inf, r["late_mean_abs_ye"] if ok else math.inf,
               r.get("MIAC_tau", math.nan))


def perror(obs: Mapping[str, Obs | None]) -> str:
    """P.Error from the runs of the three vehicles."""
    n = sum(o is not None and o.acceptable for o in obs.values())
    return "+" if n == len(obs) else ("-/+" if n else "-")


def error_ye(obs: Mapping[str, Obs | None]) -> str:
    """Error y_e from the runs of the three vehicles."""
    return "+" if all(o is not None and o.complete and o.late_ye < SETTLED_LATERAL_ERROR for o in obs.values()) else "-"


def civ(ctrl: str, obs: Mapping[str, Obs | None], ref: Mapping[str, Obs | None]) -> str:
    """CIV of ``ctrl`` against BS-IQV's runs ``ref``."""
    if ctrl == "bsiqv":
        return "+"
    smaller = all((o := obs.get(v)) is not None and (r := ref.get(v)) is not None
                  and o.miac_tau < CIV_FACTOR * r.miac_tau for v in obs)
    return "++" if smaller else "+"


def cebv(obs: Mapping[str, Obs | None], traj: str) -> str:
    """CEBV from the runs of the three vehicles."""
    ok = {v: o is not None and o.acceptable for v, o in obs.items()}
    rov = ok["ropos_c1"] and ok["ropos_c2"]
    return "Yes" if ok["cranger"] and rov else ("No*" if rov and traj == "linear" else "No")


def mcsr_of_map(frame: Any) -> str:
    """MCSR of one controller and path from its CoM-shift maps (rows of every vehicle, one nominal-model reading)."""
    for _v, g in frame.groupby("plant"):
        base = g[(g["m13_scale"] == 0) & (g["m23_scale"] == 0)]
        if len(base) != 1 or base["status"].iloc[0] != "ok":
            return "-"
        limit = MCSR_FACTOR * float(base["RMS_e"].iloc[0]) + MCSR_MARGIN
        if not ((g["status"] == "ok") & (g["RMS_e"] <= limit)).all():
            return "-"
    return "+"


def _mc_obs(mc: Any) -> dict[tuple[str, str, int], dict[str, Obs]]:
    """(controller, path, draw) -> vehicle -> Obs, for the draws where all three vehicles ran."""
    out: dict[tuple[str, str, int], dict[str, Obs]] = {}
    for r in mc.to_dict("records"):
        out.setdefault((r["controller"], r["trajectory"], int(r["draw"])), {})[r["plant"]] = _obs_of_row(r)
    return {k: v for k, v in out.items() if set(v) == set(VEHICLES)}


def _spread(nominal: str, draws: Sequence[str]) -> Verdict:
    if not draws:
        return Verdict(nominal)
    q = float(np.mean([d == nominal for d in draws]))
    return Verdict(nominal, q, q < UNCERTAIN_BELOW)


def table5(results: Mapping[str, Any], maps: Any = None, mc: Any = None) -> Verdicts:
    """Table 5 from the main runs, MCSR from the CoM-shift ``maps``, the spread from the Monte-Carlo ``mc``.

    ``maps``/``mc``: the ``com_shift``/``model_error`` tables (None: MCSR ``–``, no spread).
    """
    out: Verdicts = {k: {c: [] for c in CONTROLLERS} for k in KEYS}
    draws = _mc_obs(mc) if mc is not None else {}
    ids = sorted({k[2] for k in draws})
    for traj in TRAJECTORIES:
        ref = {v: _obs_of_run(run_of(results, "main", v, "bsiqv", traj)) for v in VEHICLES}
        ref_k = {k: draws.get(("bsiqv", traj, k)) for k in ids}
        for c in CONTROLLERS:
            obs = {v: _obs_of_run(run_of(results, "main", v, c, traj)) for v in VEHICLES}
            mine = {k: draws[(c, traj, k)] for k in ids if (c, traj, k) in draws and ref_k.get(k)}
            out["P.Error"][c].append(_spread(perror(obs), [perror(o) for o in mine.values()]))
            out["Error_ye"][c].append(_spread(error_ye(obs), [error_ye(o) for o in mine.values()]))
            out["CIV"][c].append(_spread(civ(c, obs, ref), [civ(c, o, ref_k[k] or {}) for k, o in mine.items()]))
            out["CEBV"][c].append(_spread(cebv(obs, traj), [cebv(o, traj) for o in mine.values()]))
            if maps is None:
                out["MCSR"][c].append(Verdict("–"))
                continue
            sel = maps[(maps["controller"] == c) & (maps["trajectory"] == traj)]
            follows = mcsr_of_map(sel[sel["nominal_model"] == "follows"])
            keeps = mcsr_of_map(sel[sel["nominal_model"] == "keeps"])
            out["MCSR"][c].append(Verdict(follows, 1.0 if keeps == follows else 0.5, keeps != follows))
    return out


def table5_single_runs(results: Mapping[str, Any], main: str = "main", sym: str = "sym",
                       vehicles: tuple[str, ...] = VEHICLES) -> dict[str, dict[str, list[str]]]:
    """The former Table 5: single runs, MCSR from one twin run per vehicle (shifted RMS_e ≤ 1.5 × twin's + 0.02 m).

    ``main``/``sym``: the tags of the runs (e.g. ``pi4``/``sym_pi4``: the former ψ0 = π/4 default).  With a
    subset of ``vehicles`` (a reduced suite) CEBV, which needs both vehicle families, is left out.
    """
    out: dict[str, dict[str, list[str]]] = {k: {c: [] for c in CONTROLLERS} for k in KEYS}
    for traj in TRAJECTORIES:
        ref = {v: _obs_of_run(run_of(results, main, v, "bsiqv", traj)) for v in vehicles}
        for c in CONTROLLERS:
            runs = {v: run_of(results, main, v, c, traj) for v in vehicles}
            obs = {v: _obs_of_run(r) for v, r in runs.items()}
            out["P.Error"][c].append(perror(obs))
            out["Error_ye"][c].append(error_ye(obs))
            out["CIV"][c].append(civ(c, obs, ref))
            robust = True
            for v, r in runs.items():
                twin = run_of(results, sym, TWIN[v], c, traj)
                robust &= (r is not None and twin is not None and
                           r["metrics"]["RMS_e"] <= MCSR_FACTOR * twin["metrics"]["RMS_e"] + MCSR_MARGIN)
            out["MCSR"][c].append("+" if robust else "-")
            if set(VEHICLES) <= set(vehicles):
                out["CEBV"][c].append(cebv(obs, traj))
    if not all(out["CEBV"].values()):
        del out["CEBV"]
    return out


def agreement(ours: Mapping[str, Mapping[str, Sequence[Any]]], paper: Mapping[str, Mapping[str, Sequence[str]]]
              ) -> tuple[int, int]:
    """(verdicts equal to the paper's, verdicts compared); ``ours`` holds strings or :class:`Verdict`."""
    same = total = 0
    for key, per in ours.items():
        for c, vals in per.items():
            for a, b in zip(vals, paper[key][c]):
                total += 1
                same += (a.value if isinstance(a, Verdict) else a) == b
    return same, total
