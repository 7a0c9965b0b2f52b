"""The report's verdict sections: Table 5 from the evidence, and the targets."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from ...paper.start import calibrated_psi0
from ...results.metrics import START_WINDOW
from ..calibration import FIT_FACTOR
from ..cases import CONTROLLERS, INDICES, TITLES, TRAJECTORIES, VEHICLE_TITLES, VEHICLES
from .common import fmt, ratio_of, run_of
from .table5 import CRITERIA_TEXT, SETTLED_POSITION_ERROR, Verdicts, agreement, table5, table5_single_runs

Writer = Callable[[str], None]
#: the report of the first pass (psi0 = pi/4 for every controller, MCSR from one twin run, no spread)
PREVIOUS_AGREEMENT = (19, 30)
#: the second pass (one psi0 per controller, 112.5 / 5.6 / -16.9 deg, fitted on the 64-heading grid)
PER_LAW_PASS_AGREEMENT = (18, 30)
ROWS = (("P.Error", "P.Error"), ("Error y_e", "Error_ye"), ("MCSR", "MCSR"), ("CIV", "CIV"), ("CEBV", "CEBV"))


def fits(ratio: float | None) -> bool:
    """ours / paper within FIT_FACTOR either way."""
    return ratio is not None and 1 / FIT_FACTOR <= ratio <= FIT_FACTOR


def section_table5(w: Writer, results: Mapping[str, Any], pdata: Mapping[str, Any], studies: Any
                   ) -> tuple[Verdicts, Mapping[str, Any]]:
    """## Table 5 from the criteria and the evidence, against the paper's verdicts; returns (ours, the paper's)."""
    maps = studies.com_shift if studies is not None else None
    mc = studies.model_error if studies is not None else None
    t5 = table5(results, maps, mc)
    pv = pdata["table5_verdicts"]
    w("## Table 5: verdicts from explicit criteria and their evidence")
    w("")
    w(CRITERIA_TEXT)
    n_draws = int(mc["draw"].nunique()) if mc is not None else 0
    w(f"q = share of the {n_draws} Monte-Carlo draws (MCSR: of the two nominal-model readings of the maps) that give "
      "our verdict; `?` = uncertain.")
    w("")
    w("| criterion | controller | ours LT | ours CT | q LT | q CT | paper LT | paper CT | same? |")
    w("|---|---|---|---|---|---|---|---|---|")
    for crit, key in ROWS:
        for c in CONTROLLERS:
            ours, theirs = t5[key][c], pv[key][c]
            same = all(a.value == b for a, b in zip(ours, theirs))
            w(f"| {crit} | {TITLES[c]} | {ours[0].text()} | {ours[1].text()} | {fmt(ours[0].agreement, 3)} | "
              f"{fmt(ours[1].agreement, 3)} | {theirs[0]} | {theirs[1]} | {'yes' if same else 'no'} |")
    w("")
    n_same, n_all = agreement(t5, pv)
    unsure = [(k, c, i) for k in t5 for c in t5[k] for i, v in enumerate(t5[k][c]) if v.uncertain]
    unsure_same = sum(t5[k][c][i].value == pv[k][c][i] for k, c, i in unsure)
    by = sum(a.value == b for a, b in zip(t5["CIV"]["bsiqv"], pv["CIV"]["bsiqv"]))
    w(f"**{n_same} of {n_all} verdicts agree with the paper's** ({len(unsure)} of ours are uncertain, {unsure_same} "
      f"of those agree; {by} agree by construction: BS-IQV is the CIV reference, `+` by definition in both). Table 5 "
      "is the one comparison no calibration is fitted to. The first pass of this report (every controller from "
      f"ψ0 = π/4, MCSR from one symmetric-twin run, no spread) had {PREVIOUS_AGREEMENT[0]} of "
      f"{PREVIOUS_AGREEMENT[1]}; the second (one ψ0 per controller fitted to Tables 2–4) "
      f"{PER_LAW_PASS_AGREEMENT[0]} of {PER_LAW_PASS_AGREEMENT[1]}.")
    w("")
    single = table5_single_runs(results)
    s_same, _ = agreement(single, pv)
    line = (f"The former single-run criteria give {s_same} of {n_all} on the calibrated main runs")
    if run_of(results, "pi4", "cranger", "bsiqv", "linear") is not None:
        old = table5_single_runs(results, "pi4", "sym_pi4")
        o_same, _ = agreement(old, pv)
        line += f" and {o_same} of {n_all} on this suite's ψ0 = π/4 runs (the previous pass's setting)"
    w(line + ".")
    w("")
    return t5, pv


def _heading_ratio_range(heading: Any, v: str, c: str, traj: str, k: str, paper_value: float) -> tuple[float, float]:
    sel = heading[(heading["plant"] == v) & (heading["controller"] == c) & (heading["trajectory"] == traj)
                  & (heading["status"] == "ok")]
    r = sel[k] / paper_value
    return float(r.min()), float(r.max())


def section_targets(w: Writer, results: Mapping[str, Any], paper: Mapping, t5: Verdicts, pv: Mapping,
                    studies: Any) -> None:
    """## Targets: BS-IQV within x1.5 (or the measured reason), the baselines' counts, Table 5's agreement."""
    heading = studies.heading if studies is not None else None
    w("## Targets")
    w("")
    missed, n, fail_track = [], 0, []
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            r, pr = run_of(results, "main", v, "bsiqv", traj), paper.get((v, "bsiqv", traj), {})
            if r is None or not r["complete"] or r["extra"]["late_mean_position_error"] >= SETTLED_POSITION_ERROR:
                fail_track.append(f"{VEHICLE_TITLES[v]} {traj}")
            for k in INDICES:
                n += 1
                ratio = ratio_of(r["metrics"].get(k) if r else None, pr.get(k))
                if not fits(ratio):
                    missed.append((v, traj, k, ratio, pr.get(k)))
    w(f"**BS-IQV, every index within ×{FIT_FACTOR} of the paper in all six cases, or the measured reason**: "
      f"{n - len(missed)} of {n} cells within ×{FIT_FACTOR} at the shared calibrated ψ0 = "
      f"{math.degrees(calibrated_psi0('bsiqv') or math.nan):.1f}°. "
      + ("Every case tracks (late mean ‖e‖ < 0.1 m)." if not fail_track else
         f"**Cases that do not track: {', '.join(fail_track)}.**"))
    w("")
    if missed:
        n_h = heading["x0.psi"].nunique() if heading is not None else 0
        w(f"| case | index | ours / paper | over the {n_h} headings | at h = 0.005 s | with anti_windup | reason |")
        w("|---|---|---|---|---|---|---|")
        for v, traj, k, ratio, pval in missed:
            lo, hi = _heading_ratio_range(heading, v, "bsiqv", traj, k, pval) if heading is not None else (None, None)
            fine = run_of(results, "h0005", v, "bsiqv", traj)
            aw = run_of(results, "antiwindup", v, "bsiqv", traj)
            r_fine = ratio_of(fine["metrics"][k], pval) if fine else None
            r_aw = ratio_of(aw["metrics"][k], pval) if aw else None
            reason = _reason(results, v, traj, k, ratio, lo, hi, r_fine, r_aw)
            w(f"| {VEHICLE_TITLES[v]} {traj} | {k} | {fmt(ratio, 3)} | {fmt(lo, 3)} … {fmt(hi, 3)} | "
              f"{fmt(r_fine, 3)} | {fmt(r_aw, 3)} | {reason} |")
        w("")
    for c in CONTROLLERS:
        if c == "bsiqv":
            continue
        now, before = _fit_count(results, "main", c, paper), _fit_count(results, "pi4", c, paper)
        own = _fit_count(results, "perlaw", c, paper)
        w(f"* **{TITLES[c]} at the shared ψ0 = {math.degrees(calibrated_psi0(c) or math.nan):.1f}°**: "
          f"{now[0]} of {now[1]} cells within ×{FIT_FACTOR}" +
          (f" (from the former ψ0 = π/4: {before[0]} of {before[1]}" if before[1] else "") +
          (f"; from its own fit, the sensitivity: {own[0]} of {own[1]})" if own[1] else (")" if before[1] else ""))
          + ".")
    n_h = heading["x0.psi"].nunique() if heading is not None else 0
    w("* **The baselines' ROPOS complex-path limit cycles** (late ‖e‖ ≈ 1–2.6 m from π/4 in the first pass). "
      f"Main run at the calibrated ψ0, and over the {n_h} starts of the heading study the ones that end ≥ 0.1 m off "
      "the path (the path runs at 0.2 m/s):")
    w("")
    w("| case | late ‖e‖ at ψ0_c [m] | late ū, θ at ψ0_c | MIAC τ_r ours / paper | τ_r chattering [s] | "
      "starts ending off the path | their median late ū, θ |")
    w("|---|---|---|---|---|---|---|")
    tracked = True
    for v in ("ropos_c1", "ropos_c2"):
        for c in ("gismc", "adsmc"):
            r, pr = run_of(results, "main", v, c, "complex"), paper.get((v, c, "complex"), {})
            if r is None:
                continue
            e, m = r["extra"], r["metrics"]
            tracked &= r["complete"] and e["late_mean_position_error"] < SETTLED_POSITION_ERROR
            off, typical = "–", "–"
            if heading is not None:
                sel = heading[(heading["plant"] == v) & (heading["controller"] == c) &
                              (heading["trajectory"] == "complex")]
                bad = sel[(sel["status"] != "ok") | (sel["late_mean_position_error"] >= SETTLED_POSITION_ERROR)]
                off = f"{len(bad)} of {len(sel)}"
                if len(bad):
                    typical = (f"{bad['late_mean_u'].median():.3f} m/s, "
                               f"{math.degrees(bad['late_heading_offset'].median()):.0f}°")
            w(f"| {VEHICLE_TITLES[v]} complex {TITLES[c]} | {fmt(e['late_mean_position_error'], 3)} | "
              f"{fmt(e['late_mean_u'], 3)} m/s, {math.degrees(e['late_heading_offset']):.0f}° | "
              f"{fmt(ratio_of(m['MIAC_tau_r'], pr.get('MIAC_tau_r')), 3)} | {fmt(m.get('chatter_time_tau_r'), 3)} | "
              f"{off} | {typical} |")
    w("")
    w("Explained: the limit cycles (the vehicle circles faster than the path, far off its tangent) are one of two "
      "attractors of the closed loop, and the start picks it; from the narrow band of starts around the path's "
      "direction the baselines track. " + ("Every main run starts inside its band and tracks, so the limit cycles "
      "are gone from the tables. " if tracked else "**Some main runs still end in a limit cycle.** ") +
      "Where MIAC τ_r stays above the paper's without chattering (0 s of ≥ 3 sign changes per second), it is a "
      "large, slow torque of the controller; for ADSMC that is our reconstruction (section 5 below).")
    w("")
    n_same, n_all = agreement(t5, pv)
    w(f"* **Table 5** (out of fit): {n_same} of {n_all} verdicts agree with the paper's (the first pass: "
      f"{PREVIOUS_AGREEMENT[0]} of {PREVIOUS_AGREEMENT[1]}, the second: {PER_LAW_PASS_AGREEMENT[0]} of "
      f"{PER_LAW_PASS_AGREEMENT[1]}).")
    w("")


def _fit_count(results: Mapping[str, Any], tag: str, c: str, paper: Mapping) -> tuple[int, int]:
    ok = n = 0
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            r = run_of(results, tag, v, c, traj)
            if r is None:
                continue
            for k in INDICES:
                n += 1
                ok += fits(ratio_of(r["metrics"].get(k), paper.get((v, c, traj), {}).get(k)))
    return ok, n


def _reason(results: Mapping[str, Any], v: str, traj: str, k: str, ratio: float | None, lo: float | None,
            hi: float | None, r_fine: float | None, r_aw: float | None) -> str:
    """The measured reason a BS-IQV cell misses x1.5: which of the candidate causes the evidence rules out."""
    parts = []
    if lo is not None and hi is not None:
        if hi < 1 / FIT_FACTOR or lo > FIT_FACTOR:
            parts.append("no start heading reaches ×1.5")
        else:
            parts.append("some headings reach ×1.5, the one ψ0 of all six cases does not")
    if r_fine is not None and not fits(r_fine):
        parts.append("not the step")
    if r_aw is not None and not fits(r_aw):
        parts.append("not windup")
    r = run_of(results, "main", v, "bsiqv", traj)
    if r is not None and ratio is not None and k in ("MIA_xe", "RMS_e", "MIA_ye"):
        share = r["extra"].get(f"start_share_{k}")
        if share is not None and math.isfinite(share):
            # like for like: the same index over the paper's window (the whole run), split at the start window
            parts.append(f"same whole-run window as the paper: {100 * share:.0f} % of our {k} accrues in the first "
                         f"{START_WINDOW:g} s" + (" (a start transient, not the steady tracking)" if share > 0.5 else
                                                  " (the steady part dominates)")
                         + ("; at δ by design: σ → 0 leaves e → Δ = [δ, 0]" if k == "MIA_xe" else ""))
    return "; ".join(parts)
