"""Running the paper suite through the campaign engine and gathering ``results.json``.

The cases of :mod:`orchestrator.suite.cases` run as one campaign (warm workers: one process per
worker, not per case; :mod:`orchestrator.campaign`).  The main and twin runs keep their run folders
with the figure panels (``<out>/cases/<name>/``); for the main runs the report's comparison figures
need the path at 1 s resolution, read back from their ``timeseries.csv`` (written with ``repr``, so
the values are the run's doubles).  A failed case is reported in the results, never fatal.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..results.metrics import LATE_WINDOW_NAMES
from .cases import VEHICLE_TITLES, Case

#: columns of a campaign row that are not run metrics
BOOKKEEPING = ("index", "key", "label", "status", "reason", "error", "plant", "controller", "trajectory", "seed",
               "draw", "worker", "pid", "compiled", "loop", "attempts", "instance_runs", "wall_s", "step_s", "tag",
               "vehicle", "complete")


def _clean(v: Any) -> Any:
    return None if isinstance(v, float) and math.isnan(v) else v


def path_samples(run_dir: Path, h: float) -> dict[str, list[float]]:
    """x, y, x_d, y_d every 1 s (every round(1/h) rows) from a kept run folder (exact: Python's float parsing)."""
    import numpy as np

    path = run_dir / "timeseries.csv"
    header = path.open(encoding="utf-8").readline().strip().split(",")
    cols = {"x": "plant.x", "y": "plant.y", "x_d": "reference.x_d", "y_d": "reference.y_d"}
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=[header.index(c) for c in cols.values()], ndmin=2)
    k = max(1, int(round(1.0 / h)))
    return {n: data[::k, i].tolist() for i, n in enumerate(cols)}


def result_record(case: Case, row: dict[str, Any], out_root: Path, x0: Sequence[float] | None = None) -> dict[str, Any]:
    """The suite's record of one run (``results.json``: case, metrics, late-window evidence, the x0 used)."""
    ok = row.get("status") == "ok"
    error = row.get("error") if isinstance(row.get("error"), str) else None
    metrics: dict[str, Any] = {"complete": ok, "error": error}
    extra: dict[str, Any] = {}
    for k, v in row.items():
        if k in LATE_WINDOW_NAMES:
            extra[k] = _clean(v)
        elif k not in BOOKKEEPING and isinstance(v, (int, float)) and not isinstance(v, bool):
            metrics[k] = _clean(v)
    extra["wall_s"] = row.get("wall_s")
    if x0 is not None:
        extra["x0"] = [float(v) for v in x0]
    if case.tag == "main" and ok:
        extra["path"] = path_samples(out_root / "cases" / case.name, case.h)
    return {"case": dataclasses.asdict(case), "name": case.name, "complete": ok, "error": error,
            "metrics": metrics if "RMS_e" in metrics else {}, "extra": extra,
            "vehicle_title": VEHICLE_TITLES.get(case.vehicle, case.vehicle)}


def run_suite(cases: Sequence[Case], out_root: Path, jobs: int = 2, plots_for: Callable[[Case], bool] | None = None,
              progress: bool = True, scheduler: str | None = None, client: Any = None,
              keep_all: bool = False) -> dict[str, dict[str, Any]]:
    """Run ``cases`` on ``jobs`` warm worker processes (or ``scheduler``/``client``); return the records by name.

    ``plots_for(case)``: keep that run's folder with its figure panels; ``keep_all``: keep every run's
    folder (time series) too.  Earlier rows in ``out_root`` are discarded: the suite always runs afresh.
    """
    from ..campaign.api import run_cases_to_table
    from ..campaign.engine import EngineSettings
    from ..campaign.expand import explicit_cases
    from ..campaign.store import ROWS_FILE

    out_root = Path(out_root)
    out_root.mkdir(parents=True, exist_ok=True)
    (out_root / ROWS_FILE).unlink(missing_ok=True)
    plots_for = plots_for or (lambda c: False)

    def keep(c: Case) -> str:
        if plots_for(c):
            return "figures"
        return "timeseries" if keep_all or c.tag == "main" else "none"

    items = [(c.name, c.scenario(), {"tag": c.tag, "vehicle": c.vehicle}, keep(c)) for c in cases]
    camp_cases = explicit_cases(items, check=False)  # a failing case is reported, not fatal
    settings = EngineSettings(engine="fmu", workers=jobs, scheduler=scheduler, progress=progress, log_every=10)
    frame = run_cases_to_table(camp_cases, out_root, settings, client=client)
    rows = {r["label"]: r for r in frame.to_dict("records")}
    x0 = {c.label: c.scenario["x0"] for c in camp_cases}  # as the case ran (the paper's start when not given)
    return {c.name: result_record(c, rows[c.name], out_root, x0[c.name]) for c in cases}
