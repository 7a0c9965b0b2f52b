"""Running cases on Dask distributed: a LocalCluster of worker processes, or an existing scheduler.

* Default: a ``LocalCluster`` of ``workers`` processes (one per core), one thread each: a worker runs
  one case at a time on its warm FMU instances (:mod:`orchestrator.campaign.worker`).
* ``scheduler="tcp://HOST:8786"``: the same on an existing cluster (``dask scheduler`` + ``dask worker``
  processes, dask-jobqueue on SLURM/PBS, the Dask Kubernetes operator).  The workers need this package;
  the campaign's FMU and mapping files travel with it (:mod:`orchestrator.campaign.shipping`: sent once per
  worker, checked by SHA-256, stored in the worker's local directory; ``ship_fmus``: ``auto`` ships unless
  the client's cluster is a LocalCluster, ``always``, ``never`` for workers that share the client's files).
* The FMU engine sends its first cases one per task, then as many per task as make a task of about
  :data:`FMU_TASK_S` seconds (from the cases finished so far, at most :data:`FMU_BATCH_MAX`, and never more
  than an even share of what is left per worker): a task's round trip through the scheduler (about 10 ms,
  during which the worker waits) is then a small share even of cases of a few milliseconds (native FMUs).
  ``batch`` fixes the number.  The in-process engine batches cases (``batch``; default so that each task
  runs for a second or more and scheduling stays a small share of the time).
* Faults: a failing case comes back as a row with its reason.  A worker that dies (segfault, kill -9)
  loses its running task: the client submits its cases once more, one per task (on live workers), and a
  second death marks that case failed with reason ``worker-died``.  On our own LocalCluster the scheduler is told not to
  retry by itself (``allowed-failures = 0``) so that "once" holds; on an existing cluster set the same for
  its scheduler (``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=0``), otherwise its own retries come
  first.  The client keeps only one task per worker thread in flight, so no worker holds a queued task
  that its death would take with it (a death costs at most the cases of its current task, about
  :data:`FMU_TASK_S` of work, which run again).
* SIGINT/SIGTERM (:func:`orchestrator.interrupt.deferred_signals`): no new case starts, queued tasks are
  cancelled, the cluster is closed (its worker processes end) and every finished case is kept; a signal
  while the cluster starts stops the campaign as soon as it stands.  A second signal kills our
  LocalCluster's worker processes and ends the process at once (the journal already holds every row).
* A hung case (an FMU spinning in C never returns): a case stepping longer than ``case_timeout`` seconds
  (:data:`~orchestrator.campaign.checks.DEFAULT_CASE_TIMEOUT`; counted from the worker's announcement
  that it is stepping, its FMUs initialised and its first step taken, or from its submission plus
  :data:`LOAD_ALLOWANCE` when none came) becomes a failed row with reason ``timeout``, and its worker
  process is killed (a process of our LocalCluster: its nanny starts a new one) or restarted through its
  nanny.  In a task of several FMU cases the running case is the one that said last that its run begins; the
  task is late ``case_timeout`` after that case said it is stepping (or ``case_timeout`` plus
  :data:`LOAD_ALLOWANCE` after it began, when it has not yet); a batch of several in-process cases (which say
  nothing) gets ``case_timeout`` per case from its submission.  A late batch is split and its cases run again
  one per task, never joined again, so that only the hung one times out.  Until the stopped worker has left
  the scheduler (at most :data:`STOPPING_WAIT_S`) no task is submitted: the scheduler could give it to that
  worker, and it would die with it.
* Under ``progress=False`` (``iqv-sweep -q``) Dask's own log lines (a worker died, a connection closed
  while the cluster stopped) are not printed: what they report is in the rows.
* Scratch files: our LocalCluster's workers keep Dask's local directory and their temporary files (the
  extracted FMUs, ``iqv_fmu_*``) in one temporary folder of ours (:class:`ScratchCluster`), removed
  when the cluster closes, after a signal too; nothing is left in the working directory or in TMPDIR.
"""

from __future__ import annotations

import collections
import contextlib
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
from typing import TYPE_CHECKING, Any

from .. import interrupt
from ..cosim.master import StopReason
from ..errors import OutputError
from .cases import CampaignCase
from .checks import DEFAULT_CASE_TIMEOUT
from .factors import CampaignError
from .progress import CampaignProgress
from .store import OUTPUT_ERROR, RowWriter

if TYPE_CHECKING:  # shipping imports distributed: loaded when a campaign runs, not when iqv-sweep starts
    from .shipping import Shipment

#: what a client waits for a scheduler before giving up [s]
CONNECT_TIMEOUT = 10
#: our LocalCluster's scheduler: no retries of its own (the client retries a lost case once) and no task
#: queued on a worker beyond the one it runs (a dying worker then loses only its current task)
CLUSTER_CONFIG = {"distributed.scheduler.allowed-failures": 0, "distributed.scheduler.worker-saturation": 1.0}
#: how often the driver re-reads the cluster's number of worker threads [s]
REFRESH_S = 5.0
#: the in-process engine aims at tasks of about this many cases (fewer when there are few cases)
INPROCESS_BATCH = 64
#: the FMU engine's tasks run about this long once cases have finished [s] (its cases per task follow from
#: their median time on the worker)
FMU_TASK_S = 0.25
#: the FMU engine's most cases per task
FMU_BATCH_MAX = 64
#: the cases whose times set the FMU engine's cases per task: the latest this many
FMU_BATCH_WINDOW = 16
#: how long the restart of a worker that runs a hung case may take [s]
RESTART_TIMEOUT = 30.0
#: how long no task is submitted while a stopped worker is still listed by the scheduler [s]
STOPPING_WAIT_S = 10.0
#: how long a case may take to load and initialise its FMUs and take its first step on a worker before its
#: time limit counts from its submission [s] (a fresh worker: 5-10 s here, numba compiling on a cold cache)
LOAD_ALLOWANCE = 120.0
#: the loggers that Dask (and the event loop under it) prints through
DASK_LOGGERS = ("distributed", "asyncio", "tornado")


@dataclasses.dataclass
class EngineSettings:
    """How to run: engine, cluster, batching, progress."""

    engine: str = "fmu"
    workers: int | None = None          #: LocalCluster processes (default: the number of cores)
    scheduler: str | None = None        #: address of an existing scheduler
    batch: int | None = None            #: cases per task (default: FMU_TASK_S for fmu, see INPROCESS_BATCH)
    progress: bool = True
    log_every: int = 50
    case_timeout: float | None = DEFAULT_CASE_TIMEOUT  #: wall-time limit of one case [s]; None: none
    ship_fmus: str = "auto"             #: send the FMU files to the workers: auto, always, never (shipping.py)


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


def _scratch_cluster(n: int, log_level: int = logging.ERROR) -> Any:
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
                                     silence_logs=log_level, local_directory=scratch,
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
        return _connect(settings.scheduler), None
    check_workers(settings.workers, None)
    n = settings.workers if settings.workers is not None else (os.cpu_count() or 1)
    use_compiled_path()
    _quiet_resource_tracker()
    cluster = _scratch_cluster(n, logging.ERROR if settings.progress else logging.CRITICAL)
    try:
        return Client(cluster, set_as_default=False), cluster
    except BaseException:
        cluster.close()
        raise


def _connect(address: str) -> Any:
    """A client of the scheduler at ``address``; one line if it cannot be reached or does not speak Dask.

    Something else listening there (an HTTP server, Dask's own dashboard port) answers Dask's handshake
    with bytes that Dask reads as a frame length of exabytes: that and every other failure of the
    handshake is the same one line, and Dask's log lines about it are not printed.
    """
    from distributed import Client

    saved = {name: logging.getLogger(name).level for name in DASK_LOGGERS}
    for name in DASK_LOGGERS:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    try:
        return Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except Exception as exc:  # noqa: BLE001  (OSError, TimeoutError, a MemoryError of a bogus frame, ...)
        what = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise CampaignError(f"cannot reach the Dask scheduler at {address}: {what} (is it the scheduler's address, "
                            "tcp://HOST:8786, and not e.g. its dashboard?)") from None
    finally:
        for name, level in saved.items():
            logging.getLogger(name).setLevel(level)


def quiet_dask_logs() -> None:
    """Print none of Dask's log lines in this process (``iqv-sweep -q``: the rows say what they say)."""
    for name in DASK_LOGGERS:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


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


def _timeout_rows(batch: Sequence[CampaignCase], limit: float, attempts: int) -> list[dict[str, Any]]:
    from .worker import base_row

    rows = []
    for case in batch:
        row = base_row(case)
        row.update(status="failed", reason=StopReason.TIMEOUT.value, worker=None, pid=None, attempts=attempts,
                   error=f"the case ran longer than the case time limit of {limit:g} s (--case-timeout); its "
                         "worker process was stopped")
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
    used): a worker never holds a queued task, so a dying worker loses only the task it runs.  With
    ``adaptive`` (the FMU engine without a fixed ``batch``) single cases are joined into tasks of about
    :data:`FMU_TASK_S` (:meth:`batch_size`).
    """

    def __init__(self, client: Any, fn: Callable[..., Any], out_root: str, writer: RowWriter,
                 progress: CampaignProgress, on_row: Callable[[dict[str, Any]], None] | None,
                 case_timeout: float | None = None, shipment: Shipment | None = None, adaptive: bool = False) -> None:
        self.client, self.fn, self.out_root = client, fn, out_root
        #: join single cases into tasks of about FMU_TASK_S (the FMU engine without a fixed ``batch``)
        self.adaptive = adaptive
        self.case_times: collections.deque[float] = collections.deque(maxlen=FMU_BATCH_WINDOW)
        self.shipment = shipment
        self.writer, self.progress, self.on_row = writer, progress, on_row
        self.case_timeout = case_timeout
        self.done: queue.Queue[Any] = queue.Queue()
        self.live: dict[Any, tuple[list[CampaignCase], int]] = {}
        self.started: dict[Any, float] = {}
        self.stepping: dict[str, float] = {}  # case key -> when its worker said it starts stepping (monotonic)
        self.loading: dict[str, float] = {}   # case key -> when its worker said its run begins (monotonic)
        #: the cases of a task that ran late: they run one per task from then on (never joined again)
        self.alone: set[str] = set()
        self.submitted = 0
        #: workers being stopped (a hung case's), until they leave the scheduler: address -> when to stop waiting
        self.stopping: dict[str, float] = {}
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
        """Submit pending batches while there are free worker threads (none while a stopped worker is still
        listed: the scheduler could give it the next task, which would die with it)."""
        if self.stopping and not self._stopped():
            return
        self.refresh_slots()
        while self.pending and len(self.live) < self.slots:
            batch, attempt = self.pending.popleft()
            if self.adaptive and attempt == 1 and len(batch) == 1 and batch[0].key not in self.alone:
                size = self.batch_size()
                while (len(batch) < size and self.pending and self.pending[0][1] == 1 and len(self.pending[0][0]) == 1
                       and self.pending[0][0][0].key not in self.alone):
                    batch = batch + self.pending.popleft()[0]
            self.submit(batch, attempt)

    def _stopped(self) -> bool:
        """Every worker being stopped has left the scheduler (or STOPPING_WAIT_S has passed)."""
        now = time.monotonic()
        listed = set(self.client.scheduler_info(n_workers=-1)["workers"])
        self.stopping = {w: t for w, t in self.stopping.items() if w in listed and now < t}
        return not self.stopping

    def batch_size(self) -> int:
        """Cases per task for the FMU engine: 1 until a case per worker thread has finished, then a task of about
        FMU_TASK_S from the latest cases' median time, at most FMU_BATCH_MAX and an even share of what is left."""
        if len(self.case_times) < min(self.slots, FMU_BATCH_WINDOW):
            return 1
        median = sorted(self.case_times)[(len(self.case_times) - 1) // 2]  # the lower one: a first case loads FMUs
        size = int(FMU_TASK_S / median) if median > 0 else FMU_BATCH_MAX
        share = -(-(len(self.pending) + 1) // self.slots)
        return max(1, min(size, FMU_BATCH_MAX, share))

    def submit(self, batch: list[CampaignCase], attempt: int) -> None:
        self.submitted += 1
        key = f"iqv-{batch[0].key}-{len(batch)}-a{attempt}-{self.token}-{self.submitted}"
        if self.shipment is None:
            fut = self.client.submit(self.fn, batch, self.out_root, pure=False, key=key)
        else:  # the worker runs the cases on its stored copies of the files
            from .shipping import run_shipped

            fut = self.client.submit(run_shipped, self.fn, batch, self.out_root, self.shipment.files_of(batch),
                                     pure=False, key=key)
        self.live[fut] = (batch, attempt)
        self.started[fut] = time.monotonic()
        fut.add_done_callback(self.done.put)

    def record(self, rows: list[dict[str, Any]], attempt: int) -> None:
        for row in rows:
            if row.get("reason") == OUTPUT_ERROR:  # the campaign's own files cannot be written: stop, unjournaled
                raise OutputError(row.get("error") or "cannot write the case's run folder")
            row.setdefault("attempts", attempt)
            if isinstance(row.get("wall_s"), float) and row.get("status") == "ok":
                self.case_times.append(row["wall_s"])
            self.writer.write(row)
            self.rows.append(row)
            self.progress.update(row["status"] == "ok")
            if self.on_row is not None:
                self.on_row(row)

    def collect(self, fut: Any) -> None:
        from distributed import KilledWorker

        batch, attempt = self.live.pop(fut)
        self.started.pop(fut, None)
        if fut.status == "finished":
            self.record(fut.result(), attempt)
            return
        if fut.status == "cancelled":
            return
        exc = fut.exception()
        if isinstance(exc, KilledWorker) and attempt < 2:
            self.progress.note(f"a worker died running case {batch[0].index}"
                               + (f" (+{len(batch) - 1} in its batch)" if len(batch) > 1 else "")
                               + ("; submitting them again, one per task" if len(batch) > 1
                                  else "; submitting it again"))
            # one per task: a second death then marks only the case that killed the worker
            self.pending.extendleft(([case], attempt + 1) for case in reversed(batch))
        elif isinstance(exc, KilledWorker):
            self.record(_died_rows(batch, exc, attempt), attempt)
        else:
            self.record(_error_rows(batch, exc), attempt)
        fut.release()

    def expire(self) -> None:
        """Stop the tasks that ran longer than ``case_timeout`` per case (see the module docstring)."""
        if self.case_timeout is None:
            return
        now = time.monotonic()
        late = [f for f, (batch, _) in self.live.items() if not f.done() and now > self._deadline(f, batch)]
        if not late:
            return
        where = self.client.processing()
        for fut in late:
            batch, attempt = self.live.pop(fut)
            self.started.pop(fut, None)
            if len(batch) > 1:  # which case hangs is not known: each runs again on its own (not joined again)
                self.alone.update(case.key for case in batch)
                self.pending.extendleft(([case], attempt) for case in reversed(batch))
            else:
                self.record(_timeout_rows(batch, self.case_timeout, attempt), attempt)
            workers = [w for w, keys in where.items() if fut.key in keys]
            fut.release()
            for worker in workers:  # the only way to stop a task that does not return: its worker process goes
                self.stop_worker(worker)
                self.stopping[worker] = time.monotonic() + STOPPING_WAIT_S
            self.refreshed = 0.0

    def stop_worker(self, address: str) -> None:
        """End a worker that runs a hung task: kill it when it is a process of ours (its nanny starts a new
        one), else restart it through its nanny."""
        import multiprocessing
        import signal

        ours = {c.pid for c in multiprocessing.active_children()}
        try:
            pid = self.client.run(os.getpid, workers=[address]).get(address)
        except Exception:  # noqa: BLE001  (a worker too busy to answer: restart it)
            pid = None
        if pid in ours:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
            return
        with contextlib.suppress(Exception):
            self.client.restart_workers([address], timeout=RESTART_TIMEOUT, raise_for_error=False)

    def _deadline(self, fut: Any, batch: list[CampaignCase]) -> float:
        """When the task is late.  The FMU engine's cases say when their run begins (``loading``) and when they
        step; the case that began last is the one running: ``case_timeout`` after it said it steps, or
        ``case_timeout`` plus LOAD_ALLOWANCE after it began (its FMUs may load again: after a failed case, for
        another set of FMUs).  With nothing said in this try: from the submission plus LOAD_ALLOWANCE for one
        case, ``case_timeout`` per case for a batch (the in-process engine's cases say nothing)."""
        assert self.case_timeout is not None
        started = self.started[fut]

        def said(times: dict[str, float], case: CampaignCase) -> float | None:
            t = times.get(case.key)
            return t if t is not None and t >= started else None  # (not an earlier try's)
        begun = [(t, i) for i, c in enumerate(batch) if (t := said(self.loading, c)) is not None]
        if begun:
            t_begun, i = max(begun)
            stepping = said(self.stepping, batch[i])
            if stepping is not None and stepping >= t_begun:
                return stepping + self.case_timeout
            return t_begun + self.case_timeout + LOAD_ALLOWANCE
        stepping_times = [t for c in batch if (t := said(self.stepping, c)) is not None]
        if stepping_times:
            return max(stepping_times) + self.case_timeout
        if len(batch) > 1:
            return started + self.case_timeout * len(batch)
        return started + self.case_timeout + LOAD_ALLOWANCE

    def on_start(self, event: tuple[float, Any]) -> None:
        """A worker's announcement that a case's run begins or that it starts stepping (called in the client's
        event loop)."""
        msg = event[1]
        if isinstance(msg, dict) and isinstance(msg.get("key"), str):
            (self.loading if msg.get("phase") == "loading" else self.stepping)[msg["key"]] = time.monotonic()

    def run(self, tasks: list[list[CampaignCase]]) -> int | None:
        from .worker import CASE_STARTED

        if self.case_timeout is not None:
            self.client.subscribe_topic(CASE_STARTED, self.on_start)
        try:
            return self._run(tasks)
        finally:
            if self.case_timeout is not None:
                with contextlib.suppress(Exception):
                    self.client.unsubscribe_topic(CASE_STARTED)

    def _run(self, tasks: list[list[CampaignCase]]) -> int | None:
        self.pending.extend((batch, 1) for batch in tasks)
        self.fill()
        while self.live or self.pending:
            if interrupt.PENDING:
                self.pending.clear()
                self.client.cancel(list(self.live))
                return interrupt.PENDING[0]
            try:
                fut = self.done.get(timeout=0.2)
            except queue.Empty:
                fut = None
            if fut is not None and fut in self.live:
                self.collect(fut)
            self.expire()
            self.fill()
        return None


def run_cases(cases: Sequence[CampaignCase], out_dir: Path, settings: EngineSettings,
              total: int | None = None, on_row: Callable[[dict[str, Any]], None] | None = None,
              client: Any = None) -> EngineRun:
    """Run ``cases`` (those not yet finished) and append their rows to ``out_dir/cases.jsonl``.

    ``client``: an existing ``distributed.Client`` to use instead of ``settings.scheduler`` / a
    LocalCluster (it is left open).  ``total``: the campaign's size for the progress line.  Signals
    are only recorded here (the cluster is never cut half-way through its start or its close); one that
    came before the cases start stops the run before the first is submitted.
    """
    own = client is None
    cluster = None
    progress = CampaignProgress(total or len(cases), (total or len(cases)) - len(cases), settings.progress,
                                settings.log_every)
    with interrupt.deferred_signals(), interrupt.recorded_only():
        writer = RowWriter(out_dir)  # a link planted for the journal is refused before a cluster starts
        try:
            if own:
                client, cluster = open_client(settings)
            with interrupt.escalation(_stop_workers(cluster)):
                return _run_on(client, cluster, cases, out_dir, settings, writer, progress, on_row)
        finally:
            try:
                progress.close()
                writer.close()
            finally:
                if own and client is not None:
                    with contextlib.suppress(Exception):
                        client.close()
                if cluster is not None:
                    cluster.close()


def _run_on(client: Any, cluster: Any, cases: Sequence[CampaignCase], out_dir: Path, settings: EngineSettings,
            writer: RowWriter, progress: CampaignProgress,
            on_row: Callable[[dict[str, Any]], None] | None) -> EngineRun:
    from .shipping import collect, ships
    from .worker import WarmWorkers

    info: dict[str, Any] = {}
    dashboard = None
    if interrupt.PENDING:  # while the cluster started
        return EngineRun([], interrupt.PENDING[0], dashboard, info)
    client.register_plugin(WarmWorkers())
    n_workers = len(client.scheduler_info(n_workers=-1)["workers"]) or 1
    dashboard = client.dashboard_link if (cluster is None or dashboard_available()) else None
    info = {"scheduler": client.scheduler.address, "workers": n_workers,
            "local_cluster": cluster is not None, "engine": settings.engine}
    if settings.progress:
        progress.note(f"{len(cases)} case(s) to run on {n_workers} worker(s) ({settings.engine} engine); "
                      + (f"dashboard: {dashboard}" if dashboard else
                         "dashboard: not available (pip install bokeh for Dask's dashboard)"))
    shipment = collect(cases) if cases and ships(client, settings.ship_fmus) else None
    try:
        if shipment is not None:
            shipment.send(client)
            info["fmus_sent"] = shipment.doc()
            for line in shipment.summary():
                progress.note(line)
            if any(c.keep != "none" for c in cases):
                progress.note(f"--keep-timeseries: the workers write the run folders under {Path(out_dir).resolve()}"
                              "/cases as their own file system sees it (the FMUs travel, the outputs do not)")
        driver = _Driver(client, _task_function(settings.engine), str(Path(out_dir).resolve()), writer, progress,
                         on_row, settings.case_timeout, shipment,
                         adaptive=settings.engine == "fmu" and settings.batch is None)
        signum = driver.run(batches(cases, settings, n_workers)) if cases else None
    finally:
        if shipment is not None:
            shipment.withdraw(client)
    return EngineRun(driver.rows, signum, dashboard, info)


def _stop_workers(cluster: Any) -> Callable[[int], str | None]:
    """The escalation of a second signal: kill our LocalCluster's worker processes, remove its scratch folder
    (the named semaphores they held are removed by multiprocessing's resource tracker, quietly:
    :func:`_quiet_resource_tracker`)."""
    def stop(signum: int) -> str | None:
        import multiprocessing

        for child in multiprocessing.active_children():
            with contextlib.suppress(Exception):
                child.kill()
        scratch = str(getattr(cluster, "scratch", "") or "")
        if scratch:
            shutil.rmtree(scratch, ignore_errors=True)
        return "the finished cases are in the journal (cases.jsonl); the worker processes were killed"
    return stop


def _quiet_resource_tracker() -> None:
    """Start multiprocessing's resource tracker (if it is not running) with its leak warnings off.

    It removes the named semaphores of processes that ended without removing them (worker processes
    killed by a second signal or a case timeout, a process that ends with ``os._exit``) and says so with a
    warning per kind, a few raw lines on stderr; the semaphores are removed either way.
    """
    from multiprocessing import resource_tracker

    old = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = ",".join(filter(None, [old, "ignore:resource_tracker:UserWarning"]))
    try:
        resource_tracker.ensure_running()
    except Exception:  # noqa: BLE001  (no tracker: nothing to quiet)
        pass
    finally:
        if old is None:
            os.environ.pop("PYTHONWARNINGS", None)
        else:
            os.environ["PYTHONWARNINGS"] = old
