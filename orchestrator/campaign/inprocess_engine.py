"""The in-process engine: our own vehicles and laws without FMI, many cases per Dask task.

A case is planned exactly as for the FMUs (:func:`orchestrator.cosim.plan.plan_scenario`: the same parameter
values, nominal model, gains and user sets), then its values are handed to the pure functions the FMUs
wrap (:func:`orchestrator.cosim.inprocess.simulate_inprocess`): the plant's parameters and initial state, the
law with its nominal model, gains, ``W``, ``s23`` and options, the disturbance's on/off and scale.  Only
our own FMUs qualify (the plan must know the vehicle and the law) and the reference must be the paper's
(``t_start``, ``x_off``, ``y_off`` at their defaults).

:func:`simulate_batch` runs a whole batch of cases and is the single function a compiled path replaces:
it takes a list of :class:`InprocessInputs` and returns one ``{column: array}`` per case.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..cosim.inprocess import DIST_COLUMNS, PLANT_COLUMNS, REF_COLUMNS
from ..cosim.master import check_recorder, step_count
from ..cosim.plan import Plan, plan_scenario
from ..errors import IqvError, ScenarioError
from ..model.roles import STATE0_NAMES
from ..results.metrics import late_window_statistics, tracking_metrics
from .cases import CampaignCase
from .worker import OUT_OF_MEMORY, base_row, failure_reason

REFERENCE_DEFAULTS = ("t_start", "x_off", "y_off")
#: the columns every in-process run records besides time and the law's monitors
INPROCESS_COLUMNS = PLANT_COLUMNS + REF_COLUMNS + DIST_COLUMNS + ("tau_u", "tau_r")


class InprocessInputs(NamedTuple):
    """Everything :func:`orchestrator.cosim.inprocess.simulate_inprocess` needs for one case."""

    plant: Any                 #: plant_fmu.vehicles.VehicleParams (the true vehicle)
    law: Any                   #: a controller_fmu law object (its nominal model inside)
    trajectory: str
    t_final: float
    h: float
    x0: tuple[float, ...]
    n_substeps: int
    disturbance_scale: float
    s23: int
    ordering: str
    limits: tuple[float | None, float | None]


def _values(plan: Plan, role: str) -> dict[str, float]:
    view = plan.views[role]
    values = view.starts(view.variables)
    values.update(plan.parameters.get(role, {}))
    return values


def inprocess_inputs(plan: Plan) -> InprocessInputs:
    """The in-process inputs of a planned case; :class:`ScenarioError` if the case needs an FMU."""
    from controller_fmu.laws import law_class
    from plant_fmu.vehicles import MODEL_PARAMETER_NAMES, load_vehicle, vehicle_from_dict

    for role in ("plant", "controller"):
        ident = plan.descriptions[role].identity
        if ident is None or ident.kind != role:  # a third-party FMU: a --vehicle preset does not make it ours
            raise ScenarioError(f"--engine inprocess cannot honour --{role} {getattr(plan.scenario, role)}: not an "
                                f"iqv-cosim {role} FMU (the in-process engine runs our own vehicles and laws "
                                "only); use --engine fmu")
    if plan.vehicle is None or plan.law is None or plan.aliases:
        raise ScenarioError("--engine inprocess runs our own vehicles and laws only (the plant and the controller "
                            "must be iqv-cosim FMUs, without a mapping); use --engine fmu")
    ref = _values(plan, "reference")
    starts = plan.views["reference"].starts(REFERENCE_DEFAULTS)
    if any(ref.get(n) != starts.get(n) for n in REFERENCE_DEFAULTS):
        raise ScenarioError("--engine inprocess runs the paper's reference only (reference.t_start, x_off, y_off "
                            "unchanged); use --engine fmu")
    sc = plan.scenario
    p = _values(plan, "plant")
    c = _values(plan, "controller")
    d = _values(plan, "disturbance")
    base = load_vehicle(plan.vehicle).as_dict()
    plant = vehicle_from_dict({**base, **{n: p[n] for n in MODEL_PARAMETER_NAMES}}, where="plant parameters")
    nominal = vehicle_from_dict({**base, **{n: c[n] for n in MODEL_PARAMETER_NAMES}}, where="nominal model")
    L = law_class(plan.law)
    law = L(nominal, {n: c[n] for n in L.GAINS}, W=c["W"], s23=int(c["s23"]),
            **{n: int(c[n]) for n in L.OPTIONS})
    return InprocessInputs(plant, law, sc.trajectory, sc.final_time, sc.h, tuple(p[n] for n in STATE0_NAMES),
                           int(p["n_substeps"]), d["scale"] * d["enabled"], int(p["s23"]), sc.ordering,
                           plan.limits)


def simulate_batch(batch: Sequence[InprocessInputs]) -> list[dict[str, np.ndarray]]:
    """Run every case of ``batch`` in this process; one ``{column: array}`` per case (``time`` first).

    The one entry point of the in-process engine's stepping: a compiled whole-loop implementation can
    replace it as long as it returns the same columns.
    """
    from ..cosim.inprocess import simulate_inprocess

    return [simulate_inprocess(b.plant, b.law, b.trajectory, b.t_final, b.h, b.x0, b.n_substeps,
                               b.disturbance_scale, b.s23, b.ordering) for b in batch]


def _metrics_row(row: dict[str, Any], data: dict[str, np.ndarray], limits: tuple[float | None, float | None]) -> None:
    values = np.column_stack([v for v in data.values()])
    finite = np.isfinite(values).all(axis=1)
    if not finite.all():
        k = int(np.argmin(finite))
        row.update(status="failed", reason="diverged",
                   error=f"non-finite state at t = {data['time'][k]:.6g} s (in-process engine)")
        data = {n: v[:k] for n, v in data.items()}
    else:
        row["status"] = "ok"
    if len(data["time"]) >= 2:
        row.update(tracking_metrics(data, *limits).as_dict())
        row.update(late_window_statistics(data))
    row["complete"] = bool(finite.all())
    row["loop"] = "inprocess"  # no master: simulate_inprocess's own loop


def check_engine_contract(inputs: InprocessInputs) -> None:
    """What the FMU engine refuses, refused here with the same words and reasons, before anything is
    allocated: a step that does not divide the horizon (:func:`orchestrator.cosim.master.step_count`) and a
    recorder beyond the master's memory cap (:func:`orchestrator.cosim.master.check_recorder`: step-limit)."""
    n_steps = step_count(inputs.t_final, inputs.h)
    check_recorder(n_steps, 1 + len(INPROCESS_COLUMNS) + len(inputs.law.MONITORS))


def _fail(row: dict[str, Any], exc: BaseException) -> None:
    """A case that could not run: the same reasons as the FMU engine's (README lists them)."""
    if isinstance(exc, MemoryError):
        row.update(status="failed", reason=OUT_OF_MEMORY, error=f"MemoryError: {' '.join(str(exc).split())[:300]}")
    elif isinstance(exc, IqvError):
        row.update(status="failed", reason=failure_reason(exc), error=str(exc))
    else:
        row.update(status="failed", reason="setup", error=str(exc))


def run_inprocess_batch(cases: list[CampaignCase], out_root: str | None = None) -> list[dict[str, Any]]:
    """Plan every case, run the batch through :func:`simulate_batch` and return one row per case.

    Never raises for a case: one that cannot be planned or run (a value, the engine contract, memory, an
    unexpected error) is a failed row with its reason.
    """

    t0 = time.perf_counter()
    rows, inputs, runnable = [], [], []
    for case in cases:
        row = base_row(case)
        rows.append(row)
        try:
            inp = inprocess_inputs(plan_scenario(case.to_scenario(), build_missing=False))
            check_engine_contract(inp)
            inputs.append(inp)
            runnable.append(row)
        except (IqvError, ValueError, MemoryError) as exc:
            _fail(row, exc)
    t1 = time.perf_counter()
    try:
        results = simulate_batch(inputs)
    except Exception:  # noqa: BLE001  (one failure of a batch: run its cases one by one)
        results = []
        for row, inp in zip(runnable, inputs):
            try:
                results.extend(simulate_batch([inp]))
            except Exception as one:  # noqa: BLE001
                _fail(row, one if isinstance(one, MemoryError) else
                      IqvError(f"the in-process engine failed: {type(one).__name__}: {one}"))
                results.append({})
    t2 = time.perf_counter()
    for row, data, inp in zip(runnable, results, inputs):
        if data:
            _metrics_row(row, data, inp.limits)
    share = (time.perf_counter() - t0) / max(1, len(cases))
    ran = {id(r) for r in runnable}
    for row in rows:
        row["wall_s"] = share
        row["step_s"] = (t2 - t1) / max(1, len(runnable)) if id(row) in ran else math.nan
    return rows
