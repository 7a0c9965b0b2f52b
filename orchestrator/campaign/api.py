"""The Python API: :func:`run_campaign` (campaign -> results table).

Example::

    from orchestrator.campaign import Campaign, make_factor, run_campaign
    from orchestrator.scenario import Scenario

    camp = Campaign(base=Scenario(plant="cranger.fmu", controller="bsiqv.fmu", t_final=40.0),
                    factors=[make_factor("x0.psi", "-pi:pi:9"), make_factor("plant.m13", [0, 12, 24])])
    table = run_campaign(camp, "runs/heading", workers=2)      # a pandas DataFrame, one row per case
    print(table.groupby("plant.m13")["RMS_e"].max())
"""

from __future__ import annotations

import datetime
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .. import interrupt
from .cases import CampaignCase
from .engine import EngineSettings, run_cases
from .expand import expand
from .spec import Campaign, load_campaign
from .store import load_rows, prepare, table, write_manifest, write_table


class CampaignInterrupted(Exception):
    """Raised by :func:`run_campaign` after SIGINT/SIGTERM stopped it (the finished cases are kept)."""

    def __init__(self, signum: int, table: Any) -> None:
        super().__init__(f"campaign stopped by {interrupt.describe(signum)}; finished cases kept")
        self.signum = signum
        self.table = table


def _manifest(camp: Campaign | None, cases: Sequence[CampaignCase], settings: EngineSettings, started: str,
              wall: float, run: Any, frame: Any, extra: dict[str, Any] | None) -> dict[str, Any]:
    from ..outputs import versions

    vers = versions()
    from importlib.metadata import PackageNotFoundError, version

    for pkg in ("dask", "distributed", "pandas", "pyarrow"):
        try:
            vers[pkg] = version(pkg)
        except PackageNotFoundError:
            vers[pkg] = "not installed"
    from .expand import builds_of

    fmus: dict[str, str] = {}
    seen: set[tuple[str, ...]] = set()
    for c in cases:
        combo = tuple(c.scenario[r] for r in ("plant", "controller", "reference", "disturbance"))
        if combo not in seen:
            seen.add(combo)
            for role, ident in builds_of(c.to_scenario()).items():
                fmus.setdefault(c.scenario[role], ident)
    counts = frame["status"].value_counts().to_dict() if len(frame) else {}
    out = {"versions": vers, "started": started,
           "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "wall_time_s": wall, "n_cases": len(cases), "status_counts": counts,
           "ran_now": len(run.rows), "interrupted_by": run.interrupted_by, "cluster": run.cluster,
           "dashboard": run.dashboard, "engine": settings.engine, "fmu_builds": fmus}
    if camp is not None:
        out["campaign"] = {"name": camp.name, "description": camp.description, "design": camp.design,
                           "samples": camp.samples, "seed": camp.seed, "nominal_model": camp.nominal_model,
                           "factors": [_factor_doc(f) for f in camp.factors], "file": camp.source,
                           "base": dict(cases[0].scenario) if cases else None}
    out.update(extra or {})
    return out


def _factor_doc(f: Any) -> dict[str, Any]:
    return {"name": f.name, "kind": f.kind, "targets": list(f.targets),
            "levels": list(f.levels) if f.levels is not None else None,
            "distribution": str(f.distribution) if f.distribution else None}


def run_cases_to_table(cases: Sequence[CampaignCase], out_dir: str | Path, settings: EngineSettings,
                       camp: Campaign | None = None, retry_failed: bool = False,
                       on_row: Callable[[dict[str, Any]], None] | None = None, client: Any = None,
                       extra_manifest: dict[str, Any] | None = None) -> Any:
    """Run the cases not finished in ``out_dir`` yet, then write the table and the manifest; return the table."""
    out_dir = Path(out_dir)
    prepare(out_dir)
    if camp is not None and camp.source:
        (out_dir / "campaign.toml").write_text(camp.source)
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    done = load_rows(out_dir)
    keys = {c.key for c in cases}
    finished = {k for k, r in done.items() if k in keys and (r.get("status") == "ok" or not retry_failed)}
    todo = [c for c in cases if c.key not in finished]
    interrupt.clear()
    run = run_cases(todo, out_dir, settings, total=len(cases), on_row=on_row, client=client)
    rows = {k: r for k, r in done.items() if k in keys}
    rows.update({r["key"]: r for r in run.rows})
    frame = table(rows.values())
    if len(frame):
        write_table(frame, out_dir)
    write_manifest(out_dir, _manifest(camp, cases, settings, started, time.perf_counter() - t0, run, frame,
                                      extra_manifest))
    if run.interrupted_by is not None:
        raise CampaignInterrupted(run.interrupted_by, frame)
    return frame


def run_campaign(campaign: Campaign | str | Path, out_dir: str | Path, workers: int | None = None,
                 scheduler: str | None = None, engine: str | None = None, keep_timeseries: bool | None = None,
                 retry_failed: bool = False, progress: bool = True, batch: int | None = None,
                 client: Any = None, on_row: Callable[[dict[str, Any]], None] | None = None) -> Any:
    """Run a campaign (a :class:`Campaign` or a campaign file) into ``out_dir``; return the results table.

    Cases already finished in ``out_dir`` (same scenario, engine and FMU builds) are skipped; with
    ``retry_failed`` the failed ones run again.  ``workers``: LocalCluster processes (default: one per
    core); ``scheduler``: an existing cluster's address; ``client``: an existing ``distributed.Client``.
    ``engine``/``keep_timeseries`` override the campaign's.  Raises :class:`CampaignInterrupted` after
    SIGINT/SIGTERM and :class:`~orchestrator.campaign.factors.CampaignError` (one line) for a bad campaign.
    """
    import dataclasses

    camp = load_campaign(campaign) if isinstance(campaign, (str, Path)) else campaign
    changes = {k: v for k, v in (("engine", engine), ("keep_timeseries", keep_timeseries)) if v is not None}
    camp = dataclasses.replace(camp, **changes)
    cases = expand(camp)
    settings = EngineSettings(engine=camp.engine, workers=workers, scheduler=scheduler, batch=batch,
                              progress=progress)
    return run_cases_to_table(cases, out_dir, settings, camp, retry_failed, on_row, client)
