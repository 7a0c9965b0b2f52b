"""Closed-loop experiments through the real FMUs, run in their own interpreter (tests/helpers.py::probe).

Usage: echo '[<experiment>, {...kwargs}]' | python loop_probe.py; prints @@RESULT@@<json>.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from orchestrator.cosim.master import Connection, CoSimulation
from orchestrator.cosim.plan import build_cosimulation
from orchestrator.cosim.run import plant_view
from orchestrator.errors import IqvError
from orchestrator.fmu import Fmu, FmuError
from orchestrator.model.scenario import Scenario


def scenario_run(scenario: dict, columns: list[str] | None = None, stride: int = 1) -> dict:
    """Run a Scenario through the FMU master; return plant-view columns (every ``stride``-th row)."""
    sc = Scenario(**{k: (tuple(v) if k == "x0" else v) for k, v in scenario.items()})
    cosim, info = build_cosimulation(sc)
    try:
        res = cosim.run(sc.final_time, sc.h, ordering=sc.ordering)
    finally:
        cosim.close()
    data = plant_view(res)
    cols = columns or list(data)
    return {"complete": res.complete, "error": res.error, "info": {k: info[k] for k in ("vehicle", "law")},
            "parameters": info["parameters"], "unconnected": res.unconnected,
            "connections": [str(c) for c in res.connections],
            "data": {c: np.asarray(data[c])[::stride].tolist() for c in cols if c in data},
            "raw_columns": res.columns, "wall": res.wall_time}


def plan_error(components: dict, connections: list | None = None, parameters: dict | None = None) -> dict:
    """Build a CoSimulation with a given plan; return the error message (or '' and the plan)."""
    conns = [Connection(*c) for c in connections] if connections is not None else None
    try:
        cosim = CoSimulation(components, connections=conns, parameters=parameters)
    except IqvError as exc:
        return {"message": str(exc)}
    out = {"message": "", "connections": [str(c) for c in cosim.connections], "unconnected": cosim.unconnected}
    cosim.close()
    return out


def controller_state(fmu: str, samples: list[list[float]], split: int) -> dict:
    """Step a controller FMU on fixed samples; save/restore the state and reset."""
    names_in = ["x", "y", "psi", "u", "v", "r", "x_d", "y_d", "xd_dot", "yd_dot", "xd_ddot", "yd_ddot"]
    with Fmu(fmu) as f:
        f.instantiate(0.0)
        f.initialise({})
        outs = f.names("output")
        get = f.real_getter(outs)
        put, buf = f.real_setter(names_in)
        initial = list(get())

        def go(k0: int) -> list[list[float]]:
            rows = []
            for k in range(k0, len(samples)):
                buf[:] = samples[k]
                put()
                f.do_step(k * 0.05, 0.05)
                rows.append(list(get()))
            return rows

        first_part = go(0)[:split]
        f.reset()
        f.initialise({})
        after_reset = list(get())
        for k in range(split):
            buf[:] = samples[k]
            put()
            f.do_step(k * 0.05, 0.05)
        state = f.get_state()
        blob = f.serialize_state(state)
        a = go(split)
        f.set_state(state)
        b = go(split)
        f.set_state(f.deserialize_state(blob))
        c = go(split)
    return {"outputs": outs, "initial": initial, "after_reset": after_reset, "first_part": first_part,
            "a": a, "b": b, "c": c, "blob": blob.decode()}


def never_fatal(fmu: str, params: dict, init_inputs: dict, garbage_state: bool = False) -> dict:
    """Feed one FMU bad values (in Initialization Mode, or a corrupt serialized state); report the outcome."""
    f = Fmu(fmu)
    msg = ""
    try:
        f.instantiate(0.0)
        f.set(params)
        f.enter_initialization()
        f.set(init_inputs)
        f.exit_initialization()
        if garbage_state:
            f.set_state(f.deserialize_state(b"garbage{"))
        f.do_step(0.0, 0.05)
    except FmuError as exc:
        msg = str(exc)
    finally:
        fatal = f.fatal
        f.close()
    return {"message": msg, "fatal": fatal}


def source_state(fmu: str, params: dict, n: int, split: int, h: float = 0.05) -> dict:
    """Step a source FMU, save its state at ``split``, run on, restore (directly and serialized) and replay."""
    with Fmu(fmu) as f:
        f.instantiate(0.0)
        f.initialise(params)
        get = f.real_getter(f.names("output"))
        for k in range(split):
            f.do_step(k * h, h)
        state = f.get_state()
        blob = f.serialize_state(state)
        at_split = list(get())

        def go() -> list[list[float]]:
            rows = []
            for k in range(split, n):
                f.do_step(k * h, h)
                rows.append(list(get()))
            return rows

        a = go()
        f.set_state(state)
        restored = list(get())
        b = go()
        f.set_state(f.deserialize_state(blob))
        c = go()
    return {"at_split": at_split, "restored": restored, "a": a, "b": b, "c": c, "blob": blob.decode()}


def source_run(fmu: str, params: dict, n: int, h: float = 0.05) -> dict:
    with Fmu(fmu) as f:
        f.instantiate(0.0)
        f.initialise(params)
        outs = f.names("output")
        get = f.real_getter(outs)
        rows = [list(get())]
        for k in range(n):
            f.do_step(k * h, h)
            rows.append(list(get()))
    return {"outputs": outs, "rows": rows}


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    result = globals()[name](**kwargs)
    print("@@RESULT@@" + json.dumps(result))
    exit_process(0)  # see orchestrator.interrupt.exit_process
