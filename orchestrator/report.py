"""The report of ``iqv-paper``: our numbers beside the paper's, every cell read from the runs.

Table 5 is computed from the explicit criteria in :data:`CRITERIA` (written into the report too).
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from plant_fmu.model import coupling_index, iqv_coefficients
from plant_fmu.vehicles import load_vehicle

from .paper import CONTROLLERS, ENERGIES, INDICES, TITLES, TRAJECTORIES, VEHICLE_TITLES, VEHICLES
from .paper_data import paper_results

#: thresholds of the Table 5 verdicts (m); see CRITERIA_TEXT
SETTLED_POSITION_ERROR = 0.10
SETTLED_LATERAL_ERROR = 0.05
MCSR_FACTOR, MCSR_MARGIN = 1.5, 0.02
CIV_FACTOR = 0.9
#: a cell differing from the paper by more than this is explained in the report
EXPLAIN_ABOVE = 0.25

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


def _paper_rows() -> dict[tuple[str, str, str], dict[str, Any]]:
    return {(r["vehicle"], r["controller"], r["trajectory"]): r for r in paper_results()["runs"]}


def _get(results: Mapping[str, Any], tag: str, vehicle: str, ctrl: str, traj: str) -> dict[str, Any] | None:
    r = results.get(f"{tag}/{vehicle}-{ctrl}-{traj}")
    return r if r and r.get("metrics") else None


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _ratio(ours: float | None, paper: float | None) -> float | None:
    if ours is None or paper is None or paper == 0:
        return None
    return ours / paper


def _distance(m: Mapping[str, Any], pr: Mapping[str, Any]) -> float:
    """Mean |log(ours / paper)| over the six indices (0 = identical)."""
    vals = [abs(math.log(m[k] / pr[k])) for k in INDICES if m.get(k) and pr.get(k) and m[k] > 0]
    return float(np.mean(vals)) if vals else math.nan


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
            runs = {v: _get(results, "main", v, c, traj) for v in vehicles}
            ok = {v: r is not None and r["complete"] and
                  r["extra"]["late_mean_position_error"] < SETTLED_POSITION_ERROR for v, r in runs.items()}
            n_ok = sum(ok.values())
            out["P.Error"][c].append("+" if n_ok == len(vehicles) else ("-/+" if n_ok else "-"))
            lat = all(r is not None and r["extra"]["late_mean_abs_ye"] < SETTLED_LATERAL_ERROR for r in runs.values())
            out["Error_ye"][c].append("+" if lat else "-")
            robust = True
            for v, r in runs.items():
                twin = _get(results, "sym", "cranger_sym" if v == "cranger" else "ropos_c1_sym", c, traj)
                if r is None or twin is None:
                    robust = False
                    continue
                robust &= r["metrics"]["RMS_e"] <= MCSR_FACTOR * twin["metrics"]["RMS_e"] + MCSR_MARGIN
            out["MCSR"][c].append("+" if robust else "-")
            if c == "bsiqv":
                out["CIV"][c].append("+")
            else:
                ref = {v: _get(results, "main", v, "bsiqv", traj) for v in vehicles}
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


def _comparison_figures(results: Mapping[str, Any], fig_dir: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    for v in VEHICLES:
        fig, axes = plt.subplots(1, 2, figsize=(13, 5))
        for ax, traj in zip(axes, TRAJECTORIES):
            first = True
            for i, c in enumerate(CONTROLLERS):
                r = _get(results, "main", v, c, traj)
                if r is None or "path" not in r["extra"]:
                    continue
                p = r["extra"]["path"]
                if first:
                    ax.plot(p["x_d"], p["y_d"], "k--", lw=1.2, label="desired")
                    first = False
                ax.plot(p["x"], p["y"], f"C{i}", lw=1.2, label=TITLES[c])
            ax.set_title(f"{VEHICLE_TITLES[v]}, {traj} path")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
        fig.tight_layout()
        name = f"compare-{v}.png"
        fig.savefig(fig_dir / name, dpi=90)
        plt.close(fig)
        names.append(name)
    return names


def write_report(payload: Mapping[str, Any], out: Path) -> Path:
    """Write ``out/report.md`` and ``out/figures/`` from the suite's ``results.json`` payload."""
    results = payload["results"]
    man = payload.get("manifest", {})
    paper = _paper_rows()
    pdata = paper_results()
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    lines: list[str] = []
    w = lines.append
    w("# Herman (Sensors 2025) reproduced through FMI co-simulation")
    w("")
    w("Generated by `iqv-paper` from the runs listed in `results.json`; every number of ours below is read from "
      "those runs, the paper's from `orchestrator/data/paper_results.json`. Ratio = ours / paper.")
    w("")
    w("## Run manifest")
    w("")
    vers = man.get("versions", {})
    w(f"* command: `{' '.join(man.get('command', []))}`; {man.get('n_runs', len(results))} runs in "
      f"{man.get('jobs', '?')} processes, wall time {_fmt(man.get('wall_time_s'), 3)} s; "
      f"started {man.get('started', '?')}, finished {man.get('finished', '?')}")
    w("* master: Gauss–Seidel (controller, plant, sources), communication step 0.05 s, plant RK4 with 10 "
      "substeps; initial state (0.7, 0.7, π/4) at rest; disturbance of §5.4 on; nominal model = plant "
      "parameters, W = 0.2; gains and limits of §6–§7")
    w("* versions: " + ", ".join(f"{k} {v}" for k, v in vers.items()))
    w("")
    # constants
    w("## Vehicle constants (Appendix B)")
    w("")
    w("| vehicle | N̂1 | N̂2 | N̂3 ours | N̂3 paper | χ ours | χ paper |")
    w("|---|---|---|---|---|---|---|")
    for v in VEHICLES:
        p = load_vehicle(v)
        q = iqv_coefficients(p)
        w(f"| {VEHICLE_TITLES[v]} | {q.N1:g} | {q.N2:g} | {q.N3:.5g} | {pdata['N_hat'][v][2]:g} | "
          f"{coupling_index(p):.4f} | {pdata['chi'][v]:g} |")
    w("")
    # tables 2-4
    big: list[tuple[str, str, float, float, float]] = []
    for table, vehicles, trajs in ((2, ("cranger",), TRAJECTORIES), (3, ("ropos_c1", "ropos_c2"), ("linear",)),
                                   (4, ("ropos_c1", "ropos_c2"), ("complex",))):
        w(f"## Table {table}")
        w("")
        w("| vehicle | path | controller | " + " | ".join(f"{k} ours / paper (ratio)" for k in INDICES) + " |")
        w("|---|---|---|" + "---|" * len(INDICES))
        for traj in trajs:
            for v in vehicles:
                for c in CONTROLLERS:
                    r = _get(results, "main", v, c, traj)
                    pr = paper.get((v, c, traj), {})
                    cells = []
                    for k in INDICES:
                        ours = r["metrics"].get(k) if r else None
                        ratio = _ratio(ours, pr.get(k))
                        cells.append(f"{_fmt(ours)} / {_fmt(pr.get(k))} ({_fmt(ratio, 2)})")
                        if ratio is not None and abs(ratio - 1) > EXPLAIN_ABOVE:
                            big.append((f"{VEHICLE_TITLES[v]} {traj} {TITLES[c]}", k, ours, pr[k], ratio))
                    flag = "" if r and r["complete"] else " **(incomplete)**"
                    w(f"| {VEHICLE_TITLES[v]} | {traj} | {TITLES[c]}{flag} | " + " | ".join(cells) + " |")
        w("")
    # energies
    w("## Mean kinetic energies of BS-IQV (Section 6)")
    w("")
    w("| vehicle | path | " + " | ".join(f"{k} ours / paper (ratio)" for k in ENERGIES) + " |")
    w("|---|---|" + "---|" * len(ENERGIES))
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            r = _get(results, "main", v, "bsiqv", traj)
            pr = paper.get((v, "bsiqv", traj), {})
            cells = [f"{_fmt(r['metrics'].get(k) if r else None)} / {_fmt(pr.get(k))} "
                     f"({_fmt(_ratio(r['metrics'].get(k) if r else None, pr.get(k)), 2)})" for k in ENERGIES]
            w(f"| {VEHICLE_TITLES[v]} | {traj} | " + " | ".join(cells) + " |")
    w("")
    # table 5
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
    variant = _baselines_at_psi0(results)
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
    _targets(w, results, paper, t5, pv)
    # evidence quantities per main run
    w("## Steady behaviour of every run (last 25 % of the horizon)")
    w("")
    w("| run | late ‖e‖ [m] | late \\|y_e\\| [m] | \\|y_e\\| trend [m/s] | late u [m/s] | heading offset from the path "
      "[rad] | settling time [s] | max \\|τ_u\\| [N] |")
    w("|---|---|---|---|---|---|---|---|")
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            for c in CONTROLLERS:
                r = _get(results, "main", v, c, traj)
                if r is None:
                    continue
                e, m = r["extra"], r["metrics"]
                w(f"| {VEHICLE_TITLES[v]} {traj} {TITLES[c]} | {_fmt(e['late_mean_position_error'], 3)} | "
                  f"{_fmt(e['late_mean_abs_ye'], 3)} | {_fmt(e['late_ye_trend'], 2)} | {_fmt(e['late_mean_u'], 3)} | "
                  f"{_fmt(e['late_heading_offset'], 3)} | {_fmt(m.get('settling_time'), 3)} | "
                  f"{_fmt(m.get('max_abs_tau_u_applied'), 4)} |")
    w("")
    _explanations(w, results, big, paper)
    # figures
    w("## Figures")
    w("")
    for name in _comparison_figures(results, fig_dir):
        w(f"![{name}](figures/{name})")
        w("")
    w("Per run, the panels (a)–(f) of the paper's Figures 2–16 (path, position errors, velocities, force and "
      "torque with limits, kinetic energies, Δζ):")
    w("")
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            for c in CONTROLLERS:
                src = out / "main" / f"{v}-{c}-{traj}" / "overview.png"
                if src.is_file():
                    name = f"{v}-{c}-{traj}.png"
                    shutil.copy2(src, fig_dir / name)
                    w(f"* [{VEHICLE_TITLES[v]}, {traj}, {TITLES[c]}](figures/{name})")
    w("")
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _baselines_at_psi0(results: Mapping[str, Any]) -> dict[str, Any] | None:
    """A results view with the baselines' main and twin runs replaced by their psi0 = 0 runs."""
    view = dict(results)
    for name, r in results.items():
        tag, rest = name.split("/", 1)
        if tag in ("psi0", "sym_psi0") and "-bsiqv-" not in rest:
            view[("main" if tag == "psi0" else "sym") + "/" + rest] = r
    changed = any(n.startswith("psi0/") for n in results)
    return view if changed else None


def _targets(w: Any, results: Mapping[str, Any], paper: Mapping, t5: Mapping, pv: Mapping) -> None:
    w("## Targets")
    w("")
    smaller, larger, n = [], [], 0
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            r, pr = _get(results, "main", v, "bsiqv", traj), paper.get((v, "bsiqv", traj), {})
            for k in INDICES:
                ratio = _ratio(r["metrics"].get(k) if r else None, pr.get(k))
                n += 1
                if ratio is None or not (1 / 1.5 <= ratio <= 1.5):
                    (smaller if ratio is not None and ratio < 1 else larger).append(
                        f"{VEHICLE_TITLES[v]} {traj} {k} ({_fmt(ratio, 3)})")
    w(f"* **BS-IQV, every index within a factor 1.5 of the paper in all six cases**: "
      f"{n - len(smaller) - len(larger)} of {n} cells met. Missed with ours smaller than the paper's: "
      f"{', '.join(smaller) or 'none'}. Missed with ours larger: {', '.join(larger) or 'none'} (the C-Ranger "
      "complex cells are the windup of section 4 of the differences below).")
    cells = []
    for traj in TRAJECTORIES:
        r, pr = _get(results, "main", "cranger", "gismc", traj), paper.get(("cranger", "gismc", traj), {})
        if r:
            cells.append(f"{traj} {_fmt(_ratio(r['metrics']['MIAC_tau_u'], pr.get('MIAC_tau_u')), 3)}")
    r = _get(results, "main", "cranger", "gismc", "linear")
    lateral = (r is not None and r["extra"]["late_mean_abs_ye"] > 0.1 and r["extra"]["late_ye_trend"] > -0.001)
    w(f"* **GISMC, MIAC τ_u within 25 % on C-Ranger**: ratios {', '.join(cells)}. **Large, unsettled lateral "
      f"error**: {'reproduced' if lateral else 'not reproduced'} on C-Ranger linear (late mean |y_e| "
      f"{_fmt(r['extra']['late_mean_abs_ye'] if r else None, 3)} m, trend "
      f"{_fmt(r['extra']['late_ye_trend'] if r else None, 2)} m/s).")
    rows = [f"{key.replace('_', ' ')}: ours LT {t5[key]['adsmc'][0]}, CT {t5[key]['adsmc'][1]} against "
            f"LT {pv[key]['adsmc'][0]}, CT {pv[key]['adsmc'][1]}" for key in t5]
    w("* **ADSMC, the qualitative verdicts of Table 5**: " + "; ".join(rows) + ".")
    w("")


def _explanations(w: Any, results: Mapping[str, Any], big: list, paper: Mapping) -> None:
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
            w(f"| {run} | {k} | {_fmt(ours)} | {_fmt(theirs)} | {ratio:.2f} |")
        w("")
    w("The evidence runs below change one factor at a time.")
    w("")
    # 1. sampling
    rows = []
    for traj in TRAJECTORIES:
        for v in VEHICLES:
            for c in CONTROLLERS:
                a, b = _get(results, "main", v, c, traj), _get(results, "h0005", v, c, traj)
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
            d1, d2 = _distance(m1, pr), _distance(m2, pr)
            closer += d2 < d1
            w(f"| {name} | {d1:.3f} | {d2:.3f} | {_fmt(m1['RMS_e'], 3)} → {_fmt(m2['RMS_e'], 3)} | "
              f"{_fmt(m1['MIAC_tau_u'], 4)} → {_fmt(m2['MIAC_tau_u'], 4)} |")
        w("")
        w(f"The finer step brings {closer} of {len(rows)} runs closer to the paper.")
        w("")
    # 2. initial heading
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
                a, b = _get(results, "main", v, c, traj), _get(results, "psi0", v, c, traj)
                pr = paper.get((v, c, traj))
                if not (a and b and pr):
                    continue
                d1, d2 = _distance(a["metrics"], pr), _distance(b["metrics"], pr)
                per_ctrl[c].append((d1, d2))
                w(f"| {VEHICLE_TITLES[v]} {traj} {TITLES[c]} | {d1:.3f} | {d2:.3f} | "
                  f"{_fmt(a['metrics']['RMS_e'], 3)} → {_fmt(b['metrics']['RMS_e'], 3)} | "
                  f"{_fmt(a['metrics']['MIAC_tau_u'], 4)} → {_fmt(b['metrics']['MIAC_tau_u'], 4)} | "
                  f"{_fmt(a['metrics']['MIAC_tau_r'], 4)} → {_fmt(b['metrics']['MIAC_tau_r'], 4)} |")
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
    # 3. delta sign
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
            r = _get(results, tag, v, "bsiqv", traj)
            if r:
                e, m = r["extra"], r["metrics"]
                w(f"| {VEHICLE_TITLES[v]} {traj}, {label} | {_fmt(e['late_mean_u'], 3)} | "
                  f"{_fmt(e['late_heading_offset'], 3)} | {_fmt(e['late_mean_position_error'], 3)} | "
                  f"{_fmt(m['RMS_e'], 3)} | {_fmt(m['MIAC_tau_u'], 4)} | {_fmt(m['MIAC_tau_r'], 4)} |")
    w("")
    w("ROPOS travels forward under the alternative reading (m23/δ < m22); C-Ranger cannot (24/0.05 = 480 > "
      "273.8, docs/design.md §4.4).")
    w("")
    # 4. windup
    rows = [(v, traj, _get(results, "main", v, "bsiqv", traj), _get(results, "antiwindup", v, "bsiqv", traj))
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
            w(f"| {name} | paper | " + " | ".join(_fmt(pr.get(k), 3) for k in INDICES[:5]) + " | – | – | – | – | – |")
            for label, r in (("as printed", a), ("anti_windup=1", b)):
                e = r["extra"]
                w(f"| {name} | {label} | " + " | ".join(_fmt(r["metrics"][k], 3) for k in INDICES[:5]) +
                  f" | {_fmt(e['late_mean_position_error'], 3)} | {_fmt(e['max_abs_S2'], 3)} | "
                  f"{_fmt(e.get('final_S1'), 3)} | {_fmt(e.get('final_w1_hat'), 3)} | "
                  f"{_fmt(e.get('final_w2_hat'), 3)} |")
        w("")
        w("The defaults stay as printed (the paper's law); the option is there for users who want a law that "
          "does not wind up.")
        w("")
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
