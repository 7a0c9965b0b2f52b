"""libcosim against our master, run in its own interpreter (tests/helpers.py::probe)."""

from __future__ import annotations

import json
import sys

import numpy as np

from orchestrator.cosim.plan import build_cosimulation
from orchestrator.model.scenario import Scenario
from orchestrator.systems.libcosim import run_libcosim
from orchestrator.systems.structure import spec_from_scenario, write_osp, write_ssd
from plant_fmu.initial_state import PAPER_INITIAL_STATE

COLS = {"plant": ["x", "y", "psi", "u", "r", "tau_u_applied", "tau_r_applied"],
        "controller": ["tau_u", "tau_r", "S1", "S2"]}


def libcosim_vs_master(folder: str, t_final: float = 80.0) -> dict:
    sc = Scenario(x0=PAPER_INITIAL_STATE)  # the stated tolerances were measured from psi0 = pi/4
    spec = spec_from_scenario(sc)
    n = int(round(t_final / sc.h))
    lc = run_libcosim(write_osp(spec, folder + "/osp"), n, COLS)
    lc_ssd = run_libcosim(write_ssd(spec, folder + "/ssd"), n, COLS)
    out = {"ssd_vs_osp": max(float(np.abs(lc[c] - lc_ssd[c]).max()) for c in lc if c != "time")}
    for ordering in ("jacobi", "gauss-seidel"):
        cosim, _ = build_cosimulation(Scenario(ordering=ordering, t_final=t_final, x0=PAPER_INITIAL_STATE))
        try:
            r = cosim.run(t_final, sc.h, ordering=ordering)
        finally:
            cosim.close()
        # libcosim's rows are the values after steps 1..n; ours hold t_0..t_n
        out[ordering.replace("-", "_")] = {c: float(np.abs(r[c][1:] - lc[c]).max()) for c in lc if c != "time"}
    out["scale"] = {c: float(np.abs(lc[c]).max()) for c in lc if c != "time"}
    return out


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    print("@@RESULT@@" + json.dumps(globals()[name](**kwargs)))
    exit_process(0)  # see orchestrator.interrupt.exit_process
