"""Run a scenario end to end (the library behind ``iqv-cosim``); the run folder is :mod:`orchestrator.cosim.outputs`.

A system file is run by :func:`orchestrator.systems.run.run_system`, on :func:`run_cosimulation`.
"""

from __future__ import annotations

import dataclasses
import datetime
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .. import interrupt
from ..model.context import RunContext
from ..model.scenario import Scenario
from ..model.stop import StopCondition
from ..results.metrics import tracking_metrics
from ..results.signals import has_vessel, signal_statistics
from ..results.summary import assess, event_warnings
from .master import CoSimulation, SimulationResult
from .outcome import RunOutcome
from .outputs import RunFolder, write_outputs
from .plan import Plan, plan_scenario

if TYPE_CHECKING:
    from ..results.plots import FigureOptions


def roles(cosim: CoSimulation) -> dict[str, str]:
    """Which component plays which part, recognised by our variable names (aliases applied)."""
    out: dict[str, str] = {}
    for name in cosim.fmus:
        outs, ins = set(cosim.our_names(name, "output")), set(cosim.our_names(name, "input"))
        if {"x", "y", "psi"} <= outs and {"tau_u", "tau_r"} <= ins:
            out.setdefault("plant", name)
        elif {"tau_u", "tau_r"} <= outs:
            out.setdefault("controller", name)
        elif {"x_d", "y_d"} <= outs:
            out.setdefault("reference", name)
        elif {"f_u", "f_v", "f_r"} <= outs:
            out.setdefault("disturbance", name)
    return out


def plant_view(result: SimulationResult, parts: dict[str, str] | None = None) -> dict[str, np.ndarray]:
    """Plain-named columns for metrics and plots: plant outputs, reference, controller monitors."""
    parts = parts or {r: r for r in ("controller", "disturbance", "reference", "plant")}
    data: dict[str, np.ndarray] = {"time": result.time}
    for role in ("controller", "disturbance", "reference", "plant"):  # plant names win
        if role in parts:
            for k, v in result.component(parts[role]).items():
                data[k] = v
    return data


class Stepping(NamedTuple):
    """When and how a run steps: from ``t0`` to ``t_final`` [s] with step ``h`` [s] in ``ordering``."""

    t0: float
    t_final: float
    h: float
    ordering: str = "gauss-seidel"


def scenario_stepping(sc: Scenario) -> Stepping:
    """A scenario's stepping (it starts at t = 0)."""
    return Stepping(0.0, sc.final_time, sc.h, sc.ordering)


def run_scenario(sc: Scenario, out_dir: Path | None = None, plots: bool | FigureOptions = True, overwrite: bool = False,
                 progress: Callable[[float, float], None] | None = None,
                 echo: Callable[[str], None] | None = None, command: list[str] | None = None,
                 stop_on: StopCondition | None = None) -> RunOutcome:
    """Build, run and (if ``out_dir``) write one scenario; see the module docstring.

    Parameters
    ----------
    sc : Scenario
        The run.
    out_dir : Path, optional
        The run folder (``timeseries.csv``, ``metrics.json``, ``manifest.json``, figures); None: write nothing.
    plots : bool or FigureOptions, optional
        Draw the figures into ``out_dir`` (default True), or how.
    overwrite : bool, optional
        Replace an earlier run's files in ``out_dir`` (otherwise refused).
    progress : callable, optional
        ``progress(t, t_final)`` [s, s], every 64 steps and at the end.
    echo : callable, optional
        Receives every FMU log line.
    command : list of str, optional
        The command line the manifest records (default: ``sys.argv``).
    stop_on : StopCondition, optional
        End the run cleanly where its condition holds (:mod:`orchestrator.model.stop`; ``--stop-on``).

    Returns
    -------
    RunOutcome
        The result, data, metrics and (with ``out_dir``) where they were written.
    """
    folder = RunFolder(out_dir, overwrite).claim() if out_dir is not None else None
    try:
        plan = plan_scenario(sc)
        cosim = plan.cosimulation(echo)
    except BaseException:
        if folder is not None:
            folder.abandon()
        raise
    info = _plan_info(plan)
    info["title"] = f"{fmu_label(plan, 'plant')} / {fmu_label(plan, 'controller')} / {sc.trajectory}"
    return run_cosimulation(cosim, plan.context(), info, scenario_stepping(sc), folder, plots, progress, command,
                            stop_on)


def _plan_info(plan: Plan) -> dict[str, Any]:
    """The manifest's ``derived`` entries of a plan's run (the scenario included, as given)."""
    info = plan.info()
    info["scenario"] = dataclasses.asdict(plan.scenario)
    return info


def fmu_label(plan: Plan, role: str) -> str:
    """``cranger``, or ``cranger (FMI 3.0)`` for an FMI 3.0 build of it (its file has the same name)."""
    d = plan.descriptions[role]
    return Path(plan.paths[role]).stem + ("" if d.fmi_version.startswith("2") else f" (FMI {d.fmi_version})")


def run_cosimulation(cosim: CoSimulation, run: RunContext, info: dict[str, Any], stepping: Stepping,
                     folder: RunFolder | None, plots: bool | FigureOptions,
                     progress: Callable[[float, float], None] | None, command: list[str] | None,
                     stop_on: StopCondition | None = None) -> RunOutcome:
    """Run ``cosim`` once, close it, and write the run folder (when ``folder``); the outcome.

    While it steps, a second signal (:func:`orchestrator.interrupt.escalation`: an FMU that does not return
    from a call holds the main thread) writes the rows recorded so far and marks the folder INCOMPLETE
    before the process ends.
    """
    try:
        with interrupt.escalation(_salvage(cosim, folder)):
            outcome = simulate(cosim, run, info, stepping, progress, stop_on)
    except BaseException:
        if folder is not None:
            folder.abandon()
        raise
    finally:
        cosim.close()
    if folder is not None:
        outcome.out_dir = folder.path
        try:
            write_outputs(outcome, folder, plots, command)
        finally:
            folder.release()
    return outcome


def _salvage(cosim: CoSimulation, folder: RunFolder | None) -> Callable[[int], str | None]:
    """The escalation hook of a run: its rows so far into ``timeseries.csv``, the folder marked INCOMPLETE."""
    def salvage(signum: int) -> str | None:
        part = cosim.partial_result()
        if folder is None or part is None:
            return None
        folder.write_rows("timeseries.csv", ["time", *part.columns], np.column_stack([part.time, part.values]))
        t_end = f"t = {part.time[-1]:.6g} s" if len(part.time) else "the start"
        folder.write_text("INCOMPLETE", f"stopped by a second {interrupt.describe(signum)} while an FMU did not "
                                        f"return; timeseries.csv holds the rows up to {t_end}\n")
        return f"the rows up to {t_end} are in {folder.path}, marked INCOMPLETE"
    return salvage


def simulate(cosim: CoSimulation, run: RunContext, info: dict[str, Any], stepping: Stepping,
             progress: Callable[[float, float], None] | None = None, stop_on: StopCondition | None = None
             ) -> RunOutcome:
    """Run ``cosim`` once (it stays open: a warm worker runs it again) and compute the metrics.

    ``run`` says what the run is (the summary and the paper comparison read it); ``info`` is what the
    manifest records of its plan (:meth:`orchestrator.cosim.plan.Plan.info`).
    """
    started = datetime.datetime.now(datetime.timezone.utc)
    parts = roles(cosim)
    result = cosim.run(stepping.t_final, stepping.h, t0=stepping.t0, ordering=stepping.ordering, progress=progress,
                       stop_on=stop_on)
    data = plant_view(result, parts)
    # the model's own events (time, state, step; not the input changes) for the "nearly every step" warning
    events = {n: ev for n, f in cosim.fmus.items() if isinstance(ev := getattr(f, "model_events", None), int)}
    info = dict(info, roles=parts, participants={
        n: {"fmi_version": f.description.fmi_version, "interface": f.interface, "integration": f.integration,
            **({"events": f.event_count} if hasattr(f, "event_count") else {})}
        for n, f in cosim.fmus.items()})
    metrics: dict[str, Any] = {"complete": result.complete, "error": result.error,
                               "t_end": float(result.time[-1]) if len(result.time) else None}
    if result.ended is not None:  # an FMU (or --stop-on) ended the run: which, when, how (a clean end)
        metrics.update(stop_reason=result.stop_reason.value, ended_by=result.ended["by"],
                       ended_how=result.ended["how"])
    if len(result.time) >= 2 and has_vessel(data):
        metrics.update(tracking_metrics(data, run.limits["tau_u_max"], run.limits["tau_r_max"]).as_dict())
    elif len(result.time):  # no vessel: each signal's first, last, min and max instead of tracking indices
        metrics["signals"] = signal_statistics({c: result[c] for c in result.all_columns})
    metrics.update(assess(data, metrics, run).as_metrics(metrics))  # warnings, heading, paper comparison
    if "signals" in metrics:  # the vessel's settling band and units do not describe these signals
        metrics.pop("settling_band", None)
        metrics.pop("units", None)
    metrics["warnings"] += [dataclasses.asdict(w) for w in event_warnings(events, max(0, len(result.time) - 1))]
    info.update(started=started.isoformat(timespec="seconds"),
                finished=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                wall_time_s=result.wall_time)
    return RunOutcome(result, data, metrics, info, None)


def run_plan(plan: Plan, cosim: CoSimulation | None = None, echo: Callable[[str], None] | None = None,
             progress: Callable[[float, float], None] | None = None) -> RunOutcome:
    """Run a plan without writing anything; with ``cosim`` (a warm instance of the same FMUs) reuse it.

    A reused :class:`CoSimulation` gets the plan's parameters and is reset by its next run
    (``fmi2Reset``); it is left open for the next case.  Without ``cosim`` one is made and closed.

    Parameters
    ----------
    plan : Plan
        The run (:func:`~orchestrator.cosim.plan.plan_scenario`).
    cosim : CoSimulation, optional
        A warm instance of the plan's FMUs to reuse.
    echo : callable, optional
        Receives every FMU log line (a new instance only).
    progress : callable, optional
        ``progress(t, t_final)`` [s, s], every 64 steps and at the end.

    Returns
    -------
    RunOutcome
        The result, data and metrics (``out_dir`` None).
    """
    stepping = scenario_stepping(plan.scenario)
    if cosim is not None:
        cosim.set_parameters(plan.parameters)
        return simulate(cosim, plan.context(), _plan_info(plan), stepping, progress)
    with plan.cosimulation(echo) as own:
        return simulate(own, plan.context(), _plan_info(plan), stepping, progress)


def thrust_limits(cosim: CoSimulation, parts: dict[str, str]) -> dict[str, float | None]:
    """The plant's thrust limits as the run sets them (else the FMU's start values; None if unknown)."""
    if "plant" not in parts:
        return {"tau_u_max": None, "tau_r_max": None}
    view = cosim.views[parts["plant"]]
    values = view.starts(("tau_u_max", "tau_r_max"))
    for name in ("tau_u_max", "tau_r_max"):
        real = view.real(name)
        if real in cosim.parameters.get(parts["plant"], {}):
            factor, offset = view.transform(real)
            values[name] = factor * cosim.parameters[parts["plant"]][real] + offset
    return {n: values.get(n) for n in ("tau_u_max", "tau_r_max")}
