"""Running cases on Dask distributed: a LocalCluster of worker processes, or an existing scheduler.

* Default: a ``LocalCluster`` of ``workers`` processes (one per core), one thread each: a worker runs
  one case at a time on its warm FMU instances (:mod:`orchestrator.campaign.worker`).
* ``scheduler="tcp://HOST:8786"``: the same on an existing cluster (``dask scheduler`` + ``dask worker``
  processes, dask-jobqueue on SLURM/PBS, the Dask Kubernetes operator).  The workers need this package
  and the FMU files at the same paths (a shared file system or the same image).
* The FMU engine sends one case per task; the in-process engine batches cases (``batch``; default so
  that each task runs for a second or more and scheduling stays a small share of the time).
* Faults: a failing case comes back as a row with its reason.  A worker that dies (segfault, kill -9)
  loses its running task: the client submits it once more (on a live worker), and a second death marks
  its case(s) failed with reason ``worker-died``.  On our own LocalCluster the scheduler is told not to
  retry by itself (``allowed-failures = 0``) so that "once" holds; on an existing cluster set the same for
  its scheduler (``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=0``), otherwise its own retries come
  first.  The client keeps only one task per worker thread in flight, so no worker holds a queued case
  that its death would take with it.
* SIGINT/SIGTERM (:func:`orchestrator.interrupt.deferred_signals`): no new case starts, queued tasks are
  cancelled, the cluster is closed (its worker processes end) and every finished case is kept.
* Scratch files: our LocalCluster's workers keep Dask's local directory and their temporary files (the
  extracted FMUs, ``iqv_fmu_*``) in one temporary folder of ours (:class:`ScratchCluster`), removed
  when the cluster closes, after a signal too; nothing is left in the working directory or in TMPDIR.
"""

from __future__ import annotations

import collections
import dataclasses
import importlib.util
import logging
import os
import queue
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .. import interrupt
from .cases import CampaignCase
from .factors import CampaignError
from .progress import CampaignProgress
from .store import RowWriter

#: what a client waits for a scheduler before giving up [s]
CONNECT_TIMEOUT = 10
#: our LocalCluster's scheduler: no retries of its own (the client retries a lost case once) and no task
#: queued on a worker beyond the one it runs (a dying worker then loses only its current case)
CLUSTER_CONFIG = {"distributed.scheduler.allowed-failures": 0, "distributed.scheduler.worker-saturation": 1.0}
#: how often the driver re-reads the cluster's number of worker threads [s]
REFRESH_S = 5.0
#: the in-process engine aims at tasks of about this many cases (fewer when there are few cases)
INPROCESS_BATCH = 64


@dataclasses.dataclass
class EngineSettings:
    """How to run: engine, cluster, batching, progress."""

    engine: str = "fmu"
    workers: int | None = None          #: LocalCluster processes (default: the number of cores)
    scheduler: str | None = None        #: address of an existing scheduler
    batch: int | None = None            #: cases per task (default: 1 for fmu, see INPROCESS_BATCH)
    progress: bool = True
    log_every: int = 50


@dataclasses.dataclass
class EngineRun:
    """What a run of the engine did."""

    rows: list[dict[str, Any]]          #: the rows finished in this run (not those skipped)
    interrupted_by: int | None
    dashboard: str | None
    cluster: dict[str, Any]


def dashboard_available() -> bool:
    """Dask's dashboard needs bokeh."""
    return importlib.util.find_spec("bokeh") is not None


def _scratch_cluster(n: int) -> Any:
    """A :class:`distributed.LocalCluster` of ``n`` one-thread worker processes whose scratch files (Dask's
    local directory, the workers' TMPDIR) live in a temporary folder that :meth:`close` removes."""
    import dask
    from distributed import LocalCluster

    class ScratchCluster(LocalCluster):
        """LocalCluster + its scratch folder (``scratch``), removed after the workers have ended."""

        scratch = ""

        def close(self, *args: Any, **kwargs: Any) -> Any:
            try:
                return super().close(*args, **kwargs)
            finally:
                if self.scratch:
                    shutil.rmtree(self.scratch, ignore_errors=True)

    scratch = tempfile.mkdtemp(prefix="iqv_sweep_")
    try:
        with dask.config.set({**CLUSTER_CONFIG, "temporary-directory": scratch}):
            cluster = ScratchCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                     silence_logs=logging.ERROR, local_directory=scratch,
                                     env={"TMPDIR": scratch, "TEMP": scratch, "TMP": scratch})
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)
        raise
    cluster.scratch = scratch
    return cluster


def open_client(settings: EngineSettings) -> tuple[Any, Any]:
    """(client, cluster or None); one line if the scheduler cannot be reached or the setting is bad.

    Our own cluster is a :class:`ScratchCluster` (see the module docstring): close it when done.
    """
    from distributed import Client

    from .checks import check_workers

    if settings.scheduler:
        try:
            return Client(settings.scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise CampaignError(f"cannot reach the Dask scheduler at {settings.scheduler}: "
                                f"{' '.join(str(exc).split()) or type(exc).__name__}") from None
    check_workers(settings.workers, None)
    n = settings.workers if settings.workers is not None else (os.cpu_count() or 1)
    use_compiled_path()
    cluster = _scratch_cluster(n)
    try:
        return Client(cluster, set_as_default=False), cluster
    except BaseException:
        cluster.close()
        raise


def use_compiled_path() -> None:
    """Long-lived workers run the model math compiled (numba) when it is installed.

    The compiled path is opt-in per process (``IQV_NUMBA=1`` before our modules are imported, see
    :mod:`plant_fmu.compiled`): a worker pays numba's start (0.5-3 s) once and saves it back within a
    few runs.  Set here, before the LocalCluster spawns its workers, unless the user set ``IQV_NUMBA``
    (``IQV_NUMBA=0`` keeps the pure-Python path); the numbers are the same either way.  Workers of an
    existing cluster need ``IQV_NUMBA=1`` in their own environment.
    """
    if "IQV_NUMBA" not in os.environ and importlib.util.find_spec("numba") is not None:
        os.environ["IQV_NUMBA"] = "1"


def batches(cases: Sequence[CampaignCase], settings: EngineSettings, n_workers: int) -> list[list[CampaignCase]]:
    """Cases grouped into tasks."""
    size = settings.batch
    if size is None:
        size = 1 if settings.engine == "fmu" else max(1, min(INPROCESS_BATCH, len(cases) // max(1, 4 * n_workers)))
    return [list(cases[i:i + size]) for i in range(0, len(cases), size)]


def _task_function(engine: str) -> Callable[..., list[dict[str, Any]]]:
    if engine == "inprocess":
        from .inprocess_engine import run_inprocess_batch

        return run_inprocess_batch
    from .worker import run_fmu_batch

    return run_fmu_batch


def _died_rows(batch: Sequence[CampaignCase], exc: BaseException, attempts: int) -> list[dict[str, Any]]:
    from .worker import base_row

    rows = []
    for case in batch:
        row = base_row(case)
        row.update(status="failed", reason="worker-died", worker=None, pid=None, attempts=attempts,
                   error=f"the worker running this case died twice ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:200]})")
        rows.append(row)
    return rows


def _error_rows(batch: Sequence[CampaignCase], exc: BaseException) -> list[dict[str, Any]]:
    from .worker import base_row

    rows = []
    for case in batch:
        row = base_row(case)
        row.update(status="failed", reason="error", worker=None, pid=None,
                   error=f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}")
        rows.append(row)
    return rows


class _Driver:
    """Submits the batches, collects rows as they finish, resubmits once after a worker death.

    At most one task per worker thread is in flight (more are submitted as tasks finish; the
    count of threads is read again every :data:`REFRESH_S` seconds, so a cluster that grows is
    used): a worker never holds a queued task, so a dying worker loses only the case it runs.
    """

    def __init__(self, client: Any, fn: Callable[..., Any], out_root: str, writer: RowWriter,
                 progress: CampaignProgress, on_row: Callable[[dict[str, Any]], None] | None) -> None:
        self.client, self.fn, self.out_root = client, fn, out_root
        self.writer, self.progress, self.on_row = writer, progress, on_row
        self.done: queue.Queue[Any] = queue.Queue()
        self.live: dict[Any, tuple[list[CampaignCase], int]] = {}
        self.rows: list[dict[str, Any]] = []
        self.token = uuid.uuid4().hex[:8]  # task keys unique per run (a client may run a campaign twice)
        self.pending: collections.deque[tuple[list[CampaignCase], int]] = collections.deque()
        self.slots, self.refreshed = 1, 0.0

    def refresh_slots(self) -> None:
        """The cluster's worker threads (at least 1), re-read at most every REFRESH_S seconds."""
        now = time.monotonic()
        if now - self.refreshed > REFRESH_S:
            workers = self.client.scheduler_info(n_workers=-1)["workers"].values()
            self.slots = max(1, sum(int(w.get("nthreads", 1)) for w in workers))
            self.refreshed = now

    def fill(self) -> None:
        """Submit pending batches while there are free worker threads."""
        self.refresh_slots()
        while self.pending and len(self.live) < self.slots:
            self.submit(*self.pending.popleft())

    def submit(self, batch: list[CampaignCase], attempt: int) -> None:
        fut = self.client.submit(self.fn, batch, self.out_root, pure=False,
                                 key=f"iqv-{batch[0].key}-{len(batch)}-a{attempt}-{self.token}")
        self.live[fut] = (batch, attempt)
        fut.add_done_callback(self.done.put)

    def record(self, rows: list[dict[str, Any]], attempt: int) -> None:
        for row in rows:
            row.setdefault("attempts", attempt)
            self.writer.write(row)
            self.rows.append(row)
            self.progress.update(row["status"] == "ok")
            if self.on_row is not None:
                self.on_row(row)

    def collect(self, fut: Any) -> None:
        from distributed import KilledWorker

        batch, attempt = self.live.pop(fut)
        if fut.status == "finished":
            self.record(fut.result(), attempt)
            return
        if fut.status == "cancelled":
            return
        exc = fut.exception()
        if isinstance(exc, KilledWorker) and attempt < 2:
            self.progress.note(f"a worker died running case {batch[0].index}"
                               + (f" (+{len(batch) - 1} in its batch)" if len(batch) > 1 else "")
                               + "; submitting it again")
            self.pending.appendleft((batch, attempt + 1))
        elif isinstance(exc, KilledWorker):
            self.record(_died_rows(batch, exc, attempt), attempt)
        else:
            self.record(_error_rows(batch, exc), attempt)
        fut.release()

    def run(self, tasks: list[list[CampaignCase]]) -> int | None:
        self.pending.extend((batch, 1) for batch in tasks)
        self.fill()
        while self.live:
            if interrupt.PENDING:
                self.pending.clear()
                self.client.cancel(list(self.live))
                return interrupt.PENDING[0]
            try:
                fut = self.done.get(timeout=0.2)
            except queue.Empty:
                continue
            if fut in self.live:
                self.collect(fut)
            self.fill()
        return None


def run_cases(cases: Sequence[CampaignCase], out_dir: Path, settings: EngineSettings,
              total: int | None = None, on_row: Callable[[dict[str, Any]], None] | None = None,
              client: Any = None) -> EngineRun:
    """Run ``cases`` (those not yet finished) and append their rows to ``out_dir/cases.jsonl``.

    ``client``: an existing ``distributed.Client`` to use instead of ``settings.scheduler`` / a
    LocalCluster (it is left open).  ``total``: the campaign's size for the progress line.
    """
    own = client is None
    cluster = None
    if own:
        client, cluster = open_client(settings)
    progress = CampaignProgress(total or len(cases), (total or len(cases)) - len(cases), settings.progress,
                                settings.log_every)
    writer = RowWriter(out_dir)
    info: dict[str, Any] = {}
    try:
        from .worker import WarmWorkers

        client.register_plugin(WarmWorkers())
        n_workers = len(client.scheduler_info(n_workers=-1)["workers"]) or 1
        dashboard = client.dashboard_link if (cluster is None or dashboard_available()) else None
        info = {"scheduler": client.scheduler.address, "workers": n_workers,
                "local_cluster": cluster is not None, "engine": settings.engine}
        if settings.progress:
            progress.note(f"{len(cases)} case(s) to run on {n_workers} worker(s) ({settings.engine} engine); "
                          + (f"dashboard: {dashboard}" if dashboard else
                             "dashboard: not available (pip install bokeh for Dask's dashboard)"))
        driver = _Driver(client, _task_function(settings.engine), str(Path(out_dir).resolve()), writer, progress,
                         on_row)
        with interrupt.deferred_signals():
            signum = driver.run(batches(cases, settings, n_workers)) if cases else None
        return EngineRun(driver.rows, signum, dashboard, info)
    finally:
        progress.close()
        writer.close()
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
