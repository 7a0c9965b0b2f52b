"""FMI 3.0 plant experiments run in their own interpreter (see tests/helpers.py::probe).

The FMI 3.0 FMUs are driven through FMPy's own classes (``fmpy.fmi3.FMU3Slave``, ``FMU3Model``,
``fmpy.simulate_fmu``); the FMI 2.0 plant through ``orchestrator.fmu.Fmu``.

Usage: echo '[<experiment>, {...kwargs}]' | python fmi3_probe.py; prints @@RESULT@@<json>.
"""

from __future__ import annotations

import ctypes
import json
import math
import shutil
import sys
from typing import Any

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback

from orchestrator.fmu import Fmu

OUT = ["x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied", "zeta1", "zeta2", "zeta3",
       "delta_zeta1", "delta_zeta2", "K", "K1", "K2", "K3"]
INPUTS = ["tau_u", "tau_r", "f_u", "f_v", "f_r"]
STATES = ["x", "y", "psi", "u", "v", "r"]
DERS = [f"der({n})" for n in STATES]


class Fmu3:
    """One FMI 3.0 instance (CS or ME) with variables by name and its log collected."""

    def __init__(self, path: str, kind: str = "cs", name: str = "plant3") -> None:
        self.md = read_model_description(path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.dir = extract(path)
        self.log: list[tuple[int, str]] = []
        self._cb = fmi3LogMessageCallback(self._on_log)
        cls, iface = (FMU3Slave, self.md.coSimulation) if kind == "cs" else (FMU3Model, self.md.modelExchange)
        self.fmu = cls(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=iface.modelIdentifier,
                       instanceName=name)
        self.fmu.instantiate(loggingOn=True, logMessage=self._cb)

    def _on_log(self, env: Any, status: int, category: bytes, message: bytes) -> None:
        self.log.append((int(status), message.decode("utf-8", "replace")))

    def errors(self) -> list[str]:
        return [m for s, m in self.log if s >= 3]

    def vr(self, names: list[str]) -> list[int]:
        return [self.vars[n].valueReference for n in names]

    def set(self, values: dict[str, float]) -> None:
        for n, val in values.items():
            if self.vars[n].type == "Int32":
                self.fmu.setInt32(self.vr([n]), [int(val)])
            else:
                self.fmu.setFloat64(self.vr([n]), [float(val)])

    def get(self, names: list[str]) -> list[float]:
        return list(self.fmu.getFloat64(self.vr(names)))

    def initialise(self, values: dict[str, float] | None = None) -> None:
        self.fmu.enterInitializationMode(startTime=0.0)
        if values:
            self.set(values)
        self.fmu.exitInitializationMode()

    def states(self) -> list[float]:
        buf = (ctypes.c_double * 6)()
        self.fmu.getContinuousStates(buf, 6)
        return list(buf)

    def set_states(self, values: list[float]) -> None:
        self.fmu.setContinuousStates((ctypes.c_double * 6)(*values), 6)

    def derivatives(self) -> list[float]:
        buf = (ctypes.c_double * 6)()
        self.fmu.getContinuousStateDerivatives(buf, 6)
        return list(buf)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def cs_vs_fmi2(fmi3: str, fmi2: str, inputs: list[list[float]], h: float = 0.05, params: dict | None = None) -> dict:
    """Step the FMI 3.0 CS plant and the FMI 2.0 plant side by side in one process with the same inputs."""
    p3 = Fmu3(fmi3)
    p3.initialise(params or {})
    p2 = Fmu(fmi2)
    p2.instantiate(0.0)
    p2.initialise(params or {})
    vin3, vout3 = p3.vr(INPUTS), p3.vr(OUT)
    get2 = p2.real_getter(OUT)
    put2, buf2 = p2.real_setter(INPUTS)
    rows3, rows2 = [p3.fmu.getFloat64(vout3)], [list(get2())]
    for k, row in enumerate(inputs):
        p3.fmu.setFloat64(vin3, row)
        buf2[:] = row
        put2()
        t = k * h
        p3.fmu.doStep(t, h)
        p2.do_step(t, h)
        rows3.append(p3.fmu.getFloat64(vout3))
        rows2.append(list(get2()))
    ints3 = list(p3.fmu.getInt32(p3.vr(["n_substeps", "s23"])))
    ints2 = [int(v) for v in p2.slave.getInteger([p2.variable(n).valueReference for n in ("n_substeps", "s23")])]
    p3.close()
    p2.close()
    return {"fmi3": [list(r) for r in rows3], "fmi2": rows2, "ints3": ints3, "ints2": ints2, "errors": p3.errors()}


def me_simulate(fmu: str, signal: list[list[float]], stop_time: float, rtol: float, params: dict | None = None,
                output_interval: float = 0.05) -> dict:
    """``fmpy.simulate_fmu`` as Model Exchange with CVode; ``signal`` rows are [t, tau_u, tau_r, f_u, f_v, f_r]."""
    import numpy as np
    from fmpy import simulate_fmu

    dtype = [("time", np.float64)] + [(n, np.float64) for n in INPUTS]
    sig = np.array([tuple(r) for r in signal], dtype=dtype)
    res = simulate_fmu(fmu, fmi_type="ModelExchange", solver="CVode", relative_tolerance=rtol, stop_time=stop_time,
                       output_interval=output_interval, input=sig, start_values=params or {},
                       output=STATES + DERS + OUT[6:] + INPUTS)
    return {"names": list(res.dtype.names), "rows": [list(map(float, r)) for r in res]}


def cs_state(fmu: str, inputs: list[list[float]], split: int, h: float = 0.05) -> dict:
    """CS: save the state at step ``split`` (also serialised), run on, restore twice and replay; reset."""
    p = Fmu3(fmu)
    p.initialise({})
    vin, vout = p.vr(INPUTS), p.vr(OUT)

    def go(k0: int) -> list[list[float]]:
        rows = []
        for k in range(k0, len(inputs)):
            p.fmu.setFloat64(vin, inputs[k])
            p.fmu.doStep(k * h, h)
            rows.append(list(p.fmu.getFloat64(vout)))
        return rows

    initial = list(p.fmu.getFloat64(vout))
    for k in range(split):
        p.fmu.setFloat64(vin, inputs[k])
        p.fmu.doStep(k * h, h)
    state = p.fmu.getFMUState()
    blob = p.fmu.serializeFMUState(state)
    first = go(split)
    p.fmu.setFMUState(state)
    second = go(split)
    p.fmu.setFMUState(p.fmu.deserializeFMUState(blob))
    third = go(split)
    p.fmu.freeFMUState(state)
    p.fmu.reset()
    p.initialise({})
    after_reset = list(p.fmu.getFloat64(vout))
    # a corrupt serialized state is refused with a latched error, not a crash
    p.fmu.setFMUState(p.fmu.deserializeFMUState(b"\x00not json"))
    status = _step_status(p, 0.0, h)
    p.close()
    return {"initial": initial, "first": first, "second": second, "third": third, "after_reset": after_reset,
            "corrupt_status": status, "errors": p.errors()}


def me_state(fmu: str) -> dict:
    """ME: save the state (with time), move states and time, restore: states, time and derivatives come back."""
    p = Fmu3(fmu, kind="me")
    p.initialise({"tau_u": 80.0, "tau_r": 10.0})
    p.fmu.enterContinuousTimeMode()
    p.fmu.setTime(1.5)
    p.set_states([1.0, 2.0, 0.3, 0.4, -0.1, 0.05])
    before = (p.states(), p.derivatives(), p.get(["time"])[0])
    state = p.fmu.getFMUState()
    blob = p.fmu.serializeFMUState(state)
    p.fmu.setTime(7.0)
    p.set_states([0.0] * 6)
    moved = p.states()
    p.fmu.setFMUState(p.fmu.deserializeFMUState(blob))
    after = (p.states(), p.derivatives(), p.get(["time"])[0])
    p.fmu.freeFMUState(state)
    p.close()
    return {"before": before, "moved": moved, "after": after, "errors": p.errors()}


def _step_status(p: Fmu3, t: float, h: float) -> int:
    try:
        p.fmu.doStep(t, h)
        return 0
    except FMICallException as exc:
        return int(exc.status)


def cs_bad(fmu: str, params: dict, inputs: list[list[float]], h: float = 0.05) -> dict:
    """CS with bad parameters or inputs: the status of each step and the error log (no exception, no crash)."""
    p = Fmu3(fmu)
    p.initialise(params)
    vin = p.vr(INPUTS)
    statuses = []
    for k, row in enumerate(inputs):
        p.fmu.setFloat64(vin, row)
        statuses.append(_step_status(p, k * h, h))
    out = p.get(STATES)
    p.close()
    return {"statuses": statuses, "errors": p.errors(), "states": out}


def me_bad(fmu: str, params: dict, inputs: dict) -> dict:
    """ME with bad parameters or inputs: derivatives, terminateSimulation and the error log."""
    p = Fmu3(fmu, kind="me")
    p.initialise(params)
    p.set(inputs)
    p.fmu.setTime(0.0)
    ders = p.derivatives()
    update = p.fmu.updateDiscreteStates()
    p.close()
    return {"ders": [d if math.isfinite(d) else None for d in ders], "terminate": bool(update[1]),
            "errors": p.errors()}


def me_set_output(fmu: str) -> dict:
    """Setting an output's value reference is refused with an error, not a crash."""
    p = Fmu3(fmu, kind="cs")
    p.initialise({})
    p.fmu.setFloat64(p.vr(["x"]), [5.0])
    status = _step_status(p, 0.0, 0.05)
    p.close()
    return {"status": status, "errors": p.errors()}


def many_loads(fmi3: list[str], fmi2: list[str], rounds: int) -> dict:
    """Load, step and free FMI 3.0 (CS and ME) and FMI 2.0 plants together, several rounds in one process."""
    finals = []
    for _ in range(rounds):
        three = [Fmu3(p, kind="cs" if i % 2 == 0 else "me", name=f"p3_{i}") for i, p in enumerate(fmi3)]
        two = [Fmu(p, name=f"p2_{i}") for i, p in enumerate(fmi2)]
        for f in three:
            f.initialise({"tau_u": 50.0})
        for f in two:
            f.instantiate(0.0)
            f.initialise({"tau_u": 50.0})
        for k in range(20):
            for f in three:
                if isinstance(f.fmu, FMU3Slave):
                    f.fmu.doStep(k * 0.05, 0.05)
            for f in two:
                f.do_step(k * 0.05, 0.05)
        finals.append({"fmi3_cs": [f.get(["x"])[0] for f in three if isinstance(f.fmu, FMU3Slave)],
                       "fmi2": [f.get(["x"])[0] for f in two]})
        for f in three:
            f.close()
        for f in two:
            f.close()
    return {"finals": finals}


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    result = globals()[name](**kwargs)
    print("@@RESULT@@" + json.dumps(result, allow_nan=True))
    exit_process(0)  # see orchestrator.interrupt.exit_process
