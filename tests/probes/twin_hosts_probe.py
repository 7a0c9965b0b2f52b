"""Our master (and FMPy's simulate_fmu, libcosim, ecospy) on the native twins, in a fresh interpreter, for
tests/interop/test_native_twin_hosts.py.  Usage: ``[name, {kwargs}]`` on stdin; prints @@RESULT@@<json>.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def master_single(runs: list[dict]) -> list[dict]:
    """Each ``{"fmu", "steps", "h", "inputs", "outputs"}`` alone in our master (inputs as values set before
    initialisation, held constant): the outputs' columns, rows t_0 .. t_n."""
    from orchestrator.cosim.master import CoSimulation

    out = []
    for r in runs:
        cosim = CoSimulation({"c": r["fmu"]}, parameters={"c": r["inputs"]})
        try:
            res = cosim.run(r["steps"] * r["h"], r["h"], record={"c": r["outputs"]})
        finally:
            cosim.close()
        assert res.complete, res.error
        out.append({n: res[f"c.{n}"].tolist() for n in r["outputs"]})
    return out


def master_loop(plant: str, controller: str, trajectory: str, ordering: str = "gauss-seidel",
                t_final: float | None = None, x0: list | None = None) -> dict:
    """The scenario on the native twins (native_scenario) through our master: every recorded column."""
    from orchestrator.cosim.native import native_scenario
    from orchestrator.cosim.plan import plan_scenario
    from orchestrator.model.scenario import Scenario

    sc = native_scenario(Scenario(plant=plant, controller=controller, trajectory=trajectory, ordering=ordering,
                                  t_final=t_final, x0=tuple(x0) if x0 is not None else None))
    plan = plan_scenario(sc)
    cosim = plan.cosimulation()
    try:
        res = cosim.run(plan.scenario.final_time, plan.scenario.h, ordering=ordering)
    finally:
        cosim.close()
    assert res.complete, res.error
    return {"columns": res.columns, "values": res.values.tolist(), "paths": {k: str(v) for k, v in plan.paths.items()}}


def fmpy_simulate(fmu: str, start_values: dict) -> dict:
    """``fmpy.simulate_fmu`` (what ``fmpy simulate`` runs) on ``fmu``: every recorded column."""
    from fmpy import simulate_fmu

    res = simulate_fmu(fmu, start_values=start_values)
    return {n: res[n].tolist() for n in res.dtype.names}


def systems(folder: str, t_final: float) -> dict:
    """The native paper loop written as OSP and SSD files: libcosim (OSP) and ecospy (SSD, one parameter set)
    against our Jacobi master on the same native FMUs (all recorded plant and controller columns)."""
    from orchestrator.cosim.native import native_scenario
    from orchestrator.model.scenario import Scenario
    from orchestrator.systems.ecos import run_ecos, unify_parameter_sets
    from orchestrator.systems.libcosim import run_libcosim
    from orchestrator.systems.structure import spec_from_scenario, write_osp, write_ssd
    from plant_fmu.initial_state import PAPER_INITIAL_STATE

    # from psi0 = pi/4, as tests/probes/interop_probe.py (where the stated tolerances were measured)
    sc = native_scenario(Scenario(t_final=t_final, ordering="jacobi", x0=PAPER_INITIAL_STATE))
    spec = spec_from_scenario(sc)
    n = int(round(t_final / sc.h))
    record = {"plant": ["x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied"],
              "controller": ["tau_u", "tau_r", "S1", "S2"]}
    lc = run_libcosim(write_osp(spec, folder + "/osp"), n, record)
    ssd = unify_parameter_sets(write_ssd(spec, folder + "/ssd"))
    ec = run_ecos(ssd.parent, n, record)
    m = master_loop(sc.plant, sc.controller, sc.trajectory, "jacobi", t_final, list(sc.x0))
    cols = [f"{c}.{v}" for c, vs in record.items() for v in vs]
    master = {c: np.array(m["values"])[:, m["columns"].index(c)] for c in cols}
    return {"libcosim": {c: float(np.abs(master[c][1:] - lc[c]).max()) for c in cols},
            "ecospy": {c: float(np.abs(master[c][1:] - ec[c]).max()) for c in cols},
            "scale": {c: float(np.abs(master[c]).max()) for c in cols},
            "master": {c: master[c].tolist() for c in cols}, "ssd": str(ssd),
            "components": {k: str(v) for k, v in spec.components.items()}}


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    print("@@RESULT@@" + json.dumps(globals()[name](**kwargs)))
    exit_process(0)  # see orchestrator.interrupt.exit_process
