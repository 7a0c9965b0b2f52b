"""libcosim (libcosimpy) as a host of one FMU: what a libcosim user's script does, in its own process.

usage: ``python interop/hosts/libcosim_host.py REQUEST_JSON`` with ``{"fmu", "start", "integers", "outputs",
"vrs", "steps", "h"}`` (an :class:`interop.hosts.exercise.Exercise` as JSON).  It loads the FMU, sets the start
values, steps it one step at a time, prints one JSON line ``{"time": [...], "rows": [...]}`` (the outputs
after each step) and returns normally from the interpreter (no ``os._exit``): the exit is the host's.
Only libcosimpy is imported (not this repository's packages).
"""

import json
import sys

from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave


def main(request: dict) -> int:
    log_output_level(CosimLogLevel.ERROR)
    h_ns = int(round(request["h"] * 1e9))
    ex = CosimExecution.from_step_size(step_size=h_ns)
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=request["fmu"], instance_name="m"))
    vrs = request["vrs"]
    for name, value in request["start"].items():
        if name in request["integers"]:
            ex.integer_initial_value(idx, vrs[name], int(value))
        else:
            ex.real_initial_value(idx, vrs[name], float(value))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    refs = [vrs[n] for n in request["outputs"]]
    time, rows = [], []
    for k in range(1, request["steps"] + 1):
        if not ex.step(1):
            print(f"libcosim: step {k} failed", file=sys.stderr)
            return 5
        time.append(k * h_ns * 1e-9)
        rows.append(list(obs.last_real_values(idx, refs)))
    print(json.dumps({"time": time, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main(json.loads(sys.argv[1])))
