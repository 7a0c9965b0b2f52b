"""The Python API: :func:`run_campaign` (campaign -> results table).

Example::

    from orchestrator.campaign import Campaign, make_factor, run_campaign
    from orchestrator.model.scenario import Scenario

    camp = Campaign(base=Scenario(plant="cranger.fmu", controller="bsiqv.fmu", t_final=40.0),
                    factors=[make_factor("x0.psi", "-pi:pi:9"), make_factor("plant.m13", [0, 12, 24])])
    table = run_campaign(camp, "runs/heading", workers=2)      # a pandas DataFrame, one row per case
    print(table.groupby("plant.m13")["RMS_e"].max())
"""

from __future__ import annotations

import contextlib
import datetime
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .. import interrupt
from ..cosim.outputs import lock_folder, unlock_folder
from ..errors import IqvError
from ..safe_write import write_atomic
from .cases import CampaignCase
from .checks import DEFAULT_CASE_TIMEOUT
from .engine import EngineSettings, open_client, run_cases
from .expand import expand
from .factors import DEFAULT_MAX_CASES, CampaignError
from .folder import claim_folder, definition, factor_doc, mark_complete, mark_incomplete
from .spec import Campaign, load_campaign
from .store import ROWS_FILE, load_rows, prepare, table, write_manifest, write_table


class CampaignInterrupted(Exception):
    """Raised by :func:`run_campaign` after SIGINT/SIGTERM stopped it (the finished cases are kept)."""

    def __init__(self, signum: int, table: Any) -> None:
        super().__init__(f"campaign stopped by {interrupt.describe(signum)}; finished cases kept")
        self.signum = signum
        self.table = table


def _compiled(frame: Any) -> str | None:
    """What the rows say about numba on the workers: the version if any case ran compiled."""
    if not len(frame) or "compiled" not in frame.columns:
        return None
    from importlib.metadata import PackageNotFoundError, version

    n = int(frame["compiled"].fillna(False).astype(bool).sum())
    if n == 0:
        return "not used (the workers ran the pure-Python path)"
    try:
        v = version("numba")
    except PackageNotFoundError:
        v = "?"
    return f"{v} (the workers' compiled path, {n} of {len(frame)} case(s))"


def _loops(frame: Any) -> dict[str, int]:
    """How many cases stepped in each loop (the rows' ``loop``: ``compiled``, or ``python: <why>``)."""
    if not len(frame) or "loop" not in frame.columns:
        return {}
    return {str(k): int(v) for k, v in frame["loop"].dropna().value_counts().sort_index().items()}


def _manifest(camp: Campaign | None, cases: Sequence[CampaignCase], settings: EngineSettings, started: str,
              wall: float, run: Any, frame: Any, extra: dict[str, Any] | None) -> dict[str, Any]:
    """The manifest; ``run`` None: the one written when the campaign starts (``complete`` false)."""
    from ..cosim.outputs import versions

    vers = versions()
    from importlib.metadata import PackageNotFoundError, version

    for pkg in ("dask", "distributed", "pandas", "pyarrow"):
        try:
            vers[pkg] = version(pkg)
        except PackageNotFoundError:
            vers[pkg] = "not installed"
    numba = _compiled(frame)
    if numba is not None:
        vers["numba"] = numba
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
    keys = {c.key for c in cases}
    complete = run is not None and run.interrupted_by is None and len(frame) == len(keys)
    out = {"complete": complete, "versions": vers, "started": started,
           "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds") if run else None,
           "wall_time_s": wall, "n_cases": len(cases), "status_counts": counts,
           "ran_now": len(run.rows) if run else 0, "interrupted_by": run.interrupted_by if run else None,
           "cluster": run.cluster if run else None, "dashboard": run.dashboard if run else None,
           "engine": settings.engine, "fmu_builds": fmus, "loops": _loops(frame)}
    if camp is not None:
        out["campaign"] = {"name": camp.name, "description": camp.description, "design": camp.design,
                           "samples": camp.samples, "seed": camp.seed, "nominal_model": camp.nominal_model,
                           "factors": [factor_doc(f) for f in camp.factors], "file": camp.source,
                           "base": dict(cases[0].scenario) if cases else None}
        out["definition"] = definition(camp)
    out.update(extra or {})
    return out


def run_cases_to_table(cases: Sequence[CampaignCase], out_dir: str | Path, settings: EngineSettings,
                       camp: Campaign | None = None, retry_failed: bool = False,
                       on_row: Callable[[dict[str, Any]], None] | None = None, client: Any = None,
                       extra_manifest: dict[str, Any] | None = None, overwrite: bool = False) -> Any:
    """Run the cases not finished in ``out_dir`` yet, then write the table and the manifest; return the table.

    With ``camp`` the folder is claimed for it first (:func:`orchestrator.campaign.folder.claim_folder`:
    another campaign there is refused unless ``overwrite``).  ``out_dir/INCOMPLETE`` and ``complete:
    false`` in ``campaign.json`` mark the folder from the start until every case has a row.  An existing
    scheduler (``settings.scheduler``) is reached before the folder is touched; a folder this call made is
    removed again if it fails before any case has finished.
    """
    out_dir = Path(out_dir)
    if not interrupt.deferring():  # a library call: a signal handled before this call is history
        interrupt.clear()
    interrupt.raise_pending()      # a console script: one that came during the set-up stops it here
    if out_dir.exists() and not out_dir.is_dir():
        raise CampaignError(f"output folder {out_dir} is a file; choose another --out")
    opened = client is None and settings.scheduler is not None
    if opened:  # an unreachable scheduler is refused before the folder is claimed or made
        client, _ = open_client(settings)
    try:
        created = not out_dir.exists()
        prepare(out_dir)
        lock = lock_folder(out_dir)  # a second iqv-sweep into the same folder is refused (one line)
        try:
            return _run_locked(cases, out_dir, settings, camp, retry_failed, on_row, client, extra_manifest, overwrite)
        except BaseException:
            if created and _no_rows(out_dir):  # nothing ran: leave no folder behind that this run made
                shutil.rmtree(out_dir, ignore_errors=True)
            raise
        finally:
            unlock_folder(out_dir, lock)
    finally:
        if opened:
            client.close()


def _no_rows(out_dir: Path) -> bool:
    """No case has finished in ``out_dir`` (no rows file, or an empty one)."""
    rows = out_dir / ROWS_FILE
    try:
        return not rows.is_file() or rows.stat().st_size == 0
    except OSError:
        return False


def _run_locked(cases: Sequence[CampaignCase], out_dir: Path, settings: EngineSettings, camp: Campaign | None,
                retry_failed: bool, on_row: Callable[[dict[str, Any]], None] | None, client: Any,
                extra_manifest: dict[str, Any] | None, overwrite: bool) -> Any:
    interrupt.raise_pending()
    if camp is not None:
        claim_folder(out_dir, camp, overwrite)
    else:
        prepare(out_dir)
    if camp is not None and camp.source:
        write_atomic(out_dir, "campaign.toml", camp.source.encode("utf-8"))
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    done = load_rows(out_dir)
    keys = {c.key for c in cases}
    finished = {k for k, r in done.items() if k in keys and (r.get("status") == "ok" or not retry_failed)}
    todo = [c for c in cases if c.key not in finished]
    rows = {k: r for k, r in done.items() if k in keys}
    mark_incomplete(out_dir, "campaign in progress (or killed before it could say why)")
    write_manifest(out_dir, _manifest(camp, cases, settings, started, 0.0, None, table(rows.values()),
                                      extra_manifest))
    try:
        run = run_cases(todo, out_dir, settings, total=len(cases), on_row=on_row, client=client)
    except BaseException as exc:
        why = (f"stopped by {interrupt.describe(exc.signum)}" if isinstance(exc, interrupt.Interrupted) else
               f"stopped by an error before every case ran: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}")
        with contextlib.suppress(IqvError):  # a full disk: the journal says what finished
            mark_incomplete(out_dir, why)
        raise
    rows.update({r["key"]: r for r in run.rows})
    frame = table(rows.values())
    if len(frame):
        write_table(frame, out_dir)
    manifest = _manifest(camp, cases, settings, started, time.perf_counter() - t0, run, frame, extra_manifest)
    write_manifest(out_dir, manifest)
    if manifest["complete"]:
        mark_complete(out_dir)
    else:
        why = (f"stopped by {interrupt.describe(run.interrupted_by)}" if run.interrupted_by is not None
               else "stopped early")
        mark_incomplete(out_dir, f"{why} with {len(frame)} of {len(keys)} case(s) finished; run the same "
                                 "campaign into this folder again to go on")
    if run.interrupted_by is not None:
        raise CampaignInterrupted(run.interrupted_by, frame)
    return frame


def run_campaign(campaign: Campaign | str | Path, out_dir: str | Path, workers: int | None = None,
                 scheduler: str | None = None, engine: str | None = None, keep_timeseries: bool | None = None,
                 retry_failed: bool = False, progress: bool = False, batch: int | None = None,
                 client: Any = None, on_row: Callable[[dict[str, Any]], None] | None = None,
                 overwrite: bool = False, max_cases: int = DEFAULT_MAX_CASES,
                 case_timeout: float | None = DEFAULT_CASE_TIMEOUT, ship_fmus: str = "auto") -> Any:
    """Run a campaign (a :class:`Campaign` or a campaign file) into ``out_dir``; return the results table.

    Cases already finished in ``out_dir`` (same scenario, engine and FMU builds) are skipped.

    Parameters
    ----------
    campaign : Campaign, str or Path
        The campaign, or its file.
    out_dir : str or Path
        Where the table (``results.parquet``, ``results.csv``), ``campaign.json`` and ``cases.jsonl`` go.
    workers : int, optional
        LocalCluster processes (default: one per core); not used with ``client``.
    scheduler : str, optional
        An existing Dask cluster's address.
    engine : {"fmu", "inprocess"}, optional
        Overrides the campaign's.
    keep_timeseries : bool, optional
        Overrides the campaign's.
    retry_failed : bool, optional
        Run the cases that failed before again.
    progress : bool, optional
        A progress line on stderr (a library call is quiet by default).
    batch : int, optional
        Cases per task (default: the engine's).
    client : distributed.Client, optional
        An existing client to run on.
    on_row : callable, optional
        Called with each finished case's row.
    overwrite : bool, optional
        Replace another campaign found in ``out_dir`` (otherwise refused).
    max_cases : int, optional
        Refuse a larger campaign before any case is made.
    case_timeout : float or None, optional
        A case stepping longer than this [s] is stopped and becomes a failed row with reason ``timeout``
        (None: no limit; default :data:`~orchestrator.campaign.checks.DEFAULT_CASE_TIMEOUT`).
    ship_fmus : {"auto", "always", "never"}, optional
        Send the campaign's FMU, mapping and vehicle files to the workers (:mod:`orchestrator.campaign.shipping`);
        ``auto`` (default): unless the cluster is a LocalCluster; ``never``: the workers share the files.

    Returns
    -------
    pandas.DataFrame
        The results table (:func:`read_table`).

    Raises
    ------
    CampaignInterrupted
        After SIGINT/SIGTERM (the finished cases are kept).
    CampaignError
        One line, for a bad campaign.
    """
    import dataclasses

    from .checks import check_batch, check_case_timeout, check_workers
    from .shipping import check_ship_mode

    if client is None:
        check_workers(workers, scheduler)
    check_batch(batch)
    check_ship_mode(ship_fmus)
    camp = load_campaign(campaign, max_cases) if isinstance(campaign, (str, Path)) else campaign
    changes: dict[str, Any] = {k: v for k, v in (("engine", engine), ("keep_timeseries", keep_timeseries))
                               if v is not None}
    camp = dataclasses.replace(camp, **changes)
    cases = expand(camp, max_cases)
    settings = EngineSettings(engine=camp.engine, workers=workers, scheduler=scheduler, batch=batch,
                              progress=progress, ship_fmus=ship_fmus,
                              case_timeout=None if case_timeout is None else check_case_timeout(case_timeout))
    return run_cases_to_table(cases, out_dir, settings, camp, retry_failed, on_row, client, overwrite=overwrite)
