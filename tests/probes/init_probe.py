"""Our PythonFMU FMUs in Initialization Mode, through FMPy's own FMU2Slave (as a third-party host drives them).

Usage: echo '["outputs", {...kwargs}]' | python init_probe.py; prints @@RESULT@@<json>.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from typing import Any

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from orchestrator import interrupt


def outputs(fmu: str, sequences: list[list[list[Any]]]) -> dict[str, Any]:
    """Each sequence on a fresh instance: ``["set", {name: value}]`` / ``["enter"]`` / ``["exit"]`` /
    ``["step", h]`` in order, then every output read; returns them per sequence (and each instance's status)."""
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    kind = {v.name: v.type for v in md.modelVariables}
    outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    unzipped = extract(fmu, tempfile.mkdtemp(prefix="iqv_init_"))
    results = []
    for seq in sequences:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="probe")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        t = 0.0
        for op in seq:
            if op[0] == "set":
                for name, value in op[1].items():
                    if kind[name] == "Integer":
                        slave.setInteger([vr[name]], [int(value)])
                    else:
                        slave.setReal([vr[name]], [float(value)])
            elif op[0] == "enter":
                slave.enterInitializationMode()
            elif op[0] == "exit":
                slave.exitInitializationMode()
            elif op[0] == "step":
                slave.doStep(t, op[1])
                t += op[1]
        results.append(dict(zip(outs, slave.getReal([vr[n] for n in outs]))))
        slave.terminate()
        slave.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)
    return {"outputs": results}


if __name__ == "__main__":
    name, kwargs = json.loads(sys.stdin.read())
    result = globals()[name](**kwargs)
    print("@@RESULT@@" + json.dumps(result), flush=True)
    interrupt.exit_process(0)
