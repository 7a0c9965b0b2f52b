""""Where we differ from the paper, and why": the evidence runs, one function per subsection."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ...paper.start import calibrated_psi0
from ..cases import CONTROLLERS, INDICES, TITLES, TRAJECTORIES, VEHICLE_TITLES, VEHICLES
from .common import distance, fmt, run_of


def _attribution(results: Mapping[str, Any], heading: Any, cell: tuple) -> str:
    """Which evidence explains a >25 % cell, from measurements: the start, the step, the ADSMC reconstruction."""
    run, k, ours, theirs, ratio = cell
    v, traj, c = _case_of(run)
    if c == "adsmc":
        return "§5 (our ADSMC is a reconstruction)"
    fine = run_of(results, "h0005", v, c, traj)
    if fine and abs(fine["metrics"][k] / theirs - 1) <= 0.25:
        return "§1 (within 25 % at h = 0.005 s)"
    if heading is not None:
        sel = heading[(heading["plant"] == v) & (heading["controller"] == c) & (heading["trajectory"] == traj) &
                      (heading["status"] == "ok")]
        n = int((abs(sel[k] / theirs - 1) <= 0.25).sum())
        if n:
            return f"§2 (within 25 % from {n} of {len(sel)} start headings; one ψ0 per controller)"
        return ("not the start (no heading within 25 %), not the step" + ("; see §6" if c == "bsiqv" else
                                                                           "; unexplained"))
    return "–"


def _case_of(run: str) -> tuple[str, str, str]:
    """(vehicle, path, controller) of a row name such as ``C-Ranger linear BS-IQV``."""
    for v, title in VEHICLE_TITLES.items():
        if run.startswith(title + " "):
            traj, ctrl = run[len(title) + 1:].split(" ", 1)
            return v, traj, next(c for c, t in TITLES.items() if t == ctrl)
    raise ValueError(run)


def section_differences(w: Callable[[str], None], big: list, results: Mapping[str, Any] | None = None,
                        heading: Any = None) -> None:
    """## The list of cells that differ by more than 25 %, each with the evidence that explains it."""
    w("## Where we differ from the paper by more than 25 %, and why")
    w("")
    if not big:
        w("No cell differs by more than 25 %.")
        w("")
    else:
        w(f"{len(big)} cells differ by more than 25 %. The last column is measured: a cell is put on the start "
          "heading when some start of the heading study brings it within 25 % (the calibration keeps one ψ0 per "
          "controller for all six cases), on the step when the 0.005 s run does.")
        w("")
        w("| run | index | ours | paper | ratio | explained by |")
        w("|---|---|---|---|---|---|")
        for cell in big:
            run, k, ours, theirs, ratio = cell
            why = _attribution(results, heading, cell) if results is not None else "–"
            w(f"| {run} | {k} | {fmt(ours)} | {fmt(theirs)} | {ratio:.2f} | {why} |")
        w("")
    w("The evidence runs below change one factor at a time.")
    w("")


def explain_sampling(w: Callable[[str], None], results: Mapping[str, Any], paper: Mapping) -> None:
    """### 1. Sampling: 0.05 s against 0.005 s."""
    rows = []
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            for c in CONTROLLERS:
                a, b = run_of(results, "main", v, c, traj), run_of(results, "h0005", v, c, traj)
                pr = paper.get((v, c, traj))
                if a and b and pr:
                    rows.append((f"{VEHICLE_TITLES[v]} {traj} {TITLES[c]}", a["metrics"], b["metrics"], pr))
    if rows:
        w("### 1. Sampling: a controller FMU at 0.05 s (zero-order hold) against a 0.005 s step")
        w("")
        w("The paper's controller ran inside Simulink with the solver's 0.05 s step (ode14x); ours is a "
          "sampled controller that holds its command over each communication step. The whole suite was rerun "
          "with a 0.005 s communication step (and a 0.005 s RK4 step in the plant, so the integration is the "
          "same). Distance from the paper = mean over the six indices of |log(ours/paper)|:")
        w("")
        w("| run | distance at 0.05 s | distance at 0.005 s | RMS 0.05 → 0.005 | MIAC τ_u 0.05 → 0.005 |")
        w("|---|---|---|---|---|")
        closer = 0
        for name, m1, m2, pr in rows:
            d1, d2 = distance(m1, pr), distance(m2, pr)
            closer += d2 < d1
            w(f"| {name} | {d1:.3f} | {d2:.3f} | {fmt(m1['RMS_e'], 3)} → {fmt(m2['RMS_e'], 3)} | "
              f"{fmt(m1['MIAC_tau_u'], 4)} → {fmt(m2['MIAC_tau_u'], 4)} |")
        w("")
        w(f"The finer step brings {closer} of {len(rows)} runs closer to the paper.")
        w("")


def explain_heading(w: Callable[[str], None], results: Mapping[str, Any], paper: Mapping) -> None:
    """### 2. The unstated initial heading: the calibrated psi0 against the former default pi/4."""
    w("### 2. The initial heading the paper does not state")
    w("")
    w("Every controller now starts at the shared calibrated ψ0 (section \"The initial heading ψ0\" above); every "
      "main case was also run from the former default ψ0 = π/4 (the linear path's direction) and from the "
      "controller's own fit (the sensitivity). Distance from the paper = mean over the six indices of "
      "|log(ours/paper)|:")
    w("")
    w("| run | ψ0 used | distance at π/4 | distance at ψ0 | RMS π/4 → ψ0 | MIAC τ_u π/4 → ψ0 | "
      "MIAC τ_r π/4 → ψ0 |")
    w("|---|---|---|---|---|---|---|")
    per_ctrl: dict[str, list[tuple[float, float]]] = {c: [] for c in CONTROLLERS}
    own: dict[str, list[float]] = {c: [] for c in CONTROLLERS}
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            for c in CONTROLLERS:
                a, b = run_of(results, "main", v, c, traj), run_of(results, "pi4", v, c, traj)
                pr = paper.get((v, c, traj))
                if not (a and b and pr):
                    continue
                d1, d2 = distance(a["metrics"], pr), distance(b["metrics"], pr)
                per_ctrl[c].append((d1, d2))
                fitted = run_of(results, "perlaw", v, c, traj)
                if fitted:
                    own[c].append(distance(fitted["metrics"], pr))
                x0 = a["extra"].get("x0")
                used = f"{math.degrees(x0[2]):.1f}°" if x0 else "–"
                w(f"| {VEHICLE_TITLES[v]} {traj} {TITLES[c]} | {used} | {d2:.3f} | {d1:.3f} | "
                  f"{fmt(b['metrics']['RMS_e'], 3)} → {fmt(a['metrics']['RMS_e'], 3)} | "
                  f"{fmt(b['metrics']['MIAC_tau_u'], 4)} → {fmt(a['metrics']['MIAC_tau_u'], 4)} | "
                  f"{fmt(b['metrics']['MIAC_tau_r'], 4)} → {fmt(a['metrics']['MIAC_tau_r'], 4)} |")
    w("")
    for c, pairs in per_ctrl.items():
        if pairs:
            d1 = float(np.mean([p[0] for p in pairs]))
            d2 = float(np.mean([p[1] for p in pairs]))
            w(f"* {TITLES[c]}: mean distance {d1:.3f} at the shared ψ0, {d2:.3f} at π/4"
              + (f", {float(np.mean(own[c])):.3f} from its own fit" if own[c] else "") + ".")
    w("")


def explain_windup(w: Callable[[str], None], results: Mapping[str, Any], paper: Mapping, windup: Any = None) -> None:
    """### 4. BS-IQV on C-Ranger's complex path: windup of the law or the start? anti_windup off/on x psi0."""
    w("### 4. Windup of the law, or the start? BS-IQV as printed and with anti-windup, from every heading")
    w("")
    w("The paper's law integrates ∫ζ1e, ∫ζ3e and the adaptive estimates ŵ1, ŵ2c (eq. 46) whether or not the "
      "actuator is saturated, and ŵ only ever grows (tanh, not sgn). The previous pass found C-Ranger's complex "
      "case failing from π/4 and blamed the windup; the start (a large turn under torque saturation) is the "
      "other candidate. `campaigns/windup_heading.toml` runs the six BS-IQV cases from the 64 headings with "
      "`controller.anti_windup` = 0 (the law as printed, the default) and = 1 (ours, not the paper's: integrals "
      "and estimates frozen while an input is saturated). A run *fails* when its late mean ‖e‖ ≥ 0.1 m.")
    w("")
    if windup is not None:
        w("| case | fails as printed (of 64) | fails with anti_windup | as printed: τ_r at its limit, median failing / "
          "tracking [s] | ŵ2c(T) median failing / tracking |")
        w("|---|---|---|---|---|")
        for traj in TRAJECTORIES:
            for v in VEHICLES:
                g = windup[(windup["plant"] == v) & (windup["trajectory"] == traj)]
                if not len(g):
                    continue
                bad = (g["status"] != "ok") | (g["late_mean_position_error"] >= 0.1)
                off, on = g["controller.anti_windup"] == 0, g["controller.anti_windup"] == 1
                fail, ok = g[off & bad], g[off & ~bad]
                w(f"| {VEHICLE_TITLES[v]} {traj} | {int((off & bad).sum())} | {int((on & bad).sum())} | "
                  f"{fmt(fail['time_in_saturation_r'].median() if len(fail) else None, 3)} / "
                  f"{fmt(ok['time_in_saturation_r'].median() if len(ok) else None, 3)} | "
                  f"{fmt(fail['final_w2_hat'].median() if len(fail) else None, 3)} / "
                  f"{fmt(ok['final_w2_hat'].median() if len(ok) else None, 3)} |")
        w("")
        g = windup[(windup["plant"] == "cranger") & (windup["trajectory"] == "complex")].sort_values("x0.psi")
        if len(g):
            from controller_fmu.reference import reference

            r0 = reference("complex", 0.0)
            psi_d0 = math.atan2(r0.yd_dot, r0.xd_dot)
            strip = {aw: "".join("F" if (row["status"] != "ok" or row["late_mean_position_error"] >= 0.1) else "."
                                 for row in g[g["controller.anti_windup"] == aw].to_dict("records")) for aw in (0, 1)}
            w("C-Ranger complex, one character per heading from −180° (F = fails, . = tracks):")
            w("")
            w(f"    as printed     {strip[0]}")
            w(f"    anti_windup=1  {strip[1]}")
            w("")
            off = g[g["controller.anti_windup"] == 0]
            turn = np.degrees(np.abs(np.angle(np.exp(1j * (off["x0.psi"].to_numpy() - psi_d0 - math.pi)))))
            bad = ((off["status"] != "ok") | (off["late_mean_position_error"] >= 0.1)).to_numpy()
            cells = []
            for lo, hi in ((0, 45), (45, 90), (90, 135), (135, 181)):
                sel = (turn >= lo) & (turn < hi)
                cells.append(f"{min(hi, 180)}°: {int(bad[sel].sum())} of {int(sel.sum())}")
            w("The turn a start needs to the stern-first direction it ends in (|ψ0 − ψ_d(0) − 180°|, ψ_d(0) = "
              f"{math.degrees(psi_d0):.1f}°) against failures as printed, by bands up to " + "; ".join(cells) + ".")
            w("")
            on = g[g["controller.anti_windup"] == 1]
            n_off = int(bad.sum())
            n_on = int(((on["status"] != "ok") | (on["late_mean_position_error"] >= 0.1)).sum())
            verdict = ("**Verdict: a property of the law as printed (windup), triggered by the start.** "
                       if n_off and not n_on else "**Verdict: not windup alone.** ")
            near = turn < 45
            psi_c = calibrated_psi0("bsiqv")
            gap = (min(abs(math.remainder(p - psi_c, 2 * math.pi)) for p, b in zip(off["x0.psi"], bad) if b)
                   if psi_c is not None and bad.any() else None)
            w(verdict + f"As printed, {n_off} of {len(off)} starts fail; with the integrals and estimates frozen "
              f"under saturation, {n_on} of {len(on)} fail. In the failing runs τ_r sits at its limit for most of "
              "the run and ŵ2c ends far larger than in the tracking runs (table above): the law winds up. The start "
              f"decides whether it gets there: no start within 45° of the stern-first direction fails "
              f"({int(bad[near].sum())} of {int(near.sum())}), {int(bad[~near].sum())} of {int((~near).sum())} "
              "that need a larger turn under torque saturation do. Neither the start nor the law alone explains "
              "the failure; anti-windup removes it from every start."
              + (f" The calibrated ψ0 tracks; the nearest failing start is {math.degrees(gap):.1f}° "
                 "away." if gap is not None else ""))
            w("")
    found = [(v, traj, run_of(results, "main", v, "bsiqv", traj), run_of(results, "antiwindup", v, "bsiqv", traj))
             for traj in TRAJECTORIES for v in VEHICLES]
    rows = [(v, traj, a, b) for v, traj, a, b in found if a and b]
    if rows:
        w("At the calibrated heading, the main runs against anti-windup:")
        w("")
        w("| run | variant | MIA_xe | MIA_ye | RMS_e | MIAC_tau_u | MIAC_tau_r | late ‖e‖ [m] | max \\|S2\\| | "
          "S1(T) | ŵ1(T) | ŵ2c(T) |")
        w("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for v, traj, a, b in rows:
            pr = paper.get((v, "bsiqv", traj), {})
            name = f"{VEHICLE_TITLES[v]} {traj}"
            w(f"| {name} | paper | " + " | ".join(fmt(pr.get(k), 3) for k in INDICES[:5]) + " | – | – | – | – | – |")
            for label, r in (("as printed", a), ("anti_windup=1", b)):
                e = r["extra"]
                w(f"| {name} | {label} | " + " | ".join(fmt(r["metrics"][k], 3) for k in INDICES[:5]) +
                  f" | {fmt(e['late_mean_position_error'], 3)} | {fmt(e['max_abs_S2'], 3)} | "
                  f"{fmt(e.get('final_S1'), 3)} | {fmt(e.get('final_w1_hat'), 3)} | "
                  f"{fmt(e.get('final_w2_hat'), 3)} |")
        w("")
        w("The defaults stay as printed (the paper's law); `anti_windup` is an option for users who want a law that "
          "does not wind up.")
        w("")


def explain_delta_sign(w: Callable[[str], None], results: Mapping[str, Any]) -> None:
    """### 3. The Delta/Pi22 sign and the stern-first motion."""
    w("### 3. The Δ/Π22 sign and the stern-first motion")
    w("")
    w("With the literal reading of the paper (Δ = [δ, 0], Π22 = −δ; the default) BS-IQV drives the vehicle "
      "backwards along the path: the late surge velocity u and the heading offset from the path direction "
      "(≈ π means stern first) are in the table of steady behaviour above. Against the +15 N surge "
      "disturbance this costs more thrust, which is what the paper's BS-IQV MIAC τ_u values show (59.6 N on "
      "C-Ranger linear against 26.8 N for the forward-moving baselines). The alternative reading "
      "(`controller.delta_sign=-1`, Π22 = +δ):")
    w("")
    w("| run | late u [m/s] | heading offset [rad] | late ‖e‖ [m] | RMS | MIAC τ_u | MIAC τ_r |")
    w("|---|---|---|---|---|---|---|")
    for v, traj in (("ropos_c1", "linear"), ("ropos_c1", "complex"), ("cranger", "linear")):
        for tag, label in (("main", "literal"), ("deltasign", "alternative")):
            r = run_of(results, tag, v, "bsiqv", traj)
            if r:
                e, m = r["extra"], r["metrics"]
                w(f"| {VEHICLE_TITLES[v]} {traj}, {label} | {fmt(e['late_mean_u'], 3)} | "
                  f"{fmt(e['late_heading_offset'], 3)} | {fmt(e['late_mean_position_error'], 3)} | "
                  f"{fmt(m['RMS_e'], 3)} | {fmt(m['MIAC_tau_u'], 4)} | {fmt(m['MIAC_tau_r'], 4)} |")
    w("")
    w("ROPOS travels forward under the alternative reading (m23/δ < m22); C-Ranger cannot (24/0.05 = 480 > "
      "273.8, docs/design.md §4.4).")
    w("")


#: BS-IQV's readings of eq. (51) and A12 that the calibrated result depends on: (tag of the runs, what they change)
LAMBDA2_VARIANTS = (("main", "option (a), Λ2 with the exact \\|ζ̇3d\\| (the default)"),
                    ("lambda2_literal", "option (a), Λ2 as printed (`lambda2_literal=1`: m̄22 − m̄11, signed Φ̂)"),
                    ("zetadot_b", "option (b), ζ̇_d from v̇ = Ĥ2/N̂2 (`zeta_dot_method=1`)"))


def explain_lambda2(w: Callable[[str], None], results: Mapping[str, Any], paper: Mapping) -> None:
    """### The readings of Λ2 and ζ̇_d that BS-IQV's agreement rests on (A10, A12), at the calibrated start."""
    from ..calibration import FIT_FACTOR

    rows = []
    for tag, what in LAMBDA2_VARIANTS:
        n = ok = 0
        ds = []
        for traj in TRAJECTORIES:
            for v in VEHICLES:
                r, pr = run_of(results, tag, v, "bsiqv", traj), paper.get((v, "bsiqv", traj))
                if not (r and pr):
                    continue
                ds.append(distance(r["metrics"], pr))
                for k in INDICES:
                    n += 1
                    ok += 1 / FIT_FACTOR <= r["metrics"][k] / pr[k] <= FIT_FACTOR
        if n:
            rows.append((what, ok, n, float(np.mean(ds))))
    if len(rows) < 2:
        return
    w("### 3b. What BS-IQV's agreement rests on: the readings of Λ2 and of ζ̇_d")
    w("")
    w("The spec leaves two choices open that change BS-IQV's numbers (docs/design.md A10, A12). At the same start "
      "(the shared calibrated ψ0), the six BS-IQV cases under each reading:")
    w("")
    w("| reading | cells within ×1.5 (of 36) | mean distance |")
    w("|---|---|---|")
    for what, ok, n, d in rows:
        w(f"| {what} | {ok} of {n} | {d:.3f} |")
    w("")
    w("The default is the one that is principled (a valid bound, the loop solved exactly), not the one that fits "
      "best; the figures above say how much of the agreement depends on it.")
    w("")


def explain_other(w: Callable[[str], None]) -> None:
    """### 5. The ADSMC reconstruction; 6. other known differences."""
    w("### 5. The ADSMC reconstruction")
    w("")
    w("Neither the ADSMC of ref. [4] nor Herman's descriptions of it could be obtained; `controller_fmu/adsmc.py` "
      "is a documented reconstruction of the dynamical sliding-mode family with the paper's gains unchanged "
      "(its module docstring lists every choice). Its cells are therefore evidence about the family, not "
      "about the paper's implementation, and large differences there are expected.")
    w("")
    w("### 6. Other known differences")
    w("")
    w("* Solver: the paper used Simulink's ode14x (implicit) at 0.05 s; our plant uses RK4 with 10 substeps "
      "per 0.05 s step.\n"
      "* Disturbance signs of f_v and f_r and the Table 1 drag-column split are inferences "
      "(docs/design.md A5, A6).\n"
      "* BS-IQV drives σ = v_p − Δ, not the position error, to zero: where σ has converged the body-frame "
      "error tends to Δ = [δ, 0], so a late ‖e‖ near δ is by design; where S1 has not settled (section 4) the "
      "late error can be smaller or larger than δ.")
    w("")
