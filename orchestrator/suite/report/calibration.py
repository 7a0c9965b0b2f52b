"""The report's calibration sections: the start psi0 (one for all, its out-of-sample figures, the per-controller
sensitivity, the out-of-fit checks, the curves) and the travel direction per case and heading."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ...paper.data import paper_results
from ...paper.start import calibrated_psi0, paper_case_data
from ..calibration import (
    CASES,
    CRITERION,
    FIT_FACTOR,
    FLAT_MARGIN,
    HALF_WIDTH,
    WORST_WITHIN,
    Calibration,
    calibrate,
    energy_check,
    fit,
    fit_count,
    fixed_start,
    leave_one_case_out,
    paper_tracking_cases,
    tracking_allowed,
)
from ..cases import CONTROLLERS, TITLES, TRAJECTORIES, VEHICLE_TITLES, VEHICLES
from .common import run_of
from .table5 import agreement, table5_single_runs

Writer = Callable[[str], None]
TWIN_TITLES = {"cranger_sym": "C-Ranger twin", "ropos_c1_sym": "ROPOS Case 1 twin"}
#: the rows of the sensitivity table and the characters of the travel strips: every this many degrees
TABLE_STEP_DEG = 5
STRIP_STEP_DEG = 5


def deg(v: float) -> str:
    """An angle in rad as degrees, to 0.1 deg."""
    return f"{math.degrees(v):.1f}°"


def _picks(psi: tuple[float, ...]) -> str:
    return ", ".join(f"{math.degrees(p):.0f}" for p in psi)


def calibration_figure(cal: Calibration, fig_dir: Path) -> str:
    """``calibration.png``: D(ψ) of the three controllers together (thick) and of each alone, with the picks."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from ...results.stamp import save_figure

    t = cal.table
    h = np.degrees(t.headings)
    fig = Figure(figsize=(11, 4.6))
    ax = fig.add_subplot(1, 1, 1)
    for i, (law, f) in enumerate(cal.per_law.items()):
        ax.plot(h, f.curve, color=f"C{i}", lw=1.0, label=f"{TITLES[law]} alone (36 cells)")
        ax.plot(math.degrees(f.psi0), f.distance, "o", color=f"C{i}", ms=5,
                label=f"{TITLES[law]}'s own fit {deg(f.psi0)}")
    s = cal.shared
    ax.plot(h, s.curve, "k-", lw=2.2, label="all three together (108 cells)")
    ax.axvspan(math.degrees(s.psi0) - HALF_WIDTH, math.degrees(s.psi0) + HALF_WIDTH, color="k", alpha=0.12,
               label=f"the shared pick {deg(s.psi0)} ± {HALF_WIDTH:g}°")
    bad = ~tracking_allowed(t, t.laws)
    if bad.any():
        top = float(np.nanmax(np.concatenate([s.curve] + [f.curve for f in cal.per_law.values()])))
        ax.plot(h[bad], np.full(bad.sum(), top * 1.02), "|", color="C3", ms=6,
                label="a case the paper reports as tracking does not track")
    ax.axvline(45.0, color="grey", ls="--", lw=0.8, label="former default π/4")
    ax.set_xlabel("ψ0 [deg]")
    ax.set_ylabel("D = mean |log(ours / paper)|")
    ax.set_xlim(-180, 180)
    ax.set_xticks(range(-180, 181, 45))
    ax.grid(alpha=0.3)
    fig.subplots_adjust(left=0.07, right=0.70, bottom=0.12, top=0.95)
    ax.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    name = "calibration.png"
    save_figure(fig, fig_dir / name, (__name__, "orchestrator.suite.calibration"), dpi=90)
    return name


def _roughness(curve: tuple[float, ...]) -> float:
    d = np.asarray(curve, dtype=float)
    jumps = np.abs(np.diff(np.concatenate([d, d[:1]])))
    return float(np.nanmax(jumps)) if np.isfinite(jumps).any() else math.nan


def _row(w: Writer, name: str, psi: str, n_in: int | None, d_in: float | None, loco: Any, n_cells: int) -> None:
    ins = f"{n_in} ({d_in:.3f})" if n_in is not None and d_in is not None else "–"
    out = f"**{loco.n_fit}** ({loco.distance:.3f})" if loco is not None else "–"
    picks = _picks(loco.picks) if loco is not None and loco.picks else "–"
    w(f"| {name} | {psi} | {ins} | {out} | {picks} |")


def section_calibration(w: Writer, heading: Any, fig_dir: Path, source: str,
                        results: Mapping[str, Any] | None = None) -> Calibration | None:
    """## The start heading: criterion, the shared pick with its out-of-sample figures, sensitivity, checks."""
    w("## The initial heading ψ0: calibrated, because the paper does not state it")
    w("")
    if heading is None:
        w(f"The heading study is missing ({source}); the calibration cannot be shown.")
        w("")
        return None
    cal = calibrate(heading.to_dict("records"))
    t, s = cal.table, cal.shared
    laws = t.laws
    n_h = len(t.headings)
    step = 360 / n_h
    tracked = {law: paper_tracking_cases(law) for law in laws}
    named = "; ".join(f"{TITLES[law]}: " + ", ".join(f"{VEHICLE_TITLES[v]} {p}" for v, p in cases)
                      for law, cases in tracked.items() if cases) or "none"
    w("The paper gives the start only as \"p_d0 = [0.7, 0.7]\" (read as the vehicle's position, at rest; "
      "docs/design.md A14) and no heading, and its experiments share one start state. The heading decides several "
      f"of the largest gaps, so ψ0 is calibrated from `campaigns/heading.toml` ({len(heading)} runs: {n_h} headings "
      f"over [−180°, 180°) in steps of {step:.3g}° × the 18 paper cases and BS-IQV's twins; results in `{source}`). "
      f"Criterion: {CRITERION}. The cases the paper reports as tracking: {named}. In a formula, with "
      "r_{k,i}(ψ) = ours / paper for case k and index i and C the cells fitted,")
    w("")
    w(f"    D_C(ψ) = mean over C of |log r_{{k,i}}(ψ)|,   ψ0 = argmin over ψ of max over |ψ' − ψ| ≤ {HALF_WIDTH:g}° "
      "of D_C(ψ'), where every case reported as tracking tracks.")
    w("")
    w("A cell *fits* when ours / paper is within ×" f"{FIT_FACTOR:g} either way. Every controller starts at (0.7, 0.7, "
      f"ψ0) at rest: `iqv-cosim` with no `--x0`, `iqv-paper` and the campaigns whose base gives no x0; `--x0` "
      "overrides; a third-party controller starts at the former default (0.7, 0.7, π/4). The committed value lives in "
      "`orchestrator/paper/data/paper_case.json`; `iqv-paper calibrate DIR` writes `DIR/paper_case.json` from a "
      "heading study and `--paper-case FILE` starts the runs of any command from such a file.")
    w("")
    pi4 = {law: math.pi / 4 for law in laws}
    d_pi4, n_pi4, n_all = fixed_start(t, [list(laws)], pi4)
    loco = leave_one_case_out(t, [list(laws)])
    loco_train = leave_one_case_out(t, [list(laws)], constraint="train")
    per = cal.per_law
    per_loco = leave_one_case_out(t, [[law] for law in laws])
    arg = {law: fit(t, [law], "argmin") for law in laws}
    arg_loco = leave_one_case_out(t, [[law] for law in laws], "argmin")
    arg_shared = fit(t, list(laws), "argmin")
    arg_shared_loco = leave_one_case_out(t, [list(laws)], "argmin")
    w(f"**Headline (out of sample): one ψ0 = {deg(s.psi0)} for all three controllers fits {loco.n_fit} of "
      f"{loco.n_cells} cells left out of its fit** (leave-one-case-out: each of the six vehicle × path cases fitted "
      f"on the other five, for all three controllers, then scored; mean |log r| {loco.distance:.3f}); in sample it "
      f"fits {s.n_fit} of {s.n_cells} (D = {s.distance:.3f}). Without any fit (ψ0 = π/4 for all) {n_pi4} of "
      f"{n_all} fit (D = {d_pi4:.3f}).")
    w("")
    w("| calibration | ψ0 | in sample: cells within ×1.5 of 108 (D) | leave-one-case-out: cells within ×1.5 of 108 "
      "(mean \\|log r\\|) | ψ0 of the six folds [deg] |")
    w("|---|---|---|---|---|")
    _row(w, "**one ψ0 for all, plateau criterion (the default)**", deg(s.psi0), s.n_fit, s.distance, loco, 108)
    _row(w, "the same, tracking constraint from the five training cases only", deg(s.psi0), None, None,
         loco_train, 108)
    _row(w, "one ψ0 for all, smallest D (argmin)", deg(arg_shared.psi0), arg_shared.n_fit, arg_shared.distance,
         arg_shared_loco, 108)
    _row(w, "one ψ0 per controller, plateau criterion (sensitivity)",
         " / ".join(f"{TITLES[law]} {deg(f.psi0)}" for law, f in per.items()),
         sum(f.n_fit for f in per.values()), float(np.mean([f.distance for f in per.values()])), per_loco, 108)
    _row(w, "one ψ0 per controller, smallest D (the previous pass's criterion)",
         " / ".join(f"{TITLES[law]} {deg(f.psi0)}" for law, f in arg.items()),
         sum(f.n_fit for f in arg.values()), float(np.mean([f.distance for f in arg.values()])), arg_loco, 108)
    w(f"| π/4 for all (no fit) | 45.0° | {n_pi4} ({d_pi4:.3f}) | {n_pi4} ({d_pi4:.3f}): nothing fitted | – |")
    w("")
    w(f"The per-controller folds are listed {', '.join(TITLES[law] for law in laws)} (six each, in the order "
      + ", ".join(f"{VEHICLE_TITLES[v]} {p}" for v, p in CASES) + "). The tracking constraint reads Table 5's "
      "P.Error, not the left-out Tables 2–4 cells; taking it from the training cases only shows what it is worth: "
      + ("it changes nothing." if loco_train.n_fit == loco.n_fit else
         f"{loco.n_fit - loco_train.n_fit} cells fewer, because a fold without the case that stops tracking next to "
         "the plateau picks a heading where it does."))
    w("")
    lo, hi = s.band
    width = (math.degrees(hi - lo) % 360) + step
    per_at = {law: fixed_start(t, [[law]], {law: s.psi0}) for law in laws}
    w(f"**How flat the pick is**: the worst D within ±{HALF_WIDTH:g}° of {deg(s.psi0)} is {s.window_max:.3f}, within "
      f"±{WORST_WITHIN:g}° {s.worst_near:.3f}; the headings around it with D ≤ D(ψ0) + {FLAT_MARGIN} span {deg(lo)} … "
      f"{deg(hi)} ({width:.3g}°). At the shared ψ0 per controller: "
      + "; ".join(f"{TITLES[law]} D = {d:.3f}, {n} of {m}" for law, (d, n, m) in per_at.items())
      + ". Each controller's own plateau (the sensitivity): "
      + "; ".join(f"{TITLES[law]} {deg(f.psi0)} (D = {f.distance:.3f}, {f.n_fit} of 36; worst within "
                  f"±{WORST_WITHIN:g}° {f.worst_near:.3f})" for law, f in per.items()) + ". How rough each curve is "
      f"(the largest change of D from one grid heading to the next): all three {_roughness(s.curve):.3f}; "
      + "; ".join(f"{TITLES[law]} {_roughness(f.curve):.3f}" for law, f in per.items())
      + " (an optimum no wider than that is noise).")
    w("")
    section_out_of_fit(w, cal, results, {"shared": s.psi0, "per": {law: f.psi0 for law, f in per.items()}})
    data = paper_case_data()
    used = {law: calibrated_psi0(law) for law in laws}
    stale = [law for law, psi0 in used.items() if psi0 is None or not math.isclose(psi0, s.psi0, abs_tol=1e-12)]
    if stale:
        w(f"**The calibration file in use disagrees with this study for {', '.join(stale)}** (it says "
          + ", ".join(f"{law} {data['psi0'].get(law, {}).get('psi0')}" for law in stale)
          + "): the runs of this report used the file; write it with `iqv-paper calibrate` and regenerate.")
    else:
        w("The calibration file in use holds exactly this ψ0 for every controller (checked when this report was "
          "written).")
    w("")
    name = calibration_figure(cal, fig_dir)
    w(f"![{name}](figures/{name})")
    w("")
    w(f"Sensitivity table (D at every {TABLE_STEP_DEG}° of the grid; **bold**: the shared pick's row and each "
      "controller's own pick):")
    w("")
    w("| ψ0 | D all three | cells within ×1.5 (of 108) | " + " | ".join(f"D {TITLES[law]}" for law in laws) + " |")
    w("|---|---|---|" + "---|" * len(laws))
    hdeg = np.degrees(t.headings)
    marks = {t.index_of(s.psi0)} | {t.index_of(f.psi0) for f in per.values()}
    for i, hd in enumerate(hdeg):
        if i not in marks and not math.isclose(hd % TABLE_STEP_DEG, 0.0, abs_tol=1e-6) and \
                not math.isclose(hd % TABLE_STEP_DEG, TABLE_STEP_DEG, abs_tol=1e-6):
            continue

        def cell(d: float, bold: bool) -> str:
            text = f"{d:.3f}" if math.isfinite(d) else "–"
            return f"**{text}**" if bold else text

        n = fit_count(t, list(laws), i)[0]
        w(f"| {hd:.0f}° | {cell(s.curve[i], i == t.index_of(s.psi0))} | {n} | "
          + " | ".join(cell(per[law].curve[i], i == t.index_of(per[law].psi0)) for law in laws) + " |")
    w("")
    return cal


def section_out_of_fit(w: Writer, cal: Calibration, results: Mapping[str, Any] | None,
                       starts: Mapping[str, Any]) -> None:
    """The checks no fit uses: the Section 6 mean kinetic energies and Table 5, at each start."""
    t = cal.table
    w("**Out of fit** (no calibration uses these):")
    w("")
    if "bsiqv" in t.laws:
        rows = [("one ψ0 for all (default)", starts["shared"]), ("BS-IQV's own fit", starts["per"]["bsiqv"]),
                ("π/4", math.pi / 4)]
        checks = [(name, psi, energy_check(t, "bsiqv", psi)) for name, psi in rows]
        med = checks[0][2].median
        w(f"* *Section 6 mean kinetic energies* (BS-IQV's K, K1, K2, K3 in its six cases, {checks[0][2].n_cells} cells "
          f"with a paper value; D_K = their mean |log r|, median over the {len(t.headings)} headings {med:.3f}): "
          + "; ".join(f"{name} ({deg(psi)}) D_K = {c.distance:.3f}, {c.n_fit} of {c.n_cells} within ×1.5, smaller "
                      f"than at {100 * (1 - c.share_below):.0f} % of the headings" for name, psi, c in checks) + ".")
    if results is not None and run_of(results, "main", "cranger", "bsiqv", "linear") is not None:
        pv = paper_results()["table5_verdicts"]
        parts = []
        for name, main, sym in (("one ψ0 for all (default)", "main", "sym"), ("per controller", "perlaw", "sym_perlaw"),
                                ("π/4", "pi4", "sym_pi4")):
            if run_of(results, main, "cranger", "bsiqv", "linear") is None:
                continue
            single = table5_single_runs(results, main, sym)
            same, total = agreement(single, pv)
            by = sum(a == b for a, b in zip(single["CIV"]["bsiqv"], pv["CIV"]["bsiqv"]))
            parts.append(f"{name} {same} of {total} ({by} of them by construction)")
        w("* *Table 5* with the single-run criteria (MCSR from one symmetric twin; the full Table 5 with the maps and "
          "the spread is below): " + "; ".join(parts) + ". *By construction*: BS-IQV is the CIV reference, so its two "
          "CIV verdicts are `+` whatever the runs do, and so are the paper's.")
    w("")


def _char(u: float, off: float) -> str:
    if not (math.isfinite(u) and math.isfinite(off)):
        return "·"
    if u < 0 and off > math.pi / 2:
        return "S"
    if u > 0 and off < math.pi / 2:
        return "B"
    return "x"


def section_travel(w: Writer, heading: Any) -> None:
    """## Stern-first or bow-first, for every case and heading of the heading study."""
    if heading is None:
        return
    w("## Stern-first or bow-first, for every case and start heading")
    w("")
    n_h = heading["x0.psi"].nunique()
    every = max(1, int(round(STRIP_STEP_DEG * n_h / 360)))
    w("From the heading study, over the last 25 % of each run: ū = mean surge speed, θ = mean |ψ − ψ_d| (the "
      "heading's offset from the path tangent). **S** = stern-first (ū < 0 and θ > 90°), **B** = bow-first (ū > 0 "
      "and θ < 90°), **x** = neither (the two signs disagree: a vehicle that circles or crabs), · = the run "
      f"failed. The counts are over all {n_h} headings; the strip has one character per heading from −180° in "
      f"steps of {360 * every / n_h:.4g}°.")
    w("")
    w("| case | at the calibrated ψ0: ū [m/s], θ | stern-first headings | θ min … max | per heading (−180° → 180°) |")
    w("|---|---|---|---|---|")
    rows = heading.to_dict("records")
    pairs = [(v, c) for v in VEHICLES for c in CONTROLLERS] + [(v, "bsiqv") for v in TWIN_TITLES]
    for traj in TRAJECTORIES:
        for v, c in pairs:
            sel = sorted((r for r in rows if r["plant"] == v and r["controller"] == c and r["trajectory"] == traj),
                         key=lambda r: r["x0.psi"])
            if not sel:
                continue
            ok = [r for r in sel if r["status"] == "ok"]
            chars = "".join(_char(r["late_mean_u"], r["late_heading_offset"]) if r["status"] == "ok" else "·"
                            for r in sel)
            strip = chars[::every]
            psi0 = calibrated_psi0(c)
            at = min(sel, key=lambda r: abs(math.remainder(r["x0.psi"] - psi0, 2 * math.pi))) if psi0 is not None \
                else None
            here = (f"{at['late_mean_u']:+.3f}, {math.degrees(at['late_heading_offset']):.0f}°"
                    if at is not None and at["status"] == "ok" else "–")
            offs = [math.degrees(r["late_heading_offset"]) for r in ok]
            title = VEHICLE_TITLES.get(v) or TWIN_TITLES[v]
            w(f"| {title} {traj} {TITLES[c]} | {here} | {chars.count('S')} of {len(sel)} | "
              f"{min(offs):.0f}° … {max(offs):.0f}° | `{strip}` |" if offs else
              f"| {title} {traj} {TITLES[c]} | {here} | – | – | `{strip}` |")
    w("")
