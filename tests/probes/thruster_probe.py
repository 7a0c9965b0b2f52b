"""The thruster FMU (interop/thruster) under FMPy's Model Exchange simulation, in Co-Simulation, and in
our loop; run in its own interpreter (tests/helpers.py::probe)."""

from __future__ import annotations

import json
import sys

import numpy as np

from plant_fmu.initial_state import PAPER_INITIAL_STATE

OUT = ["tau_u", "thrust_u", "on_u", "switches_u", "t_switch_u", "tau_r", "thrust_r", "on_r", "switches_r",
       "t_switch_r"]


def me_events(fmu: str, start_values: dict, stop_time: float, rtol: float = 1e-10) -> dict:
    """FMPy's own ME simulation (CVode, event location) with constant commands; the times at which
    on_u / on_r changed (recorded at the events) and the final values."""
    from fmpy import simulate_fmu

    res = simulate_fmu(fmu, fmi_type="ModelExchange", solver="CVode", relative_tolerance=rtol, stop_time=stop_time,
                       record_events=True, start_values=start_values, output=OUT)
    out = {"final": {k: float(res[k][-1]) for k in OUT}}
    for ch in ("u", "r"):
        on = res[f"on_{ch}"]
        out[f"switch_times_{ch}"] = [float(res["time"][i]) for i in range(1, len(on)) if on[i] != on[i - 1]]
    return out


def cs_events(fmu: str, start_values: dict, n_steps: int, h: float = 0.05) -> dict:
    """Co-Simulation with constant commands: every t_switch and the final values."""
    from orchestrator.fmu import Fmu

    with Fmu(fmu) as f:
        f.instantiate(0.0)
        f.initialise(start_values)
        seen = {"u": [], "r": []}
        rows = []
        for k in range(n_steps):
            f.do_step(k * h, h)
            vals = dict(zip(OUT, f.get(OUT)))
            rows.append(vals)
            for ch in ("u", "r"):
                t = vals[f"t_switch_{ch}"]
                if t >= 0 and (not seen[ch] or seen[ch][-1] != t):
                    seen[ch].append(t)
    return {"switch_times_u": seen["u"], "switch_times_r": seen["r"], "final": rows[-1]}


def loop_with_thruster(thruster: str, lags: list, t_final: float = 80.0, plant: str = "cranger.fmu",
                       default_run: bool = True) -> dict:
    """Our loop (paper default case) without and with the thruster: per lag T (no dead-band, no rate
    limit) the largest deviation of x, y, psi from the loop without it; and one run with the thruster's
    default parameters (lag, rate limit, dead-band)."""
    from interop.thruster.loop import thruster_cosimulation
    from orchestrator.cosim.plan import build_cosimulation
    from orchestrator.model.scenario import Scenario

    sc = Scenario(plant=plant, t_final=t_final)
    base_sim, _ = build_cosimulation(sc)
    try:
        base = base_sim.run(t_final, sc.h)
    finally:
        base_sim.close()
    cols = ["plant.x", "plant.y", "plant.psi"]
    out = {"lags": {}}

    def run(cosim: object) -> object:
        # our master records Real outputs only: leave the thruster's Integer outputs (on_*, switches_*) out
        record = {n: [v for v in f.names("output") if f.variable(v).type == "Real"] for n, f in cosim.fmus.items()}
        try:
            r = cosim.run(t_final, sc.h, record=record)
        finally:
            cosim.close()
        assert r.complete, r.error
        return r

    for T in lags:
        params = {"T_u": T, "T_r": T, "rate_u": 1e12, "rate_r": 1e12, "deadband_u": 0.0, "deadband_r": 0.0}
        r = run(thruster_cosimulation(sc, thruster, params)[0])
        out["lags"][repr(T)] = max(float(np.abs(r[c] - base[c]).max()) for c in cols)
    if default_run:
        r = run(thruster_cosimulation(sc, thruster)[0])
        out["default"] = {"switches_u": len(set(r["thruster.t_switch_u"].tolist()) - {-1.0}),
                          "switches_r": len(set(r["thruster.t_switch_r"].tolist()) - {-1.0}),
                          "final_error": float(np.hypot(r["controller.x_e"][-1], r["controller.y_e"][-1])),
                          "base_final_error": float(np.hypot(base["controller.x_e"][-1], base["controller.y_e"][-1])),
                          "max_dev": max(float(np.abs(r[c] - base[c]).max()) for c in cols),
                          "cmd_vs_applied": float(np.abs(r["thruster.tau_u"] - r["controller.tau_u"]).max()),
                          # row k: thruster after its step to t_k + h; plant.tau_u_applied of row k + 1: what the
                          # plant applied over [t_k, t_k + h]
                          "plant_gets_thrust": float(np.abs(r["plant.tau_u_applied"][1:-1]
                                                            - np.clip(r["thruster.tau_u"][:-2], -120, 120)).max())}
    return out


def me_loop_vs_cs_loop(thruster: str, t_final: float = 40.0, rtol: float = 1e-10) -> dict:
    """The loop with the thruster's default parameters, the thruster once as co-simulation (its closed-form
    step) and once as Model Exchange under our master's CVode: the largest differences and the switches."""
    from interop.thruster.loop import thruster_cosimulation
    from orchestrator.fmu.solvers import SolverOptions
    from orchestrator.model.scenario import Scenario

    sc = Scenario(t_final=t_final, x0=PAPER_INITIAL_STATE)  # the stated tolerances were measured from pi/4
    runs = {}
    for label, solver in (("cs", None), ("me", SolverOptions("cvode", rtol))):
        cosim, _ = thruster_cosimulation(sc, thruster, solver=solver)
        interface = cosim.fmus["thruster"].interface
        record = {n: [v for v in f.names("output") if f.variable(v).type == "Real"] for n, f in cosim.fmus.items()}
        try:
            r = cosim.run(t_final, sc.h, record=record)
        finally:
            cosim.close()
        assert r.complete, r.error
        runs[label] = (r, interface)
    (cs, cs_if), (me, me_if) = runs["cs"], runs["me"]
    cols = ["plant.x", "plant.y", "plant.psi", "thruster.tau_u", "thruster.tau_r"]
    return {"interfaces": [cs_if, me_if],
            "max_diff": {c: float(np.abs(me[c] - cs[c]).max()) for c in cols},
            "switch_times_cs": sorted(set(cs["thruster.t_switch_u"].tolist()) - {-1.0}),
            "switch_times_me": sorted(set(me["thruster.t_switch_u"].tolist()) - {-1.0})}


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    print("@@RESULT@@" + json.dumps(globals()[name](**kwargs)))
    exit_process(0)
