"""Cross-check runs: the native C vessel FMU and our PythonFMU plant FMU through FMPy, and the model functions.

FMU runs are meant to be done in a fresh interpreter (``python -m interop.crosscheck``
with a JSON request on stdin, one ``@@RESULT@@<json>`` line on stdout), so that a
crash or a module clash of a loaded FMU cannot reach the caller.  The request is
``{"task": "run" | "bad", ...}``, the keyword arguments of :func:`run` or :func:`bad`.

Input rows are always in the *common* order of :data:`COMMON_INPUTS`
``[tau_u, tau_v, tau_r, f_u, f_v, f_r]`` and mapped per FMU: for the native FMU to
``force[1..3]`` / ``disturbance[1..3]`` (``force[2]`` = tau_v is ignored by the
model), for our plant to ``tau_u, tau_r, f_u, f_v, f_r`` (tau_v dropped).
Output rows are ``[x, y, psi, u, v, r, tau_u_applied, tau_r_applied]`` in SI
units (the native FMU's degrees are converted here), row 0 after initialisation.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

COMMON_INPUTS = ("tau_u", "tau_v", "tau_r", "f_u", "f_v", "f_r")
STATE = ("x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied")

NATIVE: dict[str, tuple[Any, ...]] = {
    "inputs": ("force[1]", "force[2]", "force[3]", "disturbance[1]", "disturbance[2]", "disturbance[3]"),
    "input_columns": (0, 1, 2, 3, 4, 5),
    "outputs": ("position[1]", "position[2]", "position[3]", "velocity[1]", "velocity[2]", "velocity[3]",
                "appliedForce[1]", "appliedForce[3]"),
    "degrees": (2, 5),  # output columns in deg / deg/s
}
PLANT: dict[str, tuple[Any, ...]] = {
    "inputs": ("tau_u", "tau_r", "f_u", "f_v", "f_r"),
    "input_columns": (0, 2, 3, 4, 5),
    "outputs": STATE,
    "degrees": (),
}


def kind_of(md_variables: Sequence[str]) -> dict[str, Any]:
    """The variable mapping for an FMU from its variable names (native if it has ``position[1]``)."""
    return NATIVE if "position[1]" in md_variables else PLANT


def prescribed_inputs(n: int, h: float = 0.05, scale_u: float = 1.0, scale_r: float = 1.0) -> list[list[float]]:
    """Time-varying common input rows; tau_u and tau_r exceed the C-Ranger limits (120 N, 32 N m) at times."""
    rows = []
    for k in range(n):
        t = k * h
        rows.append([scale_u * (60.0 + 75.0 * math.sin(0.3 * t)),
                     25.0 * math.sin(0.1 * t),                      # tau_v: no sway actuator, must be ignored
                     scale_r * (30.0 * math.sin(0.2 * t) + 10.0 * math.cos(0.05 * t)),
                     15.0 + 3.0 * math.sin(0.05 * t),
                     5.0 * math.sin(0.02 * t) - 1.5 * math.cos(0.01 * t),
                     5.0 * math.sin(0.02 * t) + math.cos(0.04 * t)])
    return rows


def model_trajectory(vehicle: str, inputs: Sequence[Sequence[float]], state0: Sequence[float],
                     h: float = 0.05, n_substeps: int = 10, s23: int = 1) -> list[list[float]]:
    """The same run with the model functions (plant_fmu.model.VesselDynamics + saturate), no FMU."""
    from plant_fmu.model import VesselDynamics, saturate
    from plant_fmu.vehicles import load_vehicle

    p = load_vehicle(vehicle)
    dyn = VesselDynamics(p, s23)
    state = tuple(float(x) for x in state0)
    rows = [[*state, 0.0, 0.0]]
    for tu, _tv, tr, fu, fv, fr in inputs:
        tu_s, tr_s = saturate(tu, p.tau_u_max), saturate(tr, p.tau_r_max)
        state = dyn.step(state, tu_s + fu, fv, tr_s + fr, h, n_substeps)
        rows.append([*state, tu_s, tr_s])
    return rows


def native_parameters(state0: Sequence[float], **extra: float) -> dict[str, float]:
    """Initial-state parameters of the native FMU (heading and yaw rate converted to degrees)."""
    x, y, psi, u, v, r = state0
    out = {"initialPosition[1]": x, "initialPosition[2]": y, "initialPosition[3]": math.degrees(psi),
           "initialVelocity[1]": u, "initialVelocity[2]": v, "initialVelocity[3]": math.degrees(r)}
    out.update(extra)
    return out


def plant_parameters(state0: Sequence[float], **extra: float) -> dict[str, float]:
    out = dict(zip(("x0", "y0", "psi0", "u0", "v0", "r0"), state0))
    out.update(extra)
    return out


def run(fmu: str, inputs: Sequence[Sequence[float]], params: dict[str, float] | None = None,
        h: float = 0.05, logging: bool = True) -> dict[str, Any]:
    """Run ``fmu`` through FMPy (orchestrator.fmu.Fmu) with one common input row per step.

    Returns ``{"rows": [[x, y, psi, u, v, r, tau_u_applied, tau_r_applied]...], "us_per_step",
    "log": [[status, message]...]}``.
    """
    from orchestrator.fmu import Fmu

    with Fmu(fmu) as f:
        k = kind_of(f.names())
        f.instantiate(0.0)
        f.initialise(params or {})
        get = f.real_getter(k["outputs"])
        put, buf = f.real_setter(k["inputs"])
        cols = k["input_columns"]
        raw = [list(get())]
        t0 = time.perf_counter()
        for i, row in enumerate(inputs):
            buf[:] = [float(row[c]) for c in cols]
            put()
            f.do_step(i * h, h)
            raw.append(list(get()))
        elapsed = time.perf_counter() - t0
        log = [[e.status, e.text] for e in f.log]
    rows = [[math.radians(v) if j in k["degrees"] else v for j, v in enumerate(r)] for r in raw]
    return {"rows": rows, "raw": raw, "us_per_step": 1e6 * elapsed / max(len(inputs), 1), "log": log}


def bad(fmu: str, params: dict[str, float] | None = None, inputs: Sequence[Sequence[float]] = (),
        h: float = 0.05, after_init: dict[str, float] | None = None) -> dict[str, Any]:
    """Try a run that should fail; report where, with which message (``FmuError`` text) and the log."""
    from orchestrator.fmu import Fmu, FmuError

    where, message = None, ""
    with Fmu(fmu) as f:
        k = kind_of(f.names())
        try:
            where = "instantiate"
            f.instantiate(0.0)
            where = "initialise"
            f.initialise(params or {})
            where = "set after initialisation"
            if after_init:
                f.set(after_init)
            for i, row in enumerate(inputs):
                where = f"step {i}"
                f.set({n: float(row[c]) for n, c in zip(k["inputs"], k["input_columns"])})
                f.do_step(i * h, h)
            where = None
        except FmuError as exc:
            message = str(exc)
        log = [[e.status, e.text] for e in f.log]
        fatal = f.fatal
    return {"where": where, "message": message, "log": log, "fatal": fatal}


def libcosim(fmu: str, inputs: dict[str, float], n_steps: int, h: float = 0.05,
             outputs: Sequence[str] = NATIVE["outputs"]) -> dict[str, Any]:
    """Run ``fmu`` under libcosimpy (the Open Simulation Platform's libcosim) with constant inputs."""
    from pathlib import Path

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(round(h * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(Path(fmu).resolve()), instance_name="vessel"))
    vrs = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    for name, value in inputs.items():
        ex.real_initial_value(idx, vrs[name], float(value))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    ok = ex.step(n_steps)
    return {"ok": bool(ok), "final": list(obs.last_real_values(idx, [vrs[n] for n in outputs]))}


TASKS: dict[str, Callable[..., dict[str, Any]]] = {"run": run, "bad": bad, "libcosim": libcosim}


def main() -> int:
    request = json.load(sys.stdin)
    task = TASKS[request.pop("task")]
    print("@@RESULT@@" + json.dumps(task(**request)))
    return 0


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    exit_process(main())  # see orchestrator.interrupt.exit_process
