"""Model Exchange and FMI 3.0 participants through our master, in a fresh interpreter (tests/helpers.py::probe).

Usage: echo '[<function>, {...kwargs}]' | python me_probe.py; prints @@RESULT@@<json>.
"""

from __future__ import annotations

import json
import math
import sys

from orchestrator.cosim.master import Connection, CoSimulation
from orchestrator.errors import IqvError
from orchestrator.fmu import open_fmu
from orchestrator.fmu.solvers import SolverOptions
from plant_fmu.initial_state import PAPER_INITIAL_STATE


def _solver(solver: dict | None) -> SolverOptions | None:
    return None if solver is None else SolverOptions(**solver)


def loop(components: dict, t_final: float, h: float, parameters: dict | None = None,
         connections: list | None = None, solver: dict | None = None, ordering: str = "gauss-seidel",
         record: dict | None = None, runs: int = 1) -> dict:
    """Run ``components`` through CoSimulation (``runs`` times, the same object: reset between runs);
    every recorded column of the last run, whether all runs gave the same, and what each participant is."""
    conns = [Connection(*c) for c in connections] if connections is not None else None
    try:
        cosim = CoSimulation(components, connections=conns, parameters=parameters, solver=_solver(solver))
    except IqvError as exc:
        return {"error": str(exc)}
    try:
        results = [cosim.run(t_final, h, ordering=ordering, record=record) for _ in range(runs)]
        kinds = {n: {"class": type(f).__name__, "integration": f.integration} for n, f in cosim.fmus.items()}
    finally:
        cosim.close()
    res = results[-1]
    same = all(r.values.shape == res.values.shape and (r.values == res.values).all() for r in results)
    return {"error": res.error, "complete": res.complete, "time": res.time.tolist(), "kinds": kinds,
            "unconnected": res.unconnected, "connections": [str(c) for c in res.connections],
            "columns": {c: res[c].tolist() for c in res.columns}, "runs_equal": same}


def scenario_plants(plants: list[str], solvers: list[dict | None], t_final: float) -> dict:
    """The paper's default scenario with each plant (and solver for a Model Exchange one): plant states."""
    from orchestrator.cosim.plan import plan_scenario
    from orchestrator.model.roles import ROLES
    from orchestrator.model.scenario import Scenario

    out = {}
    for i, (plant, solver) in enumerate(zip(plants, solvers, strict=True)):
        p = plan_scenario(Scenario(plant=plant, x0=PAPER_INITIAL_STATE))  # tolerances measured from pi/4
        cosim = CoSimulation({r: p.paths[r] for r in ROLES}, parameters=p.parameters, plant="plant",
                             aliases=p.aliases, descriptions=p.descriptions, solver=_solver(solver))
        try:
            res = cosim.run(t_final, 0.05)
            kind = type(cosim.fmus["plant"]).__name__
        finally:
            cosim.close()
        out[str(i)] = {"class": kind, "complete": res.complete, "error": res.error,
                       "states": {v: res[f"plant.{v}"].tolist() for v in ("x", "y", "psi", "u", "v", "r")}}
    return out


def state_roundtrip(fmu: str, outputs: list[str], split: int, n: int, h: float, solver: dict | None = None,
                    interface: str = "auto") -> dict:
    """Step to ``split``, save (and serialize) the state, then run on three times from it: A, B (set_state), C."""
    f = open_fmu(fmu, solver=_solver(solver), interface=interface)
    try:
        f.instantiate(0.0, n * h)
        f.initialise({})
        get = f.real_getter(outputs)
        for k in range(split):
            f.do_step(k * h, h)
        state = f.get_state()
        blob = f.serialize_state(state)

        def go() -> list[list[float]]:
            rows = []
            for k in range(split, n):
                f.do_step(k * h, h)
                rows.append(list(get()))
            return rows

        f.set_state(state)
        a = go()
        f.set_state(state)
        b = go()
        restored = f.deserialize_state(blob)
        f.set_state(restored)
        c = go()
        f.free_state(state)
        f.free_state(restored)
        f.reset()
        f.initialise({})
        after_reset = list(get())
        again = [list(get()) for _ in range(1)]
        for k in range(split):
            f.do_step(k * h, h)
        again.append(list(get()))
    finally:
        f.close()
    return {"a": a, "b": b, "c": c, "after_reset": after_reset, "again": again, "blob_len": len(blob)}


def open_kind(fmu: str, solver: dict | None = None, interface: str = "auto") -> dict:
    """Which participant class open_fmu picks (or the one-line error)."""
    try:
        f = open_fmu(fmu, solver=_solver(solver), interface=interface)
    except IqvError as exc:
        return {"error": str(exc)}
    out = {"class": type(f).__name__, "integration": f.integration, "interface": f.interface,
           "types": {n: v.type for n, v in f.variables.items()}}
    f.close()
    return out


def failure(fmu: str, parameters: dict | None = None, inputs: dict | None = None, solver: dict | None = None,
            steps: int = 1, h: float = 0.05, wrong_time: bool = False) -> dict:
    """Set up one participant with bad values; the one-line error it gives (or '' if none)."""
    f = open_fmu(fmu, solver=_solver(solver))
    try:
        f.instantiate(0.0, steps * h)
        f.set(parameters or {})
        f.enter_initialization()
        f.exit_initialization()
        f.set(inputs or {})
        for k in range(steps):
            f.do_step(k * h + (0.5 * h if wrong_time else 0.0), h)
    except IqvError as exc:
        return {"message": str(exc), "fatal": f.fatal}
    finally:
        f.close()
    return {"message": "", "fatal": False}


def mixed_values(fmu: str, values: dict) -> dict:
    """Set typed values on an FMI 3 participant in Instantiated Mode; the error or the values read back."""
    f = open_fmu(fmu)
    try:
        f.instantiate(0.0, 1.0)
        try:
            f.set(values)
        except IqvError as exc:
            return {"message": str(exc)}
        return {"message": "", "read": dict(zip(values, f.get(list(values)), strict=True))}
    finally:
        f.close()


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    result = globals()[name](**kwargs)
    print("@@RESULT@@" + json.dumps(result, default=lambda o: None if isinstance(o, float) and math.isnan(o) else o))
    exit_process(0)  # see orchestrator.interrupt.exit_process
