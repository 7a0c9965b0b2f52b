"""Calibrating the initial heading the paper does not state, and how far the calibration is fitted to its exam.

The paper's experiments share one start state (§5.4: "p_d0 = [0.7, 0.7]", no heading), so the default
reading is **one psi0 for all three controllers**.  Written once, here:

* a *cell* is one index i of Tables 2-4 (MIA_xe, MIA_ye, RMS_e, MIAC_tau_u, MIAC_tau_r, MIAC_tau) of one
  paper case k (controller x vehicle x path); r_{k,i}(psi) = ours / paper from the start heading psi;
* the distance of a set of cells C at psi is D_C(psi) = mean over C of |log r_{k,i}(psi)| (NaN when a run
  of C failed); a cell *fits* when r is within x :data:`FIT_FACTOR` either way;
* a case *tracks* when its run completes with a late mean ||e|| < :data:`~orchestrator.suite.cases.
  SETTLED_POSITION_ERROR` (Table 5's a(v)); the paper reports a case as tracking when its Table 5
  P.Error is ``+`` (all three vehicles acceptable on that path);
* **the plateau criterion** (the default): psi0 = the heading of the grid whose window psi +- :data:`HALF_WIDTH`
  has the smallest worst D_C, among the headings whose whole window is finite and in which every case
  of C's controllers that the paper reports as tracking tracks; a tie goes to the smaller |psi|.  The
  worst D over a window rather than D at one point keeps the pick off the cliffs next to it (headings
  where one case winds up and stops tracking);
* the **argmin criterion** (the previous pass's): the heading with the smallest D_C, ties to the smaller |psi|.

:func:`fit` applies a criterion to a set of controllers: all three together (the *shared* start, 108 cells)
or one at a time (the *per-controller* sensitivity, 36 cells each).  :func:`leave_one_case_out` is the
out-of-sample figure: for each of the six vehicle x path cases, fit on the other five (of every controller
of the fit) and count the left-out case's cells; the tracking constraint comes from Table 5, not from the
left-out cells (``constraint="train"`` takes it from the five training cases only).  :func:`energy_check`
scores a start on the Section 6 mean kinetic energies, which no fit uses.

:func:`calibrate` works on a heading campaign's rows (``campaigns/heading.toml``: ``plant``, ``controller``,
``trajectory``, ``x0.psi``, ``status``, the indices, ``late_mean_position_error``); :func:`calibration_data`
is the content of a calibration file (``orchestrator/paper/data/paper_case.json`` is the committed one;
``iqv-paper calibrate DIR`` writes ``DIR/paper_case.json``, which runs use with ``--paper-case FILE``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..paper.data import paper_results, paper_row
from .cases import CONTROLLERS, ENERGIES, INDICES, SETTLED_POSITION_ERROR, TRAJECTORIES, VEHICLES

#: a cell fits when ours / paper is within this factor either way
FIT_FACTOR = 1.5
#: half width of the plateau criterion's window [deg]
HALF_WIDTH = 5.0
#: the report gives the worst D within this distance of the pick [deg]
WORST_WITHIN = 10.0
#: headings whose D is within this of D(psi0) count as "as good" (0.05 = a factor 1.05 on average)
FLAT_MARGIN = 0.05
#: the paper cases of one controller, in the report's order: (vehicle, path)
CASES: tuple[tuple[str, str], ...] = tuple((v, t) for t in TRAJECTORIES for v in VEHICLES)
CASES_PER_LAW = len(CASES)
CRITERIA = ("plateau", "argmin")
CRITERION = (f"one ψ0 for the controllers fitted together; the heading whose window ±{HALF_WIDTH:g}° has the "
             "smallest worst D = mean |log(ours/paper)| over the cells (the six indices of Tables 2–4 × the paper "
             "cases), among the headings whose whole window completed every run and keeps tracking (late mean "
             f"‖e‖ < {SETTLED_POSITION_ERROR} m) every case the paper reports as tracking (Table 5 P.Error +); ties to "
             "the smaller |ψ|")


class CellTable(NamedTuple):
    """The heading study as arrays: every cell's log ratio and every case's tracking, per heading."""

    headings: np.ndarray                 #: the grid [rad], sorted
    log_ratio: dict[str, np.ndarray]     #: law -> [heading, case, index] log(ours / paper) (NaN: failed)
    tracks: dict[str, np.ndarray]        #: law -> [heading, case] the run completed and tracks
    energy: dict[str, np.ndarray]        #: law -> [heading, case, energy] log(ours / paper), NaN without paper value

    @property
    def laws(self) -> tuple[str, ...]:
        return tuple(c for c in CONTROLLERS if c in self.log_ratio)

    def index_of(self, psi: float) -> int:
        """The grid heading nearest ``psi`` (circular distance)."""
        return int(np.argmin(np.abs(np.angle(np.exp(1j * (self.headings - psi))))))


class Fit(NamedTuple):
    """One calibration: the controllers fitted together, the criterion, the pick and its in-sample figures."""

    laws: tuple[str, ...]
    criterion: str
    psi0: float                  #: [rad]
    distance: float              #: D over the fitted cells at psi0
    n_fit: int                   #: cells within x FIT_FACTOR at psi0
    n_cells: int
    window_max: float            #: worst D within +-HALF_WIDTH of psi0
    worst_near: float            #: worst D within +-WORST_WITHIN of psi0
    band: tuple[float, float]    #: the contiguous headings around psi0 with D <= D(psi0) + FLAT_MARGIN [rad]
    curve: tuple[float, ...]     #: D at every grid heading


class OutOfSample(NamedTuple):
    """Leave-one-case-out: the fold picks and the left-out cells' figures."""

    picks: tuple[float, ...]     #: psi0 of each fold [rad], in CASES order (per law for a per-controller fit)
    n_fit: int                   #: left-out cells within x FIT_FACTOR, summed over the folds
    n_cells: int
    distance: float              #: mean |log r| of the left-out cells


class EnergyCheck(NamedTuple):
    """A start scored on the Section 6 mean kinetic energies (out of every fit)."""

    distance: float              #: mean |log r| over the cells with a paper value
    n_fit: int
    n_cells: int
    median: float                #: the median of that distance over the grid's headings
    share_below: float           #: share of the grid's headings with a smaller distance


def _paper_tracks(law: str) -> set[tuple[str, str]]:
    """The cases the paper reports as tracking: Table 5 P.Error ``+`` on a path = its three vehicles."""
    verdicts = paper_results()["table5_verdicts"]["P.Error"].get(law, [])
    return {(v, t) for t, verdict in zip(TRAJECTORIES, verdicts) if verdict == "+" for v in VEHICLES}


def paper_tracking_cases(law: str) -> tuple[tuple[str, str], ...]:
    """:func:`_paper_tracks` in CASES order."""
    tracked = _paper_tracks(law)
    return tuple(c for c in CASES if c in tracked)


def case_distance(row: Mapping[str, Any]) -> float:
    """Mean |log(ours / paper)| over the six indices of one run (NaN: not a paper case, failed, or no index)."""
    pr = paper_row(row.get("plant"), row.get("controller"), row.get("trajectory"))
    if pr is None or row.get("status") != "ok":
        return math.nan
    vals = [abs(math.log(row[k] / pr[k])) for k in INDICES
            if pr.get(k) and isinstance(row.get(k), (int, float)) and math.isfinite(row[k]) and row[k] > 0]
    return float(np.mean(vals)) if vals else math.nan


def _log_ratios(row: Mapping[str, Any] | None, pr: Mapping[str, Any], keys: Sequence[str]) -> list[float]:
    out = []
    for k in keys:
        ours, theirs = (row or {}).get(k), pr.get(k)
        ok = (row is not None and row.get("status") == "ok" and isinstance(ours, (int, float)) and math.isfinite(ours)
              and ours > 0 and theirs)
        out.append(math.log(float(ours) / float(theirs)) if ok and ours is not None and theirs else math.nan)
    return out


def cell_table(rows: Iterable[Mapping[str, Any]]) -> CellTable:
    """:class:`CellTable` of a heading campaign's rows (twins and other non-paper cases are left out)."""
    by: dict[tuple[str, str, str, float], Mapping[str, Any]] = {}
    for row in rows:
        if paper_row(row.get("plant"), row.get("controller"), row.get("trajectory")) is None:
            continue
        by[(row["controller"], row["plant"], row["trajectory"], float(row["x0.psi"]))] = row
    if not by:
        raise ValueError("no run of a paper case in the heading study")
    headings = np.array(sorted({k[3] for k in by}), dtype=float)
    laws = [c for c in CONTROLLERS if any(k[0] == c for k in by)]
    log_ratio, tracks, energy = {}, {}, {}
    for law in laws:
        a = np.full((len(headings), len(CASES), len(INDICES)), np.nan)
        tr = np.zeros((len(headings), len(CASES)), dtype=bool)
        en = np.full((len(headings), len(CASES), len(ENERGIES)), np.nan)
        for j, (v, t) in enumerate(CASES):
            pr = paper_row(v, law, t) or {}
            for i, psi in enumerate(headings):
                hit = by.get((law, v, t, float(psi)))
                a[i, j] = _log_ratios(hit, pr, INDICES)
                en[i, j] = _log_ratios(hit, pr, ENERGIES)
                e = (hit or {}).get("late_mean_position_error")
                tr[i, j] = bool(hit is not None and hit.get("status") == "ok" and isinstance(e, (int, float))
                                and e < SETTLED_POSITION_ERROR)
        log_ratio[law], tracks[law], energy[law] = a, tr, en
    return CellTable(headings, log_ratio, tracks, energy)


def _cells(table: CellTable, laws: Sequence[str], cases: Sequence[int] | None = None) -> np.ndarray:
    """[heading, cell] |log r| of ``laws`` over the case indices ``cases`` (all six when None)."""
    sel = [table.log_ratio[law][:, list(range(len(CASES))) if cases is None else list(cases), :] for law in laws]
    return np.abs(np.concatenate(sel, axis=1)).reshape(len(table.headings), -1)


def distance_curve(table: CellTable, laws: Sequence[str], cases: Sequence[int] | None = None) -> np.ndarray:
    """D at every heading over the cells of ``laws`` and ``cases`` (NaN where a run of them failed)."""
    x = _cells(table, laws, cases)
    out = np.full(len(table.headings), np.nan)
    ok = ~np.isnan(x).any(axis=1)
    out[ok] = x[ok].mean(axis=1)
    return out


def fit_count(table: CellTable, laws: Sequence[str], i: int, cases: Sequence[int] | None = None) -> tuple[int, int]:
    """(cells within x FIT_FACTOR, cells) at heading index ``i``."""
    x = _cells(table, laws, cases)[i]
    return int(np.sum(x <= math.log(FIT_FACTOR) + 1e-12)), int(x.size)


def tracking_allowed(table: CellTable, laws: Sequence[str], cases: Sequence[int] | None = None) -> np.ndarray:
    """Per heading: every case of ``laws`` (among ``cases``) that the paper reports as tracking tracks."""
    ok = np.ones(len(table.headings), dtype=bool)
    keep = set(range(len(CASES)) if cases is None else cases)
    for law in laws:
        for j, case in enumerate(CASES):
            if j in keep and case in _paper_tracks(law):
                ok &= table.tracks[law][:, j]
    return ok


def _window(table: CellTable, i: int, half_deg: float) -> np.ndarray:
    d = np.degrees(np.abs(np.angle(np.exp(1j * (table.headings - table.headings[i])))))
    return d <= half_deg + 1e-9


def _first(table: CellTable, score: np.ndarray) -> int:
    """The index with the smallest finite score, ties to the smaller |psi|; ValueError if none is finite."""
    cand = [i for i in range(len(score)) if math.isfinite(score[i])]
    if not cand:
        raise ValueError("no heading satisfies the criterion (every one has a failed run or a case that stops "
                         "tracking in its window)")
    return min(cand, key=lambda i: (score[i], abs(table.headings[i])))


def pick(table: CellTable, laws: Sequence[str], criterion: str = "plateau", cases: Sequence[int] | None = None,
         constraint_cases: Sequence[int] | None = None) -> int:
    """The grid index ``criterion`` picks on the cells of ``laws`` x ``cases`` (module docstring).

    ``constraint_cases``: the cases whose tracking the plateau criterion requires (default: all six; the
    paper's Table 5 decides which of them the paper reports as tracking).
    """
    d = distance_curve(table, laws, cases)
    if criterion == "argmin":
        return _first(table, d)
    if criterion != "plateau":
        raise ValueError(f"criterion {criterion!r}: use one of {', '.join(CRITERIA)}")
    allowed = tracking_allowed(table, laws, constraint_cases) & np.isfinite(d)
    score = np.full(len(d), math.inf)
    for i in range(len(d)):
        w = _window(table, i, HALF_WIDTH)
        if allowed[w].all():
            score[i] = float(np.max(d[w]))
    return _first(table, score)


def _band(table: CellTable, d: np.ndarray, i: int) -> tuple[float, float]:
    """The first and last grid heading of the contiguous run around ``i`` with D <= D[i] + FLAT_MARGIN."""
    n, limit = len(d), d[i] + FLAT_MARGIN
    finite = np.nan_to_num(d, nan=np.inf)
    down = up = 0
    while down < n - 1 and finite[(i - down - 1) % n] <= limit:
        down += 1
    while up < n - 1 - down and finite[(i + up + 1) % n] <= limit:
        up += 1
    h = table.headings
    return float(h[(i - down) % n]), float(h[(i + up) % n])


def fit(table: CellTable, laws: Sequence[str], criterion: str = "plateau") -> Fit:
    """:class:`Fit` of ``laws`` together under ``criterion``."""
    laws = tuple(laws)
    i = pick(table, laws, criterion)
    d = distance_curve(table, laws)
    n_fit, n_cells = fit_count(table, laws, i)
    return Fit(laws, criterion, float(table.headings[i]), float(d[i]), n_fit, n_cells,
               float(np.nanmax(d[_window(table, i, HALF_WIDTH)])), float(np.nanmax(d[_window(table, i, WORST_WITHIN)])),
               _band(table, d, i), tuple(d.tolist()))


def at_heading(table: CellTable, laws: Sequence[str], psi: float) -> tuple[float, int, int]:
    """(D, cells within x FIT_FACTOR, cells) of ``laws`` at the grid heading nearest ``psi``."""
    i = table.index_of(psi)
    return (float(distance_curve(table, laws)[i]), *fit_count(table, laws, i))


def leave_one_case_out(table: CellTable, groups: Sequence[Sequence[str]], criterion: str = "plateau",
                       constraint: str = "paper") -> OutOfSample:
    """Leave-one-case-out over the six vehicle x path cases, for each group of controllers fitted together.

    ``groups``: ``[CONTROLLERS]`` for the shared start, ``[[c] for c in CONTROLLERS]`` for one start per
    controller.  ``constraint``: ``"paper"`` requires the tracking the paper reports for all six cases (Table 5,
    not the left-out cells); ``"train"`` only for the five training cases.
    """
    picks, xs = [], []
    for laws in groups:
        for j in range(len(CASES)):
            train = [k for k in range(len(CASES)) if k != j]
            i = pick(table, laws, criterion, cases=train, constraint_cases=None if constraint == "paper" else train)
            picks.append(float(table.headings[i]))
            xs.append(_cells(table, laws, [j])[i])
    x = np.concatenate(xs)
    return OutOfSample(tuple(picks), int(np.sum(x <= math.log(FIT_FACTOR) + 1e-12)), int(x.size), float(np.mean(x)))


def fixed_start(table: CellTable, groups: Sequence[Sequence[str]], psi: Mapping[str, float]) -> tuple[float, int, int]:
    """(D, cells within x FIT_FACTOR, cells) of every controller of ``groups`` started at ``psi[law]``."""
    xs = [_cells(table, [law])[table.index_of(psi[law])] for laws in groups for law in laws]
    x = np.concatenate(xs)
    return float(np.mean(x)), int(np.sum(x <= math.log(FIT_FACTOR) + 1e-12)), int(x.size)


def energy_check(table: CellTable, law: str, psi: float) -> EnergyCheck:
    """The mean kinetic energies (K, K1..K3) of ``law``'s six cases at the heading nearest ``psi``."""
    e = np.abs(table.energy[law]).reshape(len(table.headings), -1)
    have = ~np.isnan(e).all(axis=0)
    e = e[:, have]
    curve = np.where(np.isnan(e).any(axis=1), np.nan, np.nanmean(e, axis=1) if e.size else np.nan)
    i = table.index_of(psi)
    x = e[i]
    return EnergyCheck(float(curve[i]), int(np.sum(x <= math.log(FIT_FACTOR) + 1e-12)), int(x.size),
                       float(np.nanmedian(curve)), float(np.mean(curve[np.isfinite(curve)] < curve[i])))


class Calibration(NamedTuple):
    """What a heading study gives: the shared start (the default) and the per-controller sensitivity."""

    table: CellTable
    shared: Fit
    per_law: dict[str, Fit]

    @property
    def psi0(self) -> dict[str, float]:
        """The start of every controller (the shared psi0)."""
        return {law: self.shared.psi0 for law in self.table.laws}


def calibrate(rows: Iterable[Mapping[str, Any]]) -> Calibration:
    """:class:`Calibration` from a heading campaign's rows (dicts or a DataFrame's records)."""
    table = cell_table(rows)
    laws = table.laws
    return Calibration(table, fit(table, laws), {law: fit(table, [law]) for law in laws})


def _fit_entry(f: Fit) -> dict[str, Any]:
    return {"psi0": f.psi0, "psi0_deg": math.degrees(f.psi0), "distance": f.distance, "n_fit": f.n_fit,
            "n_cells": f.n_cells, "window_max": f.window_max, "worst_within_10_deg": f.worst_near,
            "band": list(f.band)}


def calibration_data(cal: Calibration, campaign: str, results: str) -> dict[str, Any]:
    """The JSON content of a calibration file (``orchestrator/paper/data/paper_case.json`` is the committed one)."""
    table = cal.table
    psi = {law: {"psi0": cal.shared.psi0, "psi0_deg": math.degrees(cal.shared.psi0),
                 "distance": at_heading(table, [law], cal.shared.psi0)[0],
                 "distance_at_pi_4": at_heading(table, [law], math.pi / 4)[0]} for law in table.laws}
    return {"_doc": "The paper's start: x0 = (0.7, 0.7, psi0, 0, 0, 0) with one psi0 for every controller, calibrated "
                    "because the paper does not state it (orchestrator/paper/start.py reads this file; "
                    "orchestrator/suite/calibration.py computes it; iqv-paper calibrate DIR writes DIR/paper_case.json "
                    "and --paper-case FILE points a run at such a file).",
            "criterion": CRITERION, "fit_factor": FIT_FACTOR, "half_width_deg": HALF_WIDTH, "flat_margin": FLAT_MARGIN,
            "campaign": campaign, "results": results, "n_headings": len(table.headings),
            "shared": _fit_entry(cal.shared), "psi0": psi,
            "sensitivity": {"per_law": {law: _fit_entry(f) for law, f in cal.per_law.items()}}}


def write_calibration(cal: Calibration, campaign: str, results: str, path: Path) -> Path:
    """Write a calibration file (see :func:`calibration_data`) to ``path`` (a user file, never the package's)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(calibration_data(cal, campaign, results), indent=1) + "\n", encoding="utf-8")
    return path
