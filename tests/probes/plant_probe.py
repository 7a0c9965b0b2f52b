"""Plant-FMU experiments run in their own interpreter (see tests/helpers.py::probe).

Usage: echo '[<experiment>, {...kwargs}]' | python plant_probe.py; prints @@RESULT@@<json>.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from orchestrator.fmu import Fmu, FmuError

OUT = ["x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied", "zeta1", "zeta2", "zeta3",
       "delta_zeta1", "delta_zeta2", "K", "K1", "K2", "K3"]
INPUTS = ["tau_u", "tau_r", "f_u", "f_v", "f_r"]


def run(fmu: str, inputs: list[list[float]], h: float = 0.05, params: dict | None = None,
        outputs: list[str] = OUT) -> dict:
    """Step ``fmu`` with one input row [tau_u, tau_r, f_u, f_v, f_r] per step; outputs at every t_k."""
    with Fmu(fmu) as f:
        f.instantiate(0.0)
        f.initialise(params or {})
        get = f.real_getter(outputs)
        put, buf = f.real_setter(INPUTS)
        rows = [list(get())]
        for k, row in enumerate(inputs):
            buf[:] = row
            put()
            f.do_step(k * h, h)
            rows.append(list(get()))
    return {"outputs": outputs, "rows": rows}


def state_replay(fmu: str, inputs: list[list[float]], split: int, h: float = 0.05) -> dict:
    """Run, save the state at step ``split`` (also serialised), run on, restore twice and replay."""
    with Fmu(fmu) as f:
        f.instantiate(0.0)
        f.initialise({})
        get = f.real_getter(OUT)
        put, buf = f.real_setter(INPUTS)

        def go(k0: int) -> list[list[float]]:
            rows = []
            for k in range(k0, len(inputs)):
                buf[:] = inputs[k]
                put()
                f.do_step(k * h, h)
                rows.append(list(get()))
            return rows

        for k in range(split):
            buf[:] = inputs[k]
            put()
            f.do_step(k * h, h)
        state = f.get_state()
        blob = f.serialize_state(state)
        first = go(split)
        f.set_state(state)
        second = go(split)
        f.set_state(f.deserialize_state(blob))
        third = go(split)
        f.free_state(state)
        initial = f.start_values("output")
        f.reset()
        f.initialise({})
        after_reset = list(get())
    return {"first": first, "second": second, "third": third, "after_reset": after_reset,
            "initial_start_values": [initial[n] for n in OUT], "blob": blob.decode()}


def bad(fmu: str, params: dict, inputs: list[list[float]], h: float = 0.05) -> dict:
    """Expect an FmuError; return its message, the step it happened at and the last outputs."""
    f = Fmu(fmu)
    rows = []
    step = None
    msg = ""
    try:
        f.instantiate(0.0)
        f.initialise(params)
        get = f.real_getter(OUT)
        put, buf = f.real_setter(INPUTS)
        rows.append(list(get()))
        for k, row in enumerate(inputs):
            buf[:] = row
            put()
            step = k
            f.do_step(k * h, h)
            rows.append(list(get()))
        step = None
    except FmuError as exc:
        msg = str(exc)
        try:
            rows.append(list(f.real_getter(OUT)()))
        except FmuError:
            pass
    finally:
        f.close()
    return {"message": msg, "step": step, "rows": rows, "fatal": f.fatal}


def many_loads(fmus: list[str], rounds: int) -> dict:
    """Load, run and free several FMUs repeatedly in one process (module names, ref counts)."""
    finals = []
    for _ in range(rounds):
        opened = [Fmu(p, name=f"{Path(p).stem}_{i}") for i, p in enumerate(fmus)]
        for f in opened:
            f.instantiate(0.0)
            f.initialise({"tau_u": 50.0})
        for k in range(20):
            for f in opened:
                f.do_step(k * 0.05, 0.05)
        finals.append([f.get(["x", "m33"]) for f in opened])
        for f in opened:
            f.close()
    return {"finals": finals}


def libcosim(fmu: str, inputs_const: dict, n_steps: int, h: float = 0.05) -> dict:
    """Run one plant FMU under libcosimpy (OSP) with constant inputs set as initial values."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(round(h * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(Path(fmu).resolve()), instance_name="plant"))
    vrs = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    for n, val in inputs_const.items():
        ex.real_initial_value(idx, vrs[n], float(val))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.step(n_steps)
    vals = obs.last_real_values(idx, [vrs[n] for n in OUT])
    return {"final": list(vals)}


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    result = globals()[name](**kwargs)
    print("@@RESULT@@" + json.dumps(result, allow_nan=True))
    exit_process(0)  # see orchestrator.interrupt.exit_process
