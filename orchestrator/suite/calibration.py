"""Calibrating the initial heading the paper does not state: one psi0 per law, from a heading campaign.

Criterion (written once, here): for a law c and a heading psi of the campaign,

    D_c(psi) = (1 / 36) * sum over the six paper cases k of c and the six indices i of Tables 2-4
               of |log(ours_{k,i}(psi) / paper_{k,i})|,

i.e. the mean over the six cases of the per-case distance (mean |log ratio| over MIA_xe, MIA_ye, RMS_e,
MIAC_tau_u, MIAC_tau_r, MIAC_tau).  The calibrated psi0_c is the heading of the campaign's grid with the
smallest D_c; only headings at which all six cases completed compete; a tie goes to the smaller |psi|.
Nothing is tuned per case: the same psi0_c starts all six cases of c.

How flat the optimum is: D_c one grid step either side, and the headings within :data:`FLAT_MARGIN`
of the minimum (the contiguous band around psi0_c and the count over the whole circle).

:func:`calibrate` works on a campaign table (``results.parquet`` of ``campaigns/heading.toml``, one row
per run with ``plant``, ``controller``, ``trajectory``, ``x0.psi``, ``status`` and the indices);
:func:`write_calibration` writes ``orchestrator/paper/data/paper_case.json``, which
:mod:`orchestrator.paper.start` reads.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..paper.data import paper_row
from ..paper.start import PAPER_CASE_FILE
from .cases import INDICES

#: headings whose D_c is within this of the minimum count as "as good" (0.05 = a factor 1.05 on average)
FLAT_MARGIN = 0.05
#: the number of paper cases of a law (3 vehicles x 2 paths)
CASES_PER_LAW = 6
CRITERION = ("minimum over the campaign's headings of D(psi) = mean |log(ours/paper)| over the six indices of "
             "Tables 2-4 (MIA_xe, MIA_ye, RMS_e, MIAC_tau_u, MIAC_tau_r, MIAC_tau) and the law's six paper cases; "
             "only headings at which all six cases completed compete; ties to the smaller |psi|")


class HeadingCalibration(NamedTuple):
    """The calibrated heading of one law and how sharp its optimum is."""

    law: str
    psi0: float                         #: the calibrated heading [rad]
    distance: float                     #: D(psi0)
    headings: tuple[float, ...]         #: the grid [rad], sorted
    distances: tuple[float, ...]        #: D at each grid heading (NaN where a case is missing or failed)
    neighbours: tuple[float, float]     #: D one grid step below and above psi0 (circular grid)
    band: tuple[float, float]           #: the contiguous headings around psi0 with D <= D(psi0) + FLAT_MARGIN
    n_within: int                       #: headings anywhere on the grid with D <= D(psi0) + FLAT_MARGIN

    def at(self, psi: float) -> float:
        """D at the grid heading nearest ``psi`` (circular distance)."""
        h = np.asarray(self.headings)
        return self.distances[int(np.argmin(np.abs(np.angle(np.exp(1j * (h - psi))))))]


def case_distance(row: Mapping[str, Any]) -> float:
    """Mean |log(ours / paper)| over the six indices of one run (NaN: not a paper case, failed, or no index)."""
    pr = paper_row(row.get("plant"), row.get("controller"), row.get("trajectory"))
    if pr is None or row.get("status") != "ok":
        return math.nan
    vals = [abs(math.log(row[k] / pr[k])) for k in INDICES
            if pr.get(k) and isinstance(row.get(k), (int, float)) and math.isfinite(row[k]) and row[k] > 0]
    return float(np.mean(vals)) if vals else math.nan


def heading_distances(rows: Iterable[Mapping[str, Any]]) -> dict[str, dict[float, list[float]]]:
    """law -> heading -> the per-case distances of that law's paper cases at that heading."""
    out: dict[str, dict[float, list[float]]] = {}
    for row in rows:
        if paper_row(row.get("plant"), row.get("controller"), row.get("trajectory")) is None:
            continue  # twins and other non-paper cases do not enter the criterion
        out.setdefault(row["controller"], {}).setdefault(float(row["x0.psi"]), []).append(case_distance(row))
    return out


def _band(h: np.ndarray, d: np.ndarray, i: int, limit: float) -> tuple[float, float]:
    """The first and last grid heading of the contiguous run around index ``i`` with ``d <= limit``."""
    n = len(h)
    down = up = 0
    while down < n - 1 and d[(i - down - 1) % n] <= limit:
        down += 1
    while up < n - 1 - down and d[(i + up + 1) % n] <= limit:
        up += 1
    return float(h[(i - down) % n]), float(h[(i + up) % n])


def calibrate_law(law: str, per_heading: Mapping[float, list[float]]) -> HeadingCalibration:
    """The calibration of one law from its per-heading case distances (see the module docstring)."""
    h = np.array(sorted(per_heading), dtype=float)
    d = np.array([float(np.mean(per_heading[v])) if len(per_heading[v]) == CASES_PER_LAW
                  and all(math.isfinite(x) for x in per_heading[v]) else math.nan for v in h])
    if not np.isfinite(d).any():
        raise ValueError(f"{law}: no heading at which all {CASES_PER_LAW} paper cases completed")
    order = sorted((x, abs(v), k) for k, (v, x) in enumerate(zip(h, d)) if math.isfinite(x))
    i = order[0][2]
    limit = d[i] + FLAT_MARGIN
    n = len(h)
    finite = np.nan_to_num(d, nan=np.inf)
    return HeadingCalibration(law, float(h[i]), float(d[i]), tuple(h.tolist()), tuple(d.tolist()),
                              (float(d[(i - 1) % n]), float(d[(i + 1) % n])), _band(h, finite, i, limit),
                              int(np.sum(finite <= limit)))


def calibrate(rows: Iterable[Mapping[str, Any]]) -> dict[str, HeadingCalibration]:
    """law -> :class:`HeadingCalibration` from a heading campaign's rows (dicts or a DataFrame's records)."""
    return {law: calibrate_law(law, ph) for law, ph in sorted(heading_distances(rows).items())}


def calibration_data(cals: Mapping[str, HeadingCalibration], campaign: str, results: str) -> dict[str, Any]:
    """The JSON content of ``orchestrator/paper/data/paper_case.json``."""
    def entry(c: HeadingCalibration) -> dict[str, Any]:
        return {"psi0": c.psi0, "psi0_deg": math.degrees(c.psi0), "distance": c.distance,
                "distance_at_pi_4": c.at(math.pi / 4), "distance_at_0": c.at(0.0),
                "neighbours": list(c.neighbours), "band": list(c.band), "n_within_margin": c.n_within,
                "n_headings": len(c.headings)}

    return {"_doc": "The paper's start per control law: x0 = (0.7, 0.7, psi0, 0, 0, 0) with psi0 calibrated "
                    "because the paper does not state it (orchestrator/paper/start.py reads this file; "
                    "orchestrator/suite/calibration.py writes it: iqv-paper --calibrate DIR).",
            "criterion": CRITERION, "flat_margin": FLAT_MARGIN, "campaign": campaign, "results": results,
            "psi0": {law: entry(c) for law, c in cals.items()}}


def write_calibration(cals: Mapping[str, HeadingCalibration], campaign: str, results: str,
                      path: Path = PAPER_CASE_FILE) -> Path:
    """Write the calibration data file (see :func:`calibration_data`)."""
    path.write_text(json.dumps(calibration_data(cals, campaign, results), indent=1) + "\n", encoding="utf-8")
    return path
