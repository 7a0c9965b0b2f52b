"""The paper's closed loop through our master on PythonFMU FMUs and on their native twins, side by side in one
fresh interpreter, for tests/building/test_native_twins.py and benchmarks/bench_native_laws.py.

Usage: echo '<json request>' | python native_loop_probe.py; prints @@RESULT@@<json>.

Request: {"cases": [[vehicle, law, trajectory], ...], "t_final": s or null, "overrides": {"controller.k": ...},
"repeats": n, "plant": "native" | "python" (which plant the native set uses), "ordering": "gauss-seidel"}.
The native set is the scenario through orchestrator.cosim.native.native_scenario (the twins in fmus/native/,
as iqv-cosim --native runs them).  For each case both sets run once (or ``repeats`` times, interleaved, for
the timing); every recorded column is compared.  Reports per case: the largest absolute difference, the
largest difference relative to the column's own largest magnitude, the columns that differ at all, and the
best stepping time per step of each set [us].
"""

from __future__ import annotations

import json
import os
import sys
import time


def run(req: dict) -> dict:
    import dataclasses

    import numpy as np

    from orchestrator.cosim.native import native_scenario
    from orchestrator.cosim.plan import plan_scenario
    from orchestrator.model.scenario import Scenario

    out = []
    for vehicle, law, trajectory in req["cases"]:
        py = Scenario(plant=f"{vehicle}.fmu", controller=f"{law}.fmu", trajectory=trajectory,
                      t_final=req.get("t_final"), overrides=dict(req.get("overrides", {})),
                      ordering=req.get("ordering", "gauss-seidel"))
        nat = native_scenario(py)   # the one way a run chooses the twins (iqv-cosim --native, campaigns)
        if req.get("plant", "native") == "python":
            nat = dataclasses.replace(nat, plant=py.plant)
        plans = {"python": plan_scenario(py, build_missing=False), "native": plan_scenario(nat, build_missing=False)}
        assert plans["python"].parameters == plans["native"].parameters, "the two plans set different parameters"
        cosims = {k: p.cosimulation() for k, p in plans.items()}
        results, per_step, cpu = {}, {k: float("inf") for k in plans}, {k: float("inf") for k in plans}
        try:
            for _ in range(max(1, req.get("repeats", 1))):
                for k, cosim in cosims.items():
                    sc = plans[k].scenario
                    c0 = time.process_time()
                    res = cosim.run(sc.final_time, sc.h, ordering=sc.ordering)
                    steps = max(len(res.time) - 1, 1)
                    cpu[k] = min(cpu[k], (time.process_time() - c0) / steps * 1e6)
                    per_step[k] = min(per_step[k], res.wall_time / steps * 1e6)
                    results[k] = res
        finally:
            for cosim in cosims.values():
                cosim.close()
        a, b = results["python"], results["native"]
        assert a.columns == b.columns and a.complete and b.complete, (a.error, b.error)
        x, y = a.values, b.values
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        absd = np.where(same, 0.0, np.abs(x - y)).max(axis=0)
        scale = np.maximum(np.abs(x).max(axis=0), 1e-300)
        worst = int(np.argmax(absd / scale))
        out.append({"case": [vehicle, law, trajectory], "rows": len(a.time),
                    "max_abs": float(absd.max()), "max_scaled": float((absd / scale).max()),
                    "worst_column": a.columns[worst], "differing_columns": [c for c, d in zip(a.columns, absd) if d],
                    "bit_identical": bool(same.all() and np.array_equal(np.signbit(x), np.signbit(y))),
                    "us_per_step": per_step, "cpu_us_per_step": cpu,
                    "wall": {k: r.wall_time for k, r in results.items()},
                    "rms_e": {k: float(np.sqrt(np.mean((r["plant.x"] - r["reference.x_d"]) ** 2
                                                       + (r["plant.y"] - r["reference.y_d"]) ** 2)))
                              for k, r in results.items()}})
    return {"runs": out}


if __name__ == "__main__":
    request = json.loads(sys.stdin.read())
    if isinstance(request, list):   # tests/helpers.probe passes its arguments as a list
        request = request[0]
    result = run(request)
    sys.stdout.write("@@RESULT@@" + json.dumps(result) + "\n")
    sys.stdout.flush()
    os._exit(0)   # docs/design.md F14: never run the interpreter's exit with PythonFMU instances loaded
