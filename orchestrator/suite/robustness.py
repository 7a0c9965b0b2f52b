"""The shipped robustness studies (``campaigns/*.toml``) summarised into ``docs/robustness/report.md``.

Run: ``python -m orchestrator.suite.robustness docs/robustness`` after running the three campaigns into
``docs/robustness/heading``, ``docs/robustness/com_shift`` and ``docs/robustness/model_error``.  Every
number is read from the campaigns' ``results.parquet`` (read them back with
:func:`orchestrator.campaign.read_table`); the paper's numbers from ``orchestrator/paper/data/paper_results.json``.

"Acceptable" is the paper report's P.Error criterion: the mean position error ‖η1 − η1d‖ over the last
25 % of the horizon below 0.10 m (:data:`orchestrator.suite.report.table5.SETTLED_POSITION_ERROR`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..campaign.store import read_manifest, read_table
from ..paper.data import paper_row
from .cases import VEHICLE_TITLES
from .report.table5 import SETTLED_POSITION_ERROR

Writer = Callable[[str], None]
TITLES = {"bsiqv": "BS-IQV", "adsmc": "ADSMC", "gismc": "GISMC"}
VEHICLES = {**VEHICLE_TITLES, "cranger_sym": "C-Ranger twin (m13 = m23 = 0)", "ropos_c1_sym": "ROPOS Case 1 twin"}


def paper_distance(row: Any) -> float:
    """Mean |log(ours / paper)| over the six indices of Tables 2-4 (NaN when the case is not the paper's)."""
    from .calibration import case_distance

    return case_distance(row)


def acceptable(frame: Any) -> Any:
    """Per row: the run completed and its late mean position error is below the P.Error threshold."""
    return (frame["status"] == "ok") & (frame["late_mean_position_error"] < SETTLED_POSITION_ERROR)


def _f(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.{digits}g}"


def _nearest(g: Any, column: str, value: float, metric: str) -> float:
    """``metric`` of the row of ``g`` whose ``column`` is nearest ``value``."""
    return g.iloc[int(np.argmin(np.abs(g[column].to_numpy() - value)))][metric]


def _cell(g: Any, a: float, b: float) -> float:
    """RMS_e of the (m13 x a, m23 x b) cell of a map."""
    return g[(g["m13_scale"] == a) & (g["m23_scale"] == b)]["RMS_e"].max()


def _angle(v: float) -> str:
    return f"{v / math.pi:+.3f}π"


def heading_section(w: Writer, out: Path) -> None:
    """Study 1: distance to the paper and tracking quality against the initial heading; the calibration."""
    from ..paper.start import calibrated_psi0
    from .calibration import at_heading, calibrate

    t = read_table(out / "heading")
    t["distance"] = [paper_distance(r) for r in t.to_dict("records")]
    t["acceptable"] = acceptable(t)
    n_h = t["x0.psi"].nunique()
    w("## 1. Initial heading ψ0 (`campaigns/heading.toml`)")
    w("")
    w(f"{len(t)} runs ({int((t['status'] == 'ok').sum())} completed): {n_h} headings ψ0 ∈ [−π, π) in steps of "
      f"{360 / n_h:.4g}°, x0 = (0.7, 0.7, ψ0) at rest, for the 18 paper cases and BS-IQV on the symmetric twins. "
      "Distance = mean |log(ours/paper)| over the six indices of Tables 2–4 (0 = identical). ψ0_c = the calibrated "
      "heading of the controller (orchestrator/paper/data/paper_case.json, computed from this study; the criterion "
      "is in orchestrator/suite/calibration.py and docs/paper/report.md).")
    w("")
    w("| vehicle | path | controller | distance at ψ0_c | distance at π/4 | best ψ0 of this case | distance there | "
      "RMS_e at ψ0_c | RMS_e min … max over ψ0 | acceptable headings |")
    w("|---|---|---|---|---|---|---|---|---|---|")
    for (plant, traj, ctrl), g in t.groupby(["plant", "trajectory", "controller"], sort=False):
        g = g.sort_values("x0.psi")
        psi_c = calibrated_psi0(ctrl)
        at = g.iloc[int(np.argmin(np.abs(np.angle(np.exp(1j * (g["x0.psi"].to_numpy() - (psi_c or 0.0)))))))]
        best = g.loc[g["distance"].idxmin()] if g["distance"].notna().any() else None
        w(f"| {VEHICLES.get(plant, plant)} | {traj} | {TITLES.get(ctrl, ctrl)} | {_f(at['distance'])} | "
          f"{_f(_nearest(g, 'x0.psi', math.pi / 4, 'distance'))} | "
          f"{_angle(best['x0.psi']) if best is not None else '–'} | "
          f"{_f(best['distance']) if best is not None else '–'} | {_f(at['RMS_e'])} | "
          f"{_f(g['RMS_e'].min())} … {_f(g['RMS_e'].max())} | {int(g['acceptable'].sum())} of {len(g)} |")
    w("")
    cal = calibrate(t.to_dict("records"))
    s = cal.shared
    w(f"The calibration (one ψ0 for all three controllers, the plateau criterion of "
      f"`orchestrator/suite/calibration.py`): ψ0 = {_angle(s.psi0)} ({math.degrees(s.psi0):.1f}°), D = "
      f"{_f(s.distance)} over the 108 cells, {s.n_fit} of them within ×1.5; worst D within ±5° {_f(s.window_max)}. "
      "Per controller, the mean distance D over its six paper cases at that start, and its own fit by the same "
      "criterion (the sensitivity; docs/paper/report.md has the out-of-sample figures):")
    w("")
    w("| controller | D at the shared ψ0 | its own ψ0 | D there | D at π/4 | D at 0 |")
    w("|---|---|---|---|---|---|")
    for ctrl, f in cal.per_law.items():
        w(f"| {TITLES.get(ctrl, ctrl)} | {_f(at_heading(cal.table, [ctrl], s.psi0)[0])} | {_angle(f.psi0)} "
          f"({math.degrees(f.psi0):.1f}°) | {_f(f.distance)} | {_f(at_heading(cal.table, [ctrl], math.pi / 4)[0])} | "
          f"{_f(at_heading(cal.table, [ctrl], 0.0)[0])} |")
    w("")
    w("Maps: `heading/plots/RMS_e-<vehicle>-<path>.png` (RMS error against ψ0 per controller, the paper's "
      "value dashed, each controller's calibrated ψ0 dotted) and `MIAC_tau-…`.")
    w("")


def windup_section(w: Writer, out: Path) -> None:
    """Study 4: BS-IQV with anti_windup off/on on every heading: how many starts fail (late ‖e‖ >= 0.1 m)."""
    t = read_table(out / "windup_heading")
    t["acceptable"] = acceptable(t)
    w("## 4. Windup or start: BS-IQV with anti_windup off / on × ψ0 (`campaigns/windup_heading.toml`)")
    w("")
    w(f"{len(t)} runs: the six paper cases of BS-IQV from {t['x0.psi'].nunique()} headings, the law as printed "
      "(`controller.anti_windup=0`, the default) and with the integrals and adaptive estimates frozen while an input "
      "is saturated (`=1`, ours).")
    w("")
    w("| vehicle | path | anti_windup | acceptable headings | median time τ_r at its limit [s] | median ŵ2c(T) |")
    w("|---|---|---|---|---|---|")
    for (plant, traj, aw), g in t.groupby(["plant", "trajectory", "controller.anti_windup"], sort=False):
        w(f"| {VEHICLES.get(plant, plant)} | {traj} | {aw:g} | {int(g['acceptable'].sum())} of {len(g)} | "
          f"{_f(g['time_in_saturation_r'].median())} | {_f(g['final_w2_hat'].median())} |")
    w("")


def com_section(w: Writer, out: Path) -> None:
    """Study 2: the centre-of-mass shift maps, summarised per vehicle, path, controller and variant."""
    t = read_table(out / "com_shift")
    t["acceptable"] = acceptable(t)
    w("## 2. Centre-of-mass shift (`campaigns/com_shift.toml`)")
    w("")
    w(f"{len(t)} runs: the plant's m13 and m23 each scaled by 0, 0.5, …, 3 × nominal (7 × 7), the three "
      "vehicles and controllers (from the calibrated ψ0), both paths; *follows*: the controller's nominal "
      "m13, m23 follow the plant (it knows M); "
      "*keeps*: the controller keeps the nominal values (it believes the nominal asymmetry).")
    w("")
    w("| vehicle | path | controller | nominal model | RMS_e at 1×1 | RMS_e at 0×0 | worst RMS_e (at m13×, m23×) | "
      "failed | acceptable cells |")
    w("|---|---|---|---|---|---|---|---|---|")
    for (plant, traj, ctrl, var), g in t.groupby(["plant", "trajectory", "controller", "nominal_model"], sort=False):
        ok = g[g["status"] == "ok"]
        worst = ok.loc[ok["RMS_e"].idxmax()] if len(ok) else None
        w(f"| {VEHICLES.get(plant, plant)} | {traj} | {TITLES.get(ctrl, ctrl)} | {var} | "
          f"{_f(_cell(g, 1.0, 1.0))} | {_f(_cell(g, 0.0, 0.0))} | "
          + (f"{_f(worst['RMS_e'])} ({worst['m13_scale']:g}, {worst['m23_scale']:g})" if worst is not None else "–")
          + f" | {int((g['status'] != 'ok').sum())} | {int(g['acceptable'].sum())} of {len(g)} |")
    w("")
    w("Maps: `com_shift/plots/RMS_e-<vehicle>-<path>-<variant>.png` and `MIAC_tau-…` (heatmaps per controller "
      "side by side, one colour scale; × = failed, ○ = did not settle within 0.1 m; dotted: the nominal vehicle).")
    w("")


def model_error_section(w: Writer, out: Path) -> None:
    """Study 3: the Monte-Carlo of nominal-model errors, distributions per controller and case."""
    t = read_table(out / "model_error")
    t["acceptable"] = acceptable(t)
    man = read_manifest(out / "model_error").get("campaign", {})
    w("## 3. Model error, Monte-Carlo (`campaigns/model_error.toml`)")
    w("")
    w(f"{len(t)} runs: {man.get('samples')} draws (seed {man.get('seed')}) of independent relative errors, "
      "uniform within ±0.2 (the paper's W), on every inertia and drag parameter of the controller's nominal "
      "model; the same draws for the 18 paper cases, from the calibrated ψ0; engine: "
      f"{read_manifest(out / 'model_error').get('engine')} "
      "(`--engine inprocess`, held to the FMU engine within 1e-9 by the tests).")
    w("")
    w("| vehicle | path | controller | RMS_e paper | RMS_e median | 5 % … 95 % | MIAC τ median | failed | "
      "acceptable |")
    w("|---|---|---|---|---|---|---|---|---|")
    for (plant, traj, ctrl), g in t.groupby(["plant", "trajectory", "controller"], sort=False):
        ok = g.loc[g["status"] == "ok", "RMS_e"]
        pr = paper_row(plant, ctrl, traj) or {}
        q = np.quantile(ok, [0.05, 0.5, 0.95]) if len(ok) else [math.nan] * 3
        w(f"| {VEHICLES.get(plant, plant)} | {traj} | {TITLES.get(ctrl, ctrl)} | {_f(pr.get('RMS_e'))} | {_f(q[1])} | "
          f"{_f(q[0])} … {_f(q[2])} | {_f(g.loc[g['status'] == 'ok', 'MIAC_tau'].median())} | "
          f"{int((g['status'] != 'ok').sum())} | {int(g['acceptable'].sum())} of {len(g)} |")
    w("")
    w("Distributions: `model_error/plots/RMS_e-<vehicle>-<path>.png` (ECDF per controller, the paper's value "
      "dashed) and `MIAC_tau-…`.")
    w("")


def write(out: Path) -> Path:
    """Write ``out/report.md`` from the three campaigns under ``out``."""
    lines: list[str] = []
    w = lines.append
    w("# Robustness of the three controllers: initial heading, centre-of-mass shift, model error, windup")
    w("")
    w("Generated by `python -m orchestrator.suite.robustness docs/robustness` from the campaign tables in this "
      "folder (`<study>/results.parquet`, one row per run; `<study>/campaign.json` holds versions, FMU builds "
      "and the campaign file). Re-run every study, the calibration and both reports with `iqv-paper --docs docs/paper "
      "--run-studies docs/robustness`, or one study with `iqv-sweep campaigns/<study>.toml --out "
      "docs/robustness/<study>`"
      " (finished cases are skipped). \"Acceptable\" = late mean position error below "
      f"{SETTLED_POSITION_ERROR} m (the paper report's P.Error criterion).")
    w("")
    w("Reading the results back (e.g. to calibrate ψ0 per controller or to rebuild Table 5 from the maps):")
    w("")
    w("```python")
    w("from orchestrator.campaign import read_table")
    w("t = read_table(\"docs/robustness/heading\")   # pandas DataFrame, one row per run")
    w("t[(t.controller == \"gismc\") & (t.status == \"ok\")].groupby(\"x0.psi\")[\"RMS_e\"].mean()")
    w("```")
    w("")
    w("Columns: the factors under their names (`x0.psi`, `m13_scale`, `nominal_model`, `error.m11`, …; `plant`, "
      "`controller` are FMU stems), every index of `metrics.json` (`MIA_xe` … `final_position_error`), the "
      "late-window statistics (`late_mean_position_error`, `late_mean_abs_ye`, `late_heading_offset`, …), `status` "
      "(ok/failed), `reason` (fmu-error, diverged, step-limit, setup, worker-died) and `error`, `seed`/`draw` "
      "(random designs), `worker`, `pid`, `attempts`, `instance_runs` (runs the worker's FMU instances made before "
      "this case), `wall_s` (the case on its worker) and `step_s` (the master's stepping), `key` (hash of the "
      "case's scenario, engine and FMU builds).")
    w("")
    for name, section in (("heading", heading_section), ("com_shift", com_section),
                          ("model_error", model_error_section), ("windup_heading", windup_section)):
        if (out / name / "results.parquet").is_file():
            section(w, out)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


if __name__ == "__main__":
    print(write(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/robustness")))
