"""Our master (:class:`orchestrator.cosim.master.CoSimulation`) on each FMU alone: the reference every host is
held to.

usage: ``python -m interop.hosts.master_host < REQUESTS_JSON``, a list of requests as
:mod:`interop.hosts.libcosim_host` takes them; all FMUs run one after the other in this one process (each
loaded, run and freed; our FMUs load side by side, docs/design.md trap F1).  Prints one JSON line per
request, ``{"fmu", "time", "rows"}`` (row 0 after initialisation) or ``{"fmu", "error"}``, and ends with
:func:`orchestrator.interrupt.exit_process` as our commands do.
"""

from __future__ import annotations

import json
import sys
from typing import Any


def run_one(request: dict[str, Any]) -> dict[str, Any]:
    from orchestrator.cosim.master import CoSimulation
    from orchestrator.errors import IqvError

    try:
        with CoSimulation({"m": request["fmu"]}, parameters={"m": request["start"]}) as cosim:
            res = cosim.run(request["steps"] * request["h"], request["h"], record={"m": request["outputs"]})
    except IqvError as exc:
        return {"fmu": request["fmu"], "error": str(exc)}
    if not res.complete:
        return {"fmu": request["fmu"], "error": str(res.error)}
    return {"fmu": request["fmu"], "time": res.time.tolist(), "rows": res.values.tolist()}


def main(requests: list[dict[str, Any]]) -> int:
    for request in requests:
        print(json.dumps(run_one(request)), flush=True)
    return 0


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    exit_process(main(json.load(sys.stdin)))
