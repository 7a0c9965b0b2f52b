"""The worker side: run cases on warm FMU instances and return one table row per case.

Each worker process keeps the :class:`~orchestrator.cosim.master.CoSimulation` of every distinct set of FMUs it
has met (at most :data:`MAX_WARM`, least recently used closed first) and runs each case on it: the next
run resets every instance (``fmi2Reset``), sets the case's parameters and initial state and
re-initialises (:func:`orchestrator.cosim.run.run_plan`).  No instance is made per case, so a long-lived
worker's memory stays bounded (PythonFMU adds a ``sys.path`` entry per instantiation).  A case that
fails drops its CoSimulation (closed, or left alone after ``fmi2Fatal``) and the next case of that set
loads a fresh one.

Shutdown: :class:`WarmWorkers` (a Dask worker plugin) frees every instance when the worker closes, and
a worker process that has loaded FMUs ends with ``os._exit`` at interpreter exit (PythonFMU binaries can
corrupt the heap during finalisation; see :func:`orchestrator.interrupt.exit_process`).
"""

from __future__ import annotations

import atexit
import collections
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from ..cosim.master import CoSimulation, RecorderLimitError, StopReason
from ..cosim.plan import Plan, plan_scenario
from ..errors import FmuError, IqvError, OutputError, PlanError, ScenarioError
from ..model.roles import ROLES
from ..results.metrics import late_window_statistics
from .cases import CampaignCase
from .store import OUTPUT_ERROR

#: CoSimulations kept per worker process (distinct FMU sets)
MAX_WARM = 8
_WARM: collections.OrderedDict[tuple[Any, ...], CoSimulation] = collections.OrderedDict()
_EXIT_HOOK: list[bool] = []


def worker_name() -> str:
    """The Dask worker's address, or ``local`` outside a worker."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


def _quiet_exit() -> None:
    close_warm()
    from ..interrupt import exit_process

    exit_process(0)


def _warm_key(plan: Plan) -> tuple[Any, ...]:
    return (tuple(str(plan.paths[r]) for r in ROLES), repr(sorted(plan.aliases.items())))


def warm_cosimulation(plan: Plan) -> CoSimulation:
    """The worker's CoSimulation for the plan's FMUs (made on first use)."""
    key = _warm_key(plan)
    cosim = _WARM.get(key)
    if cosim is not None:
        _WARM.move_to_end(key)
        return cosim
    if not _EXIT_HOOK:
        atexit.register(_quiet_exit)
        _EXIT_HOOK.append(True)
    while len(_WARM) >= MAX_WARM:
        _WARM.popitem(last=False)[1].close()
    cosim = plan.cosimulation()
    _WARM[key] = cosim
    return cosim


def drop_warm(plan: Plan) -> None:
    """Close and forget the plan's CoSimulation (after a failed case)."""
    cosim = _WARM.pop(_warm_key(plan), None)
    if cosim is not None:
        cosim.close()


def close_warm() -> None:
    """Free every warm instance of this process."""
    while _WARM:
        _WARM.popitem()[1].close()


def warm_count() -> int:
    """How many FMU instances this process holds (for the tests and the benchmark)."""
    return sum(len(c.fmus) for c in _WARM.values())


def base_row(case: CampaignCase) -> dict[str, Any]:
    """The columns every row has, before the run."""
    sc = case.scenario
    row: dict[str, Any] = {"key": case.key, "index": case.index, "label": case.label}
    row.update(case.factors)
    row.update({"plant": Path(sc["plant"]).stem, "controller": Path(sc["controller"]).stem,
                "trajectory": sc["trajectory"], "seed": case.seed, "draw": case.draw,
                "status": "failed", "reason": None, "error": None, "worker": worker_name(), "pid": os.getpid(),
                "compiled": compiled_path(), "loop": None})
    return row


def compiled_path() -> bool:
    """Whether this process runs the model math compiled (numba; :mod:`plant_fmu.compiled`)."""
    from plant_fmu import compiled

    return bool(compiled.ENABLED)


#: the reason of a case that ran out of memory
OUT_OF_MEMORY = "out-of-memory"


def failure_reason(exc: IqvError) -> str:
    """The reason of a case whose run raised ``exc`` once planned: step-limit (the recorder's memory cap),
    setup (a plan the master refuses, e.g. a step that does not divide the horizon), diverged (an FMU said
    so) or fmu-error.  A run that returns its result says why in ``stop_reason``."""
    if isinstance(exc, RecorderLimitError):
        return "step-limit"
    if isinstance(exc, (PlanError, ScenarioError)):
        return "setup"
    if isinstance(exc, FmuError) and exc.diverged:
        return StopReason.DIVERGED.value
    return StopReason.FMU_ERROR.value


def _numeric(metrics: dict[str, Any]) -> dict[str, float]:
    out = {}
    for k, v in metrics.items():
        if isinstance(v, bool) or k in ("complete", "error"):
            continue
        if isinstance(v, (int, float)):
            out[k] = float(v)
        elif v is None:
            out[k] = math.nan
    return out


def outcome_row(row: dict[str, Any], outcome: Any) -> dict[str, Any]:
    """Fill a row from a finished run: status, metrics, late-window statistics."""
    row.update(_numeric(outcome.metrics))
    data = outcome.data
    if len(data.get("time", ())) >= 2 and all(k in data for k in ("x", "y", "psi", "u", "x_d", "y_d", "xd_dot",
                                                                  "yd_dot")):
        row.update(late_window_statistics(data))
    row["step_s"] = outcome.result.wall_time
    row["loop"] = outcome.result.loop  # "compiled", or "python: <why>" (orchestrator.cosim.compiled_loop)
    if outcome.complete:
        row["status"] = "ok"
        if outcome.result.stop_reason is not StopReason.COMPLETED:  # e.g. an FMU ended the case itself
            row["reason"] = outcome.result.stop_reason.value
    else:
        row["error"] = outcome.result.error
        row["reason"] = outcome.result.stop_reason.value
    return row


def keep_outputs(case: CampaignCase, outcome: Any, out_root: str | None) -> None:
    """Write the case's run folder (as iqv-cosim does) under ``out_root/cases/<label>``."""
    if case.keep == "none" or out_root is None:
        return
    from ..cosim.outputs import RunFolder, write_outputs

    folder = RunFolder(Path(out_root) / "cases" / case.label, overwrite=True, inside=Path(out_root)).claim()
    outcome.out_dir = folder.path
    outcome.info["title"] = case.label
    try:
        write_outputs(outcome, folder, case.keep == "figures", ["iqv-sweep", "case", case.key])
    finally:
        folder.release()


#: the Dask event topic on which a worker announces that a case is stepping (its FMUs loaded, instantiated
#: and initialised); the client's case time limit counts from there (:mod:`orchestrator.campaign.engine`)
CASE_STARTED = "iqv-case-started"


def tell(case: CampaignCase, phase: str) -> None:
    """Tell the client that ``case`` is ``"loading"`` (its run begins: planning, the FMUs' reset or load) or
    ``"stepping"`` (nothing outside a Dask worker)."""
    try:
        from distributed import get_worker

        get_worker().log_event(CASE_STARTED, {"key": case.key, "phase": phase})
    except (ImportError, ValueError):
        pass


def announcer(case: CampaignCase) -> Callable[[float, float], None]:
    """A run's progress callback that tells the client, at its first call (the FMUs instantiated and
    initialised, the first step taken), that ``case`` is stepping (:func:`tell`)."""
    said: list[bool] = []

    def progress(t: float, t_final: float) -> None:
        if said:
            return
        said.append(True)
        tell(case, "stepping")
    return progress


def run_fmu_case(case: CampaignCase, out_root: str | None = None) -> dict[str, Any]:
    """Run one case through the FMUs on this worker's warm instances; never raises for a failed case."""
    from ..cosim.run import run_plan

    t0 = time.perf_counter()
    tell(case, "loading")
    row = base_row(case)
    plan = None
    try:
        plan = plan_scenario(case.to_scenario(), build_missing=False)
        cosim = warm_cosimulation(plan)
        row["instance_runs"] = cosim.runs  # runs these instances made before this case (0: fresh)
        outcome = run_plan(plan, cosim=cosim, progress=announcer(case))
        outcome_row(row, outcome)
        keep_outputs(case, outcome, out_root)
    except OutputError as exc:  # the case ran, its run folder could not be written: not a result (store.py)
        row.update(status="failed", reason=OUTPUT_ERROR, error=str(exc))
    except IqvError as exc:
        reason = "setup" if plan is None else failure_reason(exc)
        row.update(status="failed", reason=reason, error=str(exc))
    except MemoryError as exc:
        row.update(status="failed", reason=OUT_OF_MEMORY, error=f"MemoryError: {exc}")
    except (OSError, ValueError, ArithmeticError) as exc:  # e.g. a full disk while keeping outputs
        row.update(status="failed", reason="error", error=f"{type(exc).__name__}: {exc}")
    if row["status"] != "ok" and plan is not None:
        drop_warm(plan)
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_fmu_batch(cases: list[CampaignCase], out_root: str | None = None) -> list[dict[str, Any]]:
    """Several cases in one task, one after another on this worker's warm instances (the FMU engine's task function)."""
    return [run_fmu_case(c, out_root) for c in cases]


class WarmWorkers(WorkerPlugin):
    """Dask worker plugin: ignore SIGINT in the worker (the client stops the campaign) and free every
    FMU instance when the worker closes."""

    idempotent = True
    name = "iqv-warm-workers"

    def setup(self, worker: Any) -> None:
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    def teardown(self, worker: Any) -> None:
        close_warm()
