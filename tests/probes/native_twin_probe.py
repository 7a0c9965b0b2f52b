"""A PythonFMU FMU and its native twin side by side in one fresh interpreter (FMPy), for
tests/building/test_native_twins.py.

Usage: echo '<json request>' | python native_twin_probe.py; prints @@RESULT@@<json> (a list of requests: a list
of results).

Request: {"python": fmu, "native": fmu, "steps": n, "h": 0.05, "seed": s, "settings": [{name: value}, ...],
"inputs": "random" | "none", "scale": {input: (lo, hi)}}.  For each settings dict both FMUs are instantiated, the
parameters set, initialised, and stepped ``steps`` times; before every step the same inputs (uniform in the
given ranges, from one seeded generator) are set in both.  Every output and every variable is read after
initialisation and after every step.  Reports per settings: the largest absolute and relative difference
per variable, the number of values that differ at all, the statuses of both FMUs and the error messages
with their log categories.
"""

from __future__ import annotations

import json
import os
import sys


def run(req: dict) -> dict:
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    messages: dict[str, list[str]] = {"py": [], "native": []}
    categories: dict[str, list[str]] = {"py": [], "native": []}

    def make_callbacks(tag: str):
        def logger(env, name, status, category, message):
            if status >= 3:   # error, fatal: the messages (and their log categories) the twins must agree on
                messages[tag].append(message.decode(errors="replace").replace("%%", "%"))
                categories[tag].append(category.decode(errors="replace"))
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        return cb

    callbacks = {"py": make_callbacks("py"), "c": make_callbacks("native")}

    def open_fmu(path: str, tag: str):
        md = read_model_description(path)
        d = extract(path)
        f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=tag)
        return md, f

    md_py, py = open_fmu(req["python"], "py")
    md_c, nat = open_fmu(req["native"], "native")
    reals = [v for v in md_py.modelVariables if v.type == "Real"]
    ints = [v for v in md_py.modelVariables if v.type == "Integer"]
    vr = {v.name: v.valueReference for v in md_py.modelVariables}
    vtype = {v.name: v.type for v in md_py.modelVariables}
    assert [(v.name, v.valueReference, v.causality) for v in md_py.modelVariables] == \
        [(v.name, v.valueReference, v.causality) for v in md_c.modelVariables]
    inputs = [v.name for v in md_py.modelVariables if v.causality == "input"]
    real_vrs, int_vrs = [v.valueReference for v in reals], [v.valueReference for v in ints]

    def read(f) -> list:
        return list(f.getReal(real_vrs)) + list(f.getInteger(int_vrs))

    rng = np.random.default_rng(req.get("seed", 0))
    scale = req.get("scale", {})
    out = []
    first = True
    for settings in req["settings"]:
        rows = {"py": [], "c": []}
        for m in (*messages.values(), *categories.values()):
            m.clear()
        status = {"py": "ok", "c": "ok"}
        for _tag, f in (("py", py), ("c", nat)):
            if first:
                f.instantiate(loggingOn=True, callbacks=callbacks[_tag])
            else:
                f.reset()
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            for name, value in settings.items():
                if vtype[name] == "Integer":
                    f.setInteger([vr[name]], [int(value)])
                else:
                    f.setReal([vr[name]], [float(value)])
            f.exitInitializationMode()
        first = False
        gen_state = rng.bit_generator.state
        for tag, f in (("py", py), ("c", nat)):
            rng.bit_generator.state = gen_state
            t = 0.0
            rows[tag].append(read(f))
            for k in range(req["steps"]):
                if req.get("inputs", "random") == "random" and inputs:
                    vals = [float(rng.uniform(*scale.get(n, (-1.0, 1.0)))) for n in inputs]
                    f.setReal([vr[n] for n in inputs], vals)
                try:
                    f.doStep(t, req["h"])
                except Exception as exc:  # noqa: BLE001  (a status other than OK: recorded, compared)
                    status[tag] = f"step {k}: {exc}"
                    break
                t = (k + 1) * req["h"]
                rows[tag].append(read(f))
        names = [v.name for v in reals] + [v.name for v in ints]
        a, b = np.array(rows["py"], dtype=float), np.array(rows["c"], dtype=float)
        n = min(len(a), len(b))
        a, b = a[:n], b[:n]
        diff = {}
        for j, name in enumerate(names):
            x, y = a[:, j], b[:, j]
            same = (x == y) | (np.isnan(x) & np.isnan(y))
            absd = float(np.max(np.abs(np.where(same, 0.0, x - y)))) if n else 0.0
            rel = float(np.max(np.where(same, 0.0, np.abs(x - y) / np.maximum(np.abs(x), 1e-300)))) if n else 0.0
            signs = int(np.sum(np.signbit(x) != np.signbit(y)))
            diff[name] = {"abs": absd, "rel": rel, "differ": int(np.sum(~same)), "signbits": signs}
        out.append({"settings": settings, "rows": n, "status": status, "diff": diff,
                    "messages": {k: list(v) for k, v in messages.items()},
                    "categories": {k: list(v) for k, v in categories.items()},
                    "finite": bool(np.all(np.isfinite(a))) if n else True})
    return {"runs": out}


if __name__ == "__main__":
    request = json.loads(sys.stdin.read())
    # tests/helpers.probe passes its arguments as a list: one request each, one result each
    result = [run(r) for r in request] if isinstance(request, list) else run(request)
    sys.stdout.write("@@RESULT@@" + json.dumps(result, allow_nan=True) + "\n")
    sys.stdout.flush()
    os._exit(0)   # docs/design.md F14: never run the interpreter's exit with PythonFMU instances loaded
