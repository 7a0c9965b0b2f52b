""""Where we differ from the paper, and why": the evidence runs, one function per subsection."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .paper_cases import CONTROLLERS, INDICES, TITLES, TRAJECTORIES, VEHICLE_TITLES, VEHICLES
from .report_common import distance, fmt, run_of


def section_differences(w: Callable[[str], None], big: list) -> None:
    """## The list of cells that differ by more than 25 %."""
    w("## Where we differ from the paper by more than 25 %, and why")
    w("")
    if not big:
        w("No cell differs by more than 25 %.")
        w("")
    else:
        w(f"{len(big)} cells differ by more than 25 %:")
        w("")
        w("| run | index | ours | paper | ratio |")
        w("|---|---|---|---|---|")
        for run, k, ours, theirs, ratio in big:
            w(f"| {run} | {k} | {fmt(ours)} | {fmt(theirs)} | {ratio:.2f} |")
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
    """### 2. The unstated initial heading: psi0 = pi/4 against 0."""
    w("### 2. The initial conditions the paper does not state")
    w("")
    w("The paper gives only \"p_d0 = [0.7, 0.7]\". We start the vehicle at (0.7, 0.7) at rest with ψ0 = π/4 "
      "(the direction of the linear path; docs/design.md A14). Every main case was rerun with ψ0 = 0. "
      "Distance from the paper = mean over the six indices of |log(ours/paper)| (0 = identical; 0.29 = a "
      "factor 1.33 on average):")
    w("")
    w("| run | distance, ψ0 = π/4 | distance, ψ0 = 0 | RMS π/4 → 0 | MIAC τ_u π/4 → 0 | MIAC τ_r π/4 → 0 |")
    w("|---|---|---|---|---|---|")
    per_ctrl: dict[str, list[tuple[float, float]]] = {c: [] for c in CONTROLLERS}
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            for c in CONTROLLERS:
                a, b = run_of(results, "main", v, c, traj), run_of(results, "psi0", v, c, traj)
                pr = paper.get((v, c, traj))
                if not (a and b and pr):
                    continue
                d1, d2 = distance(a["metrics"], pr), distance(b["metrics"], pr)
                per_ctrl[c].append((d1, d2))
                w(f"| {VEHICLE_TITLES[v]} {traj} {TITLES[c]} | {d1:.3f} | {d2:.3f} | "
                  f"{fmt(a['metrics']['RMS_e'], 3)} → {fmt(b['metrics']['RMS_e'], 3)} | "
                  f"{fmt(a['metrics']['MIAC_tau_u'], 4)} → {fmt(b['metrics']['MIAC_tau_u'], 4)} | "
                  f"{fmt(a['metrics']['MIAC_tau_r'], 4)} → {fmt(b['metrics']['MIAC_tau_r'], 4)} |")
    w("")
    for c, pairs in per_ctrl.items():
        if pairs:
            d1 = float(np.mean([p[0] for p in pairs]))
            d2 = float(np.mean([p[1] for p in pairs]))
            w(f"* {TITLES[c]}: mean distance {d1:.3f} with ψ0 = π/4, {d2:.3f} with ψ0 = 0 "
              f"({'π/4' if d1 <= d2 else '0'} fits the paper better).")
    w("")
    w("The default stays ψ0 = π/4 for all three controllers (one initial state for the whole comparison, as "
      "the paper implies); `--x0 0.7,0.7,0,0,0,0` gives the other.")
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


def explain_windup(w: Callable[[str], None], results: Mapping[str, Any], paper: Mapping) -> None:
    """### 4. Integrator and adaptive-estimate windup, with and without anti_windup."""
    rows = [(v, traj, run_of(results, "main", v, "bsiqv", traj), run_of(results, "antiwindup", v, "bsiqv", traj))
            for traj in TRAJECTORIES for v in VEHICLES]
    rows = [r for r in rows if r[2] and r[3]]
    if rows:
        w("### 4. Integrator and adaptive-estimate windup in BS-IQV as printed")
        w("")
        w("The paper's law integrates ∫ζ1e, ∫ζ3e and the adaptive estimates ŵ1, ŵ2c (eq. 46) whether or not "
          "the actuator is saturated, and ŵ only ever grows (tanh, not sgn). While τ_r or τ_u is saturated at "
          "the start, these states wind up. On C-Ranger's complex path this ends in a slow spin near the path; "
          "elsewhere it leaves large, slowly relaxing surfaces. `controller.anti_windup=1` (ours, not the paper's: "
          "freeze the integrals and adaptive estimates while the actuator is saturated) against the law as "
          "printed:")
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
        w("The defaults stay as printed (the paper's law); the option is there for users who want a law that "
          "does not wind up.")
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
