"""The paper's loop written as an SSP system for ecos's program, and our Jacobi master's run of it, in its own
interpreter (tests/helpers.py::probe)."""

from __future__ import annotations

import json
import sys

from orchestrator.cosim.plan import build_cosimulation
from orchestrator.model.scenario import Scenario
from orchestrator.systems.ecos import unify_parameter_sets
from orchestrator.systems.structure import spec_from_scenario, write_ssd


def paper_system(folder: str, t_final: float) -> dict:
    """``folder/SystemStructure.ssd`` of the default scenario (four PythonFMU FMUs, one parameter-set name) and
    our master's Jacobi run of it: every recorded column, row 0 after initialisation."""
    sc = Scenario(t_final=t_final)
    ssd = unify_parameter_sets(write_ssd(spec_from_scenario(sc), folder))
    cosim, _ = build_cosimulation(Scenario(ordering="jacobi", t_final=t_final))
    try:
        r = cosim.run(t_final, sc.h, ordering="jacobi")
    finally:
        cosim.close()
    return {"ssd": str(ssd), "master": {c: r[c].tolist() for c in ["time", *r.columns]}}


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    print("@@RESULT@@" + json.dumps(globals()[name](**kwargs)))
    exit_process(0)
