"""The shipped robustness studies (``campaigns/*.toml``) summarised into ``docs/robustness/report.md``.

Run: ``python -m orchestrator.campaign.studies docs/robustness`` after running the three campaigns into
``docs/robustness/heading``, ``docs/robustness/com_shift`` and ``docs/robustness/model_error``.  Every
number is read from the campaigns' ``results.parquet`` (read them back with
:func:`orchestrator.campaign.read_table`); the paper's numbers from ``orchestrator/data/paper_results.json``.

"Acceptable" is the paper report's P.Error criterion: the mean position error ‖η1 − η1d‖ over the last
25 % of the horizon below 0.10 m (:data:`orchestrator.report_table5.SETTLED_POSITION_ERROR`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..paper_cases import INDICES, VEHICLE_TITLES
from ..paper_data import paper_row
from ..report_table5 import SETTLED_POSITION_ERROR
from .store import read_manifest, read_table

Writer = Callable[[str], None]
TITLES = {"bsiqv": "BS-IQV", "adsmc": "ADSMC", "gismc": "GISMC"}
VEHICLES = {**VEHICLE_TITLES, "cranger_sym": "C-Ranger twin (m13 = m23 = 0)", "ropos_c1_sym": "ROPOS Case 1 twin"}


def paper_distance(row: Any) -> float:
    """Mean |log(ours / paper)| over the six indices of Tables 2-4 (NaN when the case is not the paper's)."""
    pr = paper_row(row["plant"], row["controller"], row["trajectory"])
    if pr is None or row["status"] != "ok":
        return math.nan
    vals = [abs(math.log(row[k] / pr[k])) for k in INDICES if pr.get(k) and row.get(k) and row[k] > 0]
    return float(np.mean(vals)) if vals else math.nan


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
    """Study 1: distance to the paper and tracking quality against the initial heading."""
    t = read_table(out / "heading")
    t["distance"] = [paper_distance(r) for r in t.to_dict("records")]
    t["acceptable"] = acceptable(t)
    w("## 1. Initial heading ψ0 (`campaigns/heading.toml`)")
    w("")
    w(f"{len(t)} runs ({int((t['status'] == 'ok').sum())} completed): 16 headings ψ0 ∈ [−π, π) in steps of π/8, "
      "x0 = (0.7, 0.7, ψ0) at rest, for the 18 paper cases and BS-IQV on the symmetric twins. Distance = mean "
      "|log(ours/paper)| over the six indices of Tables 2–4 (0 = identical). Our default ψ0 = π/4.")
    w("")
    w("| vehicle | path | controller | distance at π/4 | best ψ0 | distance there | RMS_e at π/4 | RMS_e min … max "
      "over ψ0 | acceptable headings |")
    w("|---|---|---|---|---|---|---|---|---|")
    default = math.pi / 4
    for (plant, traj, ctrl), g in t.groupby(["plant", "trajectory", "controller"], sort=False):
        g = g.sort_values("x0.psi")
        at = g.iloc[int(np.argmin(np.abs(g["x0.psi"].to_numpy() - default)))]  # the row at pi/4
        best = g.loc[g["distance"].idxmin()] if g["distance"].notna().any() else None
        w(f"| {VEHICLES.get(plant, plant)} | {traj} | {TITLES.get(ctrl, ctrl)} | {_f(at['distance'])} | "
          f"{_angle(best['x0.psi']) if best is not None else '–'} | "
          f"{_f(best['distance']) if best is not None else '–'} | {_f(at['RMS_e'])} | "
          f"{_f(g['RMS_e'].min())} … {_f(g['RMS_e'].max())} | {int(g['acceptable'].sum())} of {len(g)} |")
    w("")
    paper_cases = t[t["distance"].notna()]
    per = paper_cases.groupby(["controller", "x0.psi"])["distance"].mean().reset_index()
    w("Per controller, the mean distance over its six paper cases for each heading; the best heading per "
      "controller is what a calibration of the unstated ψ0 would pick:")
    w("")
    w("| controller | best ψ0 | mean distance there | mean distance at π/4 | mean distance at 0 |")
    w("|---|---|---|---|---|")
    for ctrl, g in per.groupby("controller"):
        best = g.loc[g["distance"].idxmin()]
        w(f"| {TITLES.get(ctrl, ctrl)} | {_angle(best['x0.psi'])} | {_f(best['distance'])} | "
          f"{_f(_nearest(g, 'x0.psi', default, 'distance'))} | {_f(_nearest(g, 'x0.psi', 0.0, 'distance'))} |")
    w("")
    w("Maps: `heading/plots/RMS_e-<vehicle>-<path>.png` (RMS error against ψ0 per controller, the paper's "
      "value dashed, our default ψ0 dotted) and `MIAC_tau-…`.")
    w("")


def com_section(w: Writer, out: Path) -> None:
    """Study 2: the centre-of-mass shift maps, summarised per vehicle, path, controller and variant."""
    t = read_table(out / "com_shift")
    t["acceptable"] = acceptable(t)
    w("## 2. Centre-of-mass shift (`campaigns/com_shift.toml`)")
    w("")
    w(f"{len(t)} runs: the plant's m13 and m23 each scaled by 0, 0.5, …, 3 × nominal (7 × 7), the three "
      "controllers, both paths; *follows*: the controller's nominal m13, m23 follow the plant (it knows M); "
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
      f"model; the same draws for the 18 paper cases; engine: {read_manifest(out / 'model_error').get('engine')} "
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
    w("# Robustness of the three controllers: initial heading, centre-of-mass shift, model error")
    w("")
    w("Generated by `python -m orchestrator.campaign.studies docs/robustness` from the campaign tables in this "
      "folder (`<study>/results.parquet`, one row per run; `<study>/campaign.json` holds versions, FMU builds "
      "and the campaign file). Re-run a study with `iqv-sweep campaigns/<study>.toml --out docs/robustness/<study>`"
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
                          ("model_error", model_error_section)):
        if (out / name / "results.parquet").is_file():
            section(w, out)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


if __name__ == "__main__":
    print(write(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/robustness")))
