"""The Reference FMUs through our master, or through FMPy's simulate_fmu, in a fresh interpreter (helpers.probe).

Usage: echo '[<function>, {...kwargs}]' | python reference_probe.py; prints @@RESULT@@<json>.  Each side runs in
its own process: FMPy keeps one logger callback per process (docs/design.md, F13).
"""

from __future__ import annotations

import csv
import json
import math
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np


def _plain(values: Any) -> list[Any]:
    out = []
    for x in np.asarray(values, dtype=object).tolist() if not isinstance(values, list) else values:
        if isinstance(x, bytes):
            out.append("0x" + x.hex())
        elif isinstance(x, float) and not math.isfinite(x):
            out.append(None)
        else:
            out.append(x.item() if hasattr(x, "item") else x)
    return out


def _write_table(case: dict, folder: Path) -> Path:
    path = folder / f"{case['key']}.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", *case["columns"]])
        for row in case["table"]:
            w.writerow([("true" if x else "false") if isinstance(x, bool) else x for x in row])
    return path


def ours(cases: list[dict], folder: str) -> dict:
    """Every case through CoSimulation (inputs from a CSV file through InputTable), plus the typed chains."""
    from orchestrator.cosim.master import CoSimulation
    from orchestrator.cosim.signals import InputTable
    from orchestrator.errors import IqvError
    from orchestrator.fmu import describe_fmu
    from orchestrator.fmu.solvers import SolverOptions

    out: dict[str, Any] = {}
    tmp = Path(tempfile.mkdtemp(prefix="iqv_ref_"))
    for case in cases:
        model = case["model"]
        comps: dict[str, Any] = {model: case["path"]}
        if case["table"]:
            desc = describe_fmu(case["path"])
            inputs = {n: v for n, v in desc.variables.items() if v.causality == "input"}
            comps["input"] = InputTable(_write_table(case, tmp), inputs, desc.fmi_version)
        solver = None
        if case["solver"]:
            solver = {model: SolverOptions(case["solver"], case["rtol"]) if case["solver"] == "cvode"
                      else SolverOptions(case["solver"])}
        try:
            cosim = CoSimulation(comps, parameters={model: case["parameters"]} if case["parameters"] else None,
                                 solver=solver)
        except IqvError as exc:
            out[case["key"]] = {"error": str(exc)}
            continue
        cosim.order, cosim.record_after = list(comps), 0
        try:
            res = cosim.run(case["t_final"], case["h"])
            f = cosim.fmus[model]
            events = [list(e) for e in getattr(f, "events", [])]
            kind = {"interface": f.interface, "integration": f.integration}
        finally:
            cosim.close()
        out[case["key"]] = {
            "time": res.time.tolist(), "columns": {c: _plain(res[c]) for c in res.all_columns},
            "types": {c: str(np.asarray(res[c]).dtype) for c in res.all_columns}, "complete": res.complete,
            "error": res.error, "stop": res.stop_reason.value, "ended": res.ended, "events": events, "kind": kind}
        if res.error:
            out[case["key"]]["error"] = res.error
    out["_types"] = typed_chains(Path(folder))
    return out


#: one value per type, set on the first Feedthrough and read from the second: (FMI 2 input, FMI 3 input, value)
CHAIN = (("Real / Float64", "Float64_discrete_input", "Float64_discrete_input", 2.75),
         ("Float32", None, "Float32_discrete_input", 0.375),
         ("Integer / Int32", "Int32_input", "Int32_input", -2**31),
         ("Int8", None, "Int8_input", -128), ("Int16", None, "Int16_input", -32768),
         ("Int64", None, "Int64_input", -2**63), ("UInt8", None, "UInt8_input", 255),
         ("UInt16", None, "UInt16_input", 65535), ("UInt32", None, "UInt32_input", 2**32 - 1),
         ("UInt64", None, "UInt64_input", 2**64 - 1), ("Boolean", "Boolean_input", "Boolean_input", True),
         ("Enumeration", "Enumeration_input", "Enumeration_input", 2),
         ("String", "String_input", "String_input", 'a "quoted", text'),
         ("Binary", None, "Binary_input", "0xdeadbeef"))


def typed_chains(folder: Path) -> dict:
    """Feedthrough -> Feedthrough with every type set and connected; Integer -> Real; arrays; a Clock."""
    from orchestrator.cosim.master import Connection, CoSimulation
    from orchestrator.errors import IqvError
    from orchestrator.fmu import open_fmu

    types: dict[str, dict[str, Any]] = {name: {} for name, *_ in CHAIN}
    for fmi in ("2", "3"):
        path = folder / f"fmi{fmi}" / "Feedthrough.fmu"
        if not path.is_file():
            continue
        rows = [(name, v2 if fmi == "2" else v3, value) for name, v2, v3, value in CHAIN if (v2 if fmi == "2" else v3)]
        params = {var: (bytes.fromhex(value[2:]) if isinstance(value, str) and value.startswith("0x") else value)
                  for _, var, value in rows}
        conns = [Connection("a", var.replace("_input", "_output"), "b", var) for _, var, _ in rows]
        cosim = CoSimulation({"a": str(path), "b": str(path)}, connections=conns, parameters={"a": params})
        try:
            res = cosim.run(0.2, 0.1)
        finally:
            cosim.close()
        for name, var, value in rows:
            got = _plain(res[f"b.{var.replace('_input', '_output')}"])[-1]
            types[name][fmi] = {"ok": got == value and res.complete, "got": got}
    arrays: dict[str, Any] = {}
    ss = folder / "fmi3" / "StateSpace.fmu"
    if ss.is_file():
        cosim = CoSimulation({"a": str(ss), "b": str(ss)}, connections=[Connection("a", "y", "b", "u")],
                             parameters={"a": {"u": [1.0, -2.0, 0.5]}})
        try:
            res = cosim.run(0.2, 0.2)
        finally:
            cosim.close()
        arrays = {"a.y": [res[f"a.y[{i}]"][0] for i in (1, 2, 3)], "b.y_at_0": [res[f"b.y[{i}]"][0] for i in (1, 2, 3)],
                  "complete": res.complete}
        types["Float64 array [3]"] = {"3": {"ok": arrays["a.y"] == arrays["b.y_at_0"] == [1.0, -2.0, 0.5]
                                            and arrays["complete"], "got": arrays["b.y_at_0"]}}
    conversions: dict[str, Any] = {}
    stair, ft = folder / "fmi2" / "Stair.fmu", folder / "fmi2" / "Feedthrough.fmu"
    if stair.is_file() and ft.is_file():
        try:
            CoSimulation({"s": str(stair), "f": str(ft)},
                         connections=[Connection("s", "counter", "f", "Float64_continuous_input")]).close()
            conversions["refused"] = "(accepted)"
        except IqvError as exc:
            conversions["refused"] = str(exc).split(": ", 1)[-1]
        cosim = CoSimulation({"s": str(stair), "f": str(ft)},
                             connections=[Connection("s", "counter", "f", "Float64_continuous_input", convert=True)])
        try:
            res = cosim.run(3.0, 0.5)
        finally:
            cosim.close()
        # Gauss-Seidel in the order given: the Stair steps first, so both columns are at the same t_k
        conversions["int_to_real"] = "yes" if res.complete and list(res["f.Float64_continuous_output"]) == \
            [float(c) for c in res["s.counter"]] else "NO"
    clock = ""
    ft3 = folder / "fmi3" / "Feedthrough.fmu"
    if ft3.is_file():
        crafted = Path(tempfile.mkdtemp(prefix="iqv_clock_")) / "Clocked.fmu"
        with zipfile.ZipFile(ft3) as zin, zipfile.ZipFile(crafted, "w") as zout:
            for item in zin.infolist():
                data = zin.read(item)
                if item.filename == "modelDescription.xml":
                    data = data.replace(b"</ModelVariables>", b'<Clock name="tick" valueReference="99" '
                                        b'causality="input" variability="discrete"/></ModelVariables>')
                zout.writestr(item, data)
        try:
            open_fmu(crafted).close()
        except IqvError as exc:
            clock = str(exc).split(": ", 1)[-1]
    return {"types": types, "arrays": arrays, "conversions": conversions, "clock": clock}


def fmpy_side(cases: list[dict]) -> dict:
    """Every case through fmpy.simulate_fmu at the same settings (String and Binary inputs as start values:
    FMPy's input signals take numbers and Booleans only)."""
    from fmpy import read_model_description, simulate_fmu

    out: dict[str, Any] = {}
    for case in cases:
        md = read_model_description(case["path"])
        kinds = {v.name: v.type for v in md.modelVariables}
        start: dict[str, Any] = dict(case["parameters"])
        signals = None
        if case["table"]:
            keep = [i for i, c in enumerate(case["columns"]) if kinds[c] not in ("String", "Binary")]
            for i, c in enumerate(case["columns"]):
                if i not in keep:
                    first = case["table"][0][1 + i]
                    start[c] = first  # FMPy takes a Binary start value as hexadecimal text
            dtype = [("time", np.float64)] + [(case["columns"][i], _dtype(kinds[case["columns"][i]])) for i in keep]
            signals = np.array([tuple([r[0], *(r[1 + i] for i in keep)]) for r in case["table"]], dtype=dtype)
        if "u" in start:  # FMPy sets an array start value as a list
            start = {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in start.items()}
        # FMPy's Model Exchange interpolates inputs between communication points and applies a step of a
        # discrete input at its time; our master samples every input at t_k and holds it (co-simulation
        # semantics, also for Model Exchange): an FMU with inputs is compared with FMPy's co-simulation run
        me = case["solver"] == "cvode" and not case["table"]
        if case["solver"] == "rk4":  # FMPy has no RK4
            out[case["key"]] = {"skipped": "FMPy has no RK4"}
            continue
        try:
            res = simulate_fmu(case["path"], fmi_type="ModelExchange" if me else "CoSimulation",
                               start_time=0.0, stop_time=case["t_final"], output_interval=case["h"],
                               relative_tolerance=case["rtol"], start_values=start, input=signals,
                               solver="CVode")
        except Exception as exc:  # noqa: BLE001
            out[case["key"]] = {"error": f"{type(exc).__name__}: {exc}"}
            continue
        cols = {}
        for name in res.dtype.names[1:]:
            values = res[name]
            if values.ndim > 1:  # an array output: one column per element, as ours
                for j in range(values.shape[1]):
                    cols[f"{name}[{j + 1}]"] = values[:, j].tolist()
            else:
                cols[name] = _plain(values)
        out[case["key"]] = {"time": res["time"].tolist(), "columns": cols}
    return out


def _dtype(fmi_type: str) -> Any:
    return {"Real": np.float64, "Float64": np.float64, "Float32": np.float32, "Integer": np.int32, "Int8": np.int8,
            "UInt8": np.uint8, "Int16": np.int16, "UInt16": np.uint16, "Int32": np.int32, "UInt32": np.uint32,
            "Int64": np.int64, "UInt64": np.uint64, "Boolean": np.bool_, "Enumeration": np.int64}[fmi_type]


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    result = globals()[name](**kwargs)
    print("@@RESULT@@" + json.dumps(result))
    sys.stdout.flush()
    exit_process(0)  # see orchestrator.interrupt.exit_process
