"""The compiled stepping loop against the Python loop, in a fresh interpreter (tests/helpers.py::probe).

Usage: echo '[<function>, {...kwargs}]' | python compiled_loop_probe.py; prints @@RESULT@@<json>.

Every case is run on one CoSimulation twice, ``loop="python"`` then ``loop="auto"`` (the compiled loop where
it can run; reset in between, as a campaign worker reuses its instances; on a fresh one for ``"fresh": true``),
and every part of the two results is compared byte for byte.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from typing import Any

import numpy as np

from orchestrator import interrupt
from orchestrator.cosim.master import Connection, CoSimulation, SimulationResult
from orchestrator.model.stop import parse_stop_condition


def _fields(r: SimulationResult) -> dict[str, Any]:
    """Every part of a result that the two loops must give alike, as bytes or JSON-able values."""
    return {"time": r.time.tobytes(), "values": r.values.tobytes(), "shape": list(r.values.shape),
            "columns": r.columns, "complete": r.complete, "error": r.error, "interrupted_by": r.interrupted_by,
            "stop_reason": r.stop_reason.value, "ended": r.ended, "order": r.order,
            "typed": {k: (str(v.dtype), v.tobytes() if v.dtype != object else repr(v.tolist()))
                      for k, v in r.typed.items()}}


def _open(case: dict[str, Any]) -> tuple[CoSimulation, dict[str, Any]]:
    """The case's CoSimulation and its run() arguments."""
    if "scenario" in case:
        from orchestrator.cosim.plan import build_cosimulation
        from orchestrator.model.scenario import Scenario

        kw = dict(case["scenario"])
        if "x0" in kw:
            kw["x0"] = tuple(kw["x0"])
        sc = Scenario(**kw)
        cosim, _ = build_cosimulation(sc)
        return cosim, {"t_final": sc.final_time, "h": sc.h, "ordering": sc.ordering}
    conns = [Connection(*c) for c in case["connections"]] if case.get("connections") is not None else None
    solver = None
    if case.get("solver"):  # {component: method}: run it as Model Exchange
        from orchestrator.fmu.solvers import SolverOptions

        solver = {k: SolverOptions(v) for k, v in case["solver"].items()}
    cosim = CoSimulation(case["components"], connections=conns, parameters=case.get("parameters"), solver=solver)
    return cosim, {"t_final": case["t_final"], "h": case["h"], "ordering": case.get("ordering", "gauss-seidel"),
                   "record": case.get("record")}


def compare(cases: list[dict[str, Any]]) -> dict[str, Any]:
    """Each case through both loops: which loop ran, how the run ended, and the fields that differ."""
    out = []
    for case in cases:
        cosim, args = _open(case)
        stop = parse_stop_condition(case["stop_on"]) if case.get("stop_on") else None
        signal_at = case.get("signal_at")
        try:
            results = {}
            for loop in ("python", "auto"):
                if loop == "auto" and case.get("fresh"):  # an FMU that cannot run again after fmi2Reset
                    cosim.close()
                    cosim, args = _open(case)
                progress = None
                if signal_at is not None:  # a SIGINT to this process while it steps, from the progress callback
                    def progress(t: float, t_final: float, at: float = signal_at) -> None:
                        if t >= at and not interrupt.PENDING:
                            os.kill(os.getpid(), signal.SIGINT)
                interrupt.clear()
                with interrupt.deferred_signals():
                    results[loop] = cosim.run(**args, stop_on=stop, loop=loop, progress=progress)
                interrupt.clear()
        finally:
            cosim.close()
        a, b = _fields(results["python"]), _fields(results["auto"])
        r = results["auto"]
        out.append({"name": case["name"], "loop": r.loop, "python_loop": results["python"].loop,
                    "differ": [k for k in a if a[k] != b[k]], "stop_reason": r.stop_reason.value, "error": r.error,
                    "rows": len(r.time), "complete": r.complete, "ended": r.ended,
                    "t_last": float(r.time[-1]) if len(r.time) else None,
                    "finite": bool(np.isfinite(r.values).all())})
    return {"cases": out}


def rerun(case: dict[str, Any], runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The case's runs one after another on one CoSimulation (as a warm campaign worker runs its cases: each
    run may set other parameters, another final time or a stop condition), each compared with the same run
    on a fresh CoSimulation; and whether the later runs stepped on the first run's bus and compiled loop."""
    warm, args = _open(case)
    out = []
    try:
        for i, r in enumerate(runs):
            kw = dict(args, t_final=r.get("t_final", args["t_final"]))
            for k in ("ordering", "record"):
                if k in r:
                    kw[k] = r[k]
            stop = parse_stop_condition(r["stop_on"]) if r.get("stop_on") else None
            if r.get("parameters") is not None:
                warm.set_parameters(r["parameters"])
            got = warm.run(**kw, stop_on=stop)
            kept = (id(warm._kept_bus[1]) if warm._kept_bus else None,
                    id(warm._kept_loop[1]) if warm._kept_loop else None)
            fresh, _ = _open(case)
            try:
                if r.get("parameters") is not None:
                    fresh.set_parameters(r["parameters"])
                want = fresh.run(**kw, stop_on=stop)
                fresh_events = {n: getattr(f, "event_count", None) for n, f in fresh.fmus.items()}
            finally:
                fresh.close()
            a, b = _fields(want), _fields(got)
            events = {n: getattr(f, "event_count", None) for n, f in warm.fmus.items()}
            out.append({"run": i, "loop": got.loop, "differ": [k for k in a if a[k] != b[k]], "kept": kept,
                        "rows": len(got.time), "stop_reason": got.stop_reason.value, "events": events,
                        "fresh_events": fresh_events})
    finally:
        warm.close()
    return {"runs": out}


def loop_of(case: dict[str, Any], loop: str = "auto") -> dict[str, Any]:
    """Which loop a case runs with ``loop`` (or the one-line refusal of ``loop="compiled"``)."""
    from orchestrator.errors import IqvError

    cosim, args = _open(case)
    try:
        r = cosim.run(**args, loop=loop)
    except IqvError as exc:
        return {"raised": str(exc)}
    finally:
        cosim.close()
    return {"loop": r.loop, "complete": r.complete, "rows": len(r.time)}


if __name__ == "__main__":
    name, kwargs = json.loads(sys.stdin.read())
    result = globals()[name](**kwargs)
    print("@@RESULT@@" + json.dumps(result), flush=True)
    interrupt.exit_process(0)
