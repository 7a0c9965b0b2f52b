"""The report's verdict sections: Table 5 (and its psi0 sensitivity) and the targets."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from .paper_cases import CONTROLLERS, INDICES, TITLES, TRAJECTORIES, VEHICLE_TITLES, VEHICLES
from .report_common import fmt, ratio_of, run_of
from .report_table5 import CRITERIA_TEXT, baselines_at_psi0, table5

Verdicts = dict[str, dict[str, list[str]]]


def section_table5(w: Callable[[str], None], results: Mapping[str, Any],
                   pdata: Mapping[str, Any]) -> tuple[Verdicts, Mapping[str, Any]]:
    """## Table 5 from the criteria, against the paper's verdicts; returns (ours, the paper's)."""
    t5 = table5(results)
    w("## Table 5: verdicts from explicit criteria")
    w("")
    w(CRITERIA_TEXT)
    w("| criterion | controller | ours LT | ours CT | paper LT | paper CT | same? |")
    w("|---|---|---|---|---|---|---|")
    pv = pdata["table5_verdicts"]
    n_same = n_all = 0
    for crit, key in (("P.Error", "P.Error"), ("Error y_e", "Error_ye"), ("MCSR", "MCSR"), ("CIV", "CIV"),
                      ("CEBV", "CEBV")):
        for c in CONTROLLERS:
            ours, theirs = t5[key][c], pv[key][c]
            same = [a == b for a, b in zip(ours, theirs)]
            n_same += sum(same)
            n_all += len(same)
            w(f"| {crit} | {TITLES[c]} | {ours[0]} | {ours[1]} | {theirs[0]} | {theirs[1]} | "
              f"{'yes' if all(same) else 'no'} |")
    w("")
    w(f"{n_same} of {n_all} verdicts agree with the paper's.")
    w("")
    variant = baselines_at_psi0(results)
    if variant is not None:
        t5v = table5(variant)
        same_v = sum(a == b for key in t5v for c in CONTROLLERS for a, b in zip(t5v[key][c], pv[key][c]))
        w("Sensitivity: the same verdicts with the baselines started at ψ0 = 0 (BS-IQV at π/4; see "
          "section 2 of the differences below):")
        w("")
        w("| criterion | controller | ours LT | ours CT | paper LT | paper CT |")
        w("|---|---|---|---|---|---|")
        for key in t5v:
            for c in ("adsmc", "gismc"):
                w(f"| {key.replace('_', ' ')} | {TITLES[c]} | {t5v[key][c][0]} | {t5v[key][c][1]} | "
                  f"{pv[key][c][0]} | {pv[key][c][1]} |")
        w("")
        w(f"{same_v} of {n_all} verdicts agree with the paper's in this variant.")
        w("")
    return t5, pv


def section_targets(w: Callable[[str], None], results: Mapping[str, Any], paper: Mapping, t5: Mapping,
                    pv: Mapping) -> None:
    """## Targets: BS-IQV within a factor 1.5, GISMC's effort and lateral error, ADSMC's Table 5 verdicts."""
    w("## Targets")
    w("")
    smaller, larger, n = [], [], 0
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            r, pr = run_of(results, "main", v, "bsiqv", traj), paper.get((v, "bsiqv", traj), {})
            for k in INDICES:
                ratio = ratio_of(r["metrics"].get(k) if r else None, pr.get(k))
                n += 1
                if ratio is None or not (1 / 1.5 <= ratio <= 1.5):
                    (smaller if ratio is not None and ratio < 1 else larger).append(
                        f"{VEHICLE_TITLES[v]} {traj} {k} ({fmt(ratio, 3)})")
    w(f"* **BS-IQV, every index within a factor 1.5 of the paper in all six cases**: "
      f"{n - len(smaller) - len(larger)} of {n} cells met. Missed with ours smaller than the paper's: "
      f"{', '.join(smaller) or 'none'}. Missed with ours larger: {', '.join(larger) or 'none'} (the C-Ranger "
      "complex cells are the windup of section 4 of the differences below).")
    cells = []
    for traj in TRAJECTORIES:
        r, pr = run_of(results, "main", "cranger", "gismc", traj), paper.get(("cranger", "gismc", traj), {})
        if r:
            cells.append(f"{traj} {fmt(ratio_of(r['metrics']['MIAC_tau_u'], pr.get('MIAC_tau_u')), 3)}")
    r = run_of(results, "main", "cranger", "gismc", "linear")
    lateral = (r is not None and r["extra"]["late_mean_abs_ye"] > 0.1 and r["extra"]["late_ye_trend"] > -0.001)
    w(f"* **GISMC, MIAC τ_u within 25 % on C-Ranger**: ratios {', '.join(cells)}. **Large, unsettled lateral "
      f"error**: {'reproduced' if lateral else 'not reproduced'} on C-Ranger linear (late mean |y_e| "
      f"{fmt(r['extra']['late_mean_abs_ye'] if r else None, 3)} m, trend "
      f"{fmt(r['extra']['late_ye_trend'] if r else None, 2)} m/s).")
    rows = [f"{key.replace('_', ' ')}: ours LT {t5[key]['adsmc'][0]}, CT {t5[key]['adsmc'][1]} against "
            f"LT {pv[key]['adsmc'][0]}, CT {pv[key]['adsmc'][1]}" for key in t5]
    w("* **ADSMC, the qualitative verdicts of Table 5**: " + "; ".join(rows) + ".")
    w("")

