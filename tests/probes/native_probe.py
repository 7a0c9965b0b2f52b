"""The native plant FMU (<vehicle>_me.fmu) through FMPy's Model Exchange API, in its own interpreter.

Run by tests/plant/test_native_plant.py with tests/helpers.py::probe: JSON arguments on stdin, one
``@@RESULT@@<json>`` line on stdout.
"""

from __future__ import annotations

import json
import math
import shutil
import sys

import numpy as np

STATES = ("x", "y", "psi", "u", "v", "r")
INPUTS = ("tau_u", "tau_r", "f_u", "f_v", "f_r")


def me_inputs(t: float, scale: float = 1.0) -> list[float]:
    """Time-varying inputs [tau_u, tau_r, f_u, f_v, f_r] at t (tau_u, tau_r cross the C-Ranger limits)."""
    return [scale * (60.0 + 75.0 * math.sin(0.3 * t)), scale * (30.0 * math.sin(0.2 * t) + 10.0 * math.cos(0.05 * t)),
            15.0 + 3.0 * math.sin(0.05 * t), 5.0 * math.sin(0.02 * t) - 1.5 * math.cos(0.01 * t),
            5.0 * math.sin(0.02 * t) + math.cos(0.04 * t)]


def derivatives_at_random_states(fmu: str, n: int, seed: int, s23: int = 1) -> dict:
    """Set random states and inputs through fmi2SetContinuousStates / fmi2SetReal, read fmi2GetDerivatives
    and the outputs; return them with the model functions' values for the same points."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model, fmi2Real

    from plant_fmu.model import VesselDynamics, rhs, saturate
    from plant_fmu.vehicles import load_vehicle

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(fmu)
    model = FMU2Model(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.modelExchange.modelIdentifier,
                      instanceName="me")
    model.instantiate()
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.setInteger([vr["s23"]], [s23])
    model.exitInitializationMode()
    model.newDiscreteStates()
    model.enterContinuousTimeMode()
    p = load_vehicle(md.modelName.removesuffix("_me"))
    dyn = VesselDynamics(p, s23)
    rng = np.random.default_rng(seed)
    out_names = ("tau_u_applied", "tau_r_applied", "zeta1", "zeta2", "zeta3", "delta_zeta1", "delta_zeta2",
                 "K", "K1", "K2", "K3")
    fmu_d, ref_d, mat_d, fmu_o, ref_o = [], [], [], [], []
    for _ in range(n):
        state = rng.normal(0.0, 1.0, 6) * [20.0, 20.0, 3.0, 1.5, 0.5, 0.4]
        forces = rng.normal(0.0, 1.0, 5) * [2.0 * p.tau_u_max, 2.0 * p.tau_r_max, 20.0, 20.0, 5.0]
        model.setTime(0.0)
        model.setContinuousStates((fmi2Real * 6)(*state), 6)
        model.setReal([vr[k] for k in INPUTS], forces.tolist())
        dx = (fmi2Real * 6)()
        model.getDerivatives(dx, 6)
        fmu_d.append(list(dx))
        fmu_o.append(list(model.getReal([vr[k] for k in out_names])))
        tu, tr = saturate(forces[0], p.tau_u_max), saturate(forces[1], p.tau_r_max)
        ref_d.append(list(dyn.derivatives(state[2], state[3], state[4], state[5],
                                          tu + forces[2], forces[3], tr + forces[4])))
        mat_d.append(rhs(0.0, state, p, (tu, 0.0, tr), forces[2:], s23).tolist())
        z1, z2, z3, K, K1, K2, K3 = dyn.observe(*state[3:])
        ref_o.append([tu, tr, z1, z2, z3, z1 - state[3], z2 - state[4], K, K1, K2, K3])
    der_vars = list(model.getReal([vr[f"der({s})"] for s in STATES]))
    model.terminate()
    model.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return {"fmu": fmu_d, "scalar": ref_d, "matrix": mat_d, "fmu_outputs": fmu_o, "ref_outputs": ref_o,
            "der_variables": der_vars, "last": fmu_d[-1]}


def me_under_cvode(fmu: str, t_final: float, rtol: float, state0: list, s23: int = 1, n_out: int = 1600) -> dict:
    """Integrate the native plant's Model Exchange interface with FMPy's CVode (BDF, ``rtol``).

    The inputs :func:`me_inputs` are set at every right-hand-side and root-function evaluation
    (FMPy's own ``simulate_fmu`` sets continuous inputs only at output points, which makes them
    piecewise constant for the integrator), through the ``set_time`` callback that CVode calls
    first.  At a root of an event indicator (a saturation kink) the FMU goes through Event Mode
    and CVode is restarted there, as FMPy's ``simulate_fmu`` does.
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model, fmi2Real
    from fmpy.sundials import CVodeSolver

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(fmu)
    model = FMU2Model(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.modelExchange.modelIdentifier,
                      instanceName="cvode")
    model.instantiate()
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.setReal([vr[k + "0"] for k in STATES], [float(v) for v in state0])
    model.setInteger([vr["s23"]], [s23])
    model.exitInitializationMode()
    model.newDiscreteStates()
    model.enterContinuousTimeMode()
    in_vrs = [vr[k] for k in INPUTS]
    calls = [0]

    def set_time(t: float) -> None:
        model.setTime(t)
        model.setReal(in_vrs, me_inputs(t))
        calls[0] += 1

    class Inputs:  # what CVodeSolver's root function calls
        apply = staticmethod(lambda t: model.setReal(in_vrs, me_inputs(t)))

    set_time(0.0)
    solver = CVodeSolver(nx=6, nz=md.numberOfEventIndicators, get_x=model.getContinuousStates,
                         set_x=model.setContinuousStates,
                         get_dx=model.getDerivatives, get_z=model.getEventIndicators,
                         get_nominals=model.getNominalsOfContinuousStates, set_time=set_time, input=Inputs(),
                         startTime=0.0, maxStep=t_final / 50.0, relativeTolerance=rtol, maxNumSteps=100000)
    x = (fmi2Real * 6)()
    out_vrs = [vr[k] for k in STATES] + [vr["tau_u_applied"], vr["tau_r_applied"]]
    times, rows = [0.0], [list(model.getReal(out_vrs))]
    t, events = 0.0, []
    for k in range(1, n_out + 1):
        t_out = t_final * k / n_out
        while True:
            root, _, t = solver.step(t, t_out)
            set_time(t)
            if not root:
                break
            events.append(t)
            model.enterEventMode()
            model.newDiscreteStates()
            model.enterContinuousTimeMode()
            solver.reset(t)
        model.getContinuousStates(x, 6)
        times.append(t)
        rows.append(list(model.getReal(out_vrs)))
    model.terminate()
    model.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    rows_a = np.array(rows)
    return {"time": times, "states": rows_a[:, :6].tolist(), "applied": rows_a[:, 6:].tolist(),
            "rhs_calls": calls[0], "events": events}


def cs_run(fmu: str, inputs: list, params: dict, outputs: list, h: float = 0.05) -> list:
    """Co-Simulation through orchestrator.fmu.Fmu: rows of ``outputs`` after initialisation and each step;
    ``inputs`` rows are [tau_u, tau_v, tau_r, f_u, f_v, f_r] (tau_v dropped: no sway actuator)."""
    from orchestrator.fmu import Fmu

    with Fmu(fmu) as f:
        f.instantiate(0.0)
        f.initialise(params)
        get = f.real_getter(outputs)
        put, buf = f.real_setter(INPUTS)
        rows = [list(get())]
        for k, (tu, _tv, tr, fu, fv, fr) in enumerate(inputs):
            buf[:] = [tu, tr, fu, fv, fr]
            put()
            f.do_step(k * h, h)
            rows.append(list(get()))
    return rows


def state_round_trip(fmu: str, n: int = 100) -> dict:
    """Co-Simulation: get/set/serialize the FMU state and fmi2Reset; returns the trajectories to compare."""
    from orchestrator.fmu import Fmu, FmuError

    with Fmu(fmu) as f:
        f.instantiate(0.0)
        f.initialise({"u0": 0.4, "r0": 0.05})
        names = list(STATES) + ["tau_u_applied", "K"]
        initial = f.get(names)
        f.set({"tau_u": 500.0, "tau_r": -10.0, "f_v": 3.0})
        for k in range(n):
            f.do_step(k * 0.05, 0.05)
        state = f.get_state()
        blob = f.serialize_state(state)
        f.free_state(state)
        for k in range(n, 2 * n):
            f.do_step(k * 0.05, 0.05)
        first = f.get(names)
        restored = f.deserialize_state(blob)
        f.set_state(restored)
        f.free_state(restored)
        for k in range(n, 2 * n):
            f.do_step(k * 0.05, 0.05)
        second = f.get(names)
        try:
            f.deserialize_state(blob[:-1])
            corrupt = ""
        except FmuError as exc:
            corrupt = str(exc)
        f.reset()
        f.initialise({"u0": 0.4, "r0": 0.05})
        after_reset = f.get(names)
    return {"initial": initial, "first": first, "second": second, "after_reset": after_reset,
            "corrupt": corrupt, "size": len(blob)}


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    result = globals()[name](**kwargs)
    print("@@RESULT@@" + json.dumps(result, default=lambda o: None if isinstance(o, float) and math.isnan(o) else o))
    exit_process(0)
