"""ecos (ecospy) against our master, run in its own interpreter (tests/helpers.py::probe)."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

from orchestrator.cosim.master import CoSimulation
from orchestrator.cosim.plan import build_cosimulation
from orchestrator.model.scenario import Scenario
from orchestrator.systems.ecos import run_ecos, unify_parameter_sets
from orchestrator.systems.ssp import pack_ssp
from orchestrator.systems.structure import read_system, spec_from_scenario, write_osp, write_ssd

COLS = {"plant": ["x", "y", "psi", "u", "r", "tau_u_applied", "tau_r_applied"],
        "controller": ["tau_u", "tau_r", "S1", "S2"]}


def loop_vs_master(folder: str, t_final: float = 80.0, overrides: dict | None = None,
                   x0: list | None = None) -> dict:
    """Our loop written as SSD (as --write-system does) and packed as .ssp, run by ecos three ways
    (per-component parameter sets set through ecospy, one named set, the .ssp), against our Jacobi master."""
    kw = {"overrides": overrides or {}, **({"x0": tuple(x0)} if x0 else {})}
    sc = Scenario(**kw)
    spec = spec_from_scenario(sc)
    n = int(round(t_final / sc.h))
    ssd = write_ssd(spec, folder + "/ssd")
    write_osp(spec, folder + "/ssd")
    # a file with one parameter set per component (as other tools write them): ecos applies none of
    # them by itself, run_ecos sets the values through ecospy
    text = ssd.read_text()
    for comp in spec.components:
        text = text.replace('name="iqv-cosim"', f'name="{comp}-parameters"', 1)
    ssd.write_text(text)
    per_component = run_ecos(ssd.parent, n, COLS)
    ssp = pack_ssp(ssd, folder + "/loop.ssp")
    packed = run_ecos(ssp, n, COLS)
    shutil.copytree(ssd.parent, folder + "/named")
    unify_parameter_sets(Path(folder) / "named" / "SystemStructure.ssd")
    named = run_ecos(folder + "/named", n, COLS)
    cosim, _ = build_cosimulation(Scenario(ordering="jacobi", t_final=t_final, **kw))
    try:
        r = cosim.run(t_final, sc.h, ordering="jacobi")
    finally:
        cosim.close()
    cols = [c for c in per_component.columns if c != "time"]
    return {"jacobi": {c: float(np.abs(r[c][1:] - per_component[c]).max()) for c in cols},
            "scale": {c: float(np.abs(r[c]).max()) for c in cols},
            "named_vs_per_component": max(float(np.abs(named[c] - per_component[c]).max()) for c in cols),
            "ssp_vs_folder": max(float(np.abs(packed[c] - per_component[c]).max()) for c in cols),
            "how": [per_component.parameters, named.parameters, packed.parameters],
            "first_x": float(per_component["plant.x"][0]), "time_end": float(per_component["time"][-1])}


def native_system_vs_master(ssd: str, t_final: float, fmu_dirs: tuple[str, ...] = ()) -> dict:
    """A written system of native FMUs: ecospy in this process and our Jacobi master, all Real outputs.

    ``fmu_dirs``: the folders outside the system's own that its FMUs may come from (read_system refuses others).
    """
    spec = read_system(ssd, fmu_dirs)
    n = int(round(t_final / spec.h))
    cosim = CoSimulation({k: str(v) for k, v in spec.components.items()}, spec.connections, spec.parameters)
    try:
        record = {c: [v for v in f.names("output") if f.variable(v).type == "Real"] for c, f in cosim.fmus.items()}
        r = cosim.run(t_final, spec.h, ordering="jacobi", record=record)
    finally:
        cosim.close()
    e = run_ecos(Path(ssd).parent, n, record, fmu_dirs=fmu_dirs)
    cols = [c for c in e.columns if c != "time"]
    return {"master": {c: r[c].tolist() for c in cols}, "ecos_vs_master": max(float(np.abs(r[c][1:] - e[c]).max())
                                                                             for c in cols)}


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    print("@@RESULT@@" + json.dumps(globals()[name](**kwargs)))
    exit_process(0)
