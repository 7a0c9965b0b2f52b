"""The native twins (fmus/native/, translated from the Python) against the PythonFMU FMUs, side by side in one run.

Run: .venv/bin/python benchmarks/bench_native_laws.py [--only loop,chost,mc,cases] [--repeats 5] [--mc-cases 1000]
(after ``iqv-build``, which builds the twins when a C compiler is found).

Sections (the machine may be shared: every comparison is measured in the same run, interleaved where it can be):

loop    the paper loop (C-Ranger, BS-IQV, linear, 1600 steps of 0.05 s) through our master: all PythonFMU,
        native controller and sources with the PythonFMU plant, all native (``native_scenario``); wall and CPU
        time per step of the stepping (``SimulationResult.wall_time``), best of ``--repeats`` interleaved rounds;
        each native FMU alone through FMPy, and the four in a bare Python loop of ctypes calls (what the master
        adds to the FMUs' own cost); the hand-written native plant as a calibration point
chost   the same loop of twins in the closed-loop C host (interop/chost/cloop.c: the master's scheme, no Python)
        against the compiled floor (benchmarks/bench_compiled.py: the loop as one numba function recording
        nothing), alternately, best of ``--repeats``
mc      an N-case C-Ranger Monte-Carlo (model error, uniform +-0.2 on m11, m22, m33, X_u, N_r; the campaign of
        benchmarks/bench_campaign.py) through the campaign engine on a LocalCluster of 2 workers, with
        ``native = true`` and without: wall time and whether the two tables hold the same numbers
cases   all 18 paper cases through our master, all native against all PythonFMU: how many are bit-identical
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from orchestrator.cosim.native import native_scenario  # noqa: E402
from orchestrator.cosim.plan import plan_scenario  # noqa: E402
from orchestrator.fmu import Fmu  # noqa: E402
from orchestrator.model.scenario import Scenario  # noqa: E402

LABELS = {"python": "all PythonFMU", "mixed": "native controller + sources, PythonFMU plant",
          "native": "all native (translated)"}


def scenario(which: str) -> Scenario:
    """The paper's default case on PythonFMU FMUs, on twins but the plant, or on twins only."""
    base = Scenario()
    if which == "python":
        return base
    nat = native_scenario(base)
    return dataclasses.replace(nat, plant=base.plant) if which == "mixed" else nat


def loop_once(cosim, sc: Scenario) -> tuple[float, float]:
    c0 = time.process_time()
    res = cosim.run(sc.final_time, sc.h)
    cpu = time.process_time() - c0
    steps = len(res.time) - 1
    assert res.complete, res.error
    return res.wall_time / steps, cpu / steps


def alone(path: Path, inputs: list[str], outputs: list[str], steps: int = 1600) -> float:
    with Fmu(path) as f:
        f.instantiate(0.0)
        f.initialise({})
        put, buf = f.real_setter(inputs) if inputs else (lambda: None, [])
        get = f.real_getter(outputs)
        t0 = time.perf_counter()
        for k in range(steps):
            put()
            f.do_step(k * 0.05, 0.05)
            get()
        return (time.perf_counter() - t0) / steps


def bare_loop(native: Path, steps: int = 1600) -> float:
    """The four native FMUs wired by hand in Python, one ctypes call per FMI function (no master)."""
    from fmpy.fmi2 import fmi2Real, fmi2ValueReference

    names = {"ref": ("reference.fmu", [], ["x_d", "y_d", "xd_dot", "yd_dot", "xd_ddot", "yd_ddot"]),
             "dist": ("disturbance.fmu", [], ["f_u", "f_v", "f_r"]),
             "ctrl": ("bsiqv.fmu", ["x", "y", "psi", "u", "v", "r", "x_d", "y_d", "xd_dot", "yd_dot", "xd_ddot",
                                    "yd_ddot"], ["tau_u", "tau_r"]),
             "plant": ("cranger.fmu", ["tau_u", "tau_r", "f_u", "f_v", "f_r"], ["x", "y", "psi", "u", "v", "r"])}
    fmus, calls = {}, {}
    try:
        for key, (file, ins, outs) in names.items():
            f = Fmu(native / file)
            f.instantiate(0.0)
            f.initialise({})
            fmus[key] = f
            dll, comp = f.slave.dll, f.slave.component
            vin = (fmi2ValueReference * max(len(ins), 1))(*(f.variable(n).valueReference for n in ins))
            vout = (fmi2ValueReference * len(outs))(*(f.variable(n).valueReference for n in outs))
            calls[key] = (dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal, comp, vin, len(ins),
                          (fmi2Real * max(len(ins), 1))(), vout, len(outs), (fmi2Real * len(outs))())
        r, d, c, p = calls["ref"], calls["dist"], calls["ctrl"], calls["plant"]
        t0 = time.perf_counter()
        for k in range(steps):
            t = k * 0.05
            c[6][0:6] = p[9][0:6]
            c[6][6:12] = r[9][0:6]
            c[0](c[3], c[4], c[5], c[6])
            c[1](c[3], t, 0.05, 1)
            c[2](c[3], c[7], c[8], c[9])
            p[6][0:2] = c[9][0:2]
            p[6][2:5] = d[9][0:3]
            p[0](p[3], p[4], p[5], p[6])
            p[1](p[3], t, 0.05, 1)
            p[2](p[3], p[7], p[8], p[9])
            for s in (r, d):
                s[1](s[3], t, 0.05, 1)
                s[2](s[3], s[7], s[8], s[9])
        return (time.perf_counter() - t0) / steps
    finally:
        for f in fmus.values():
            f.close()


def loop(repeats: int) -> dict[str, float]:
    native = REPO / "fmus" / "native"
    variants = ("python", "mixed", "native")
    plans = {v: plan_scenario(scenario(v)) for v in variants}
    cosims = {v: p.cosimulation() for v, p in plans.items()}
    best = {v: (float("inf"), float("inf")) for v in variants}
    pieces = {k: float("inf") for k in ("bsiqv", "cranger", "reference", "disturbance", "bare", "cranger_me")}
    ctrl_in = ["x", "y", "psi", "u", "v", "r", "x_d", "y_d", "xd_dot", "yd_dot", "xd_ddot", "yd_ddot"]
    plant_in, plant_out = ["tau_u", "tau_r", "f_u", "f_v", "f_r"], ["x", "y", "psi", "u", "v", "r", "K"]
    try:
        for v in variants:                                   # warm up (the first run loads and resets)
            loop_once(cosims[v], plans[v].scenario)
        for _ in range(repeats):
            for v in variants:
                wall, cpu = loop_once(cosims[v], plans[v].scenario)
                best[v] = (min(best[v][0], wall), min(best[v][1], cpu))
            pieces["bsiqv"] = min(pieces["bsiqv"], alone(native / "bsiqv.fmu", ctrl_in, ["tau_u", "tau_r", "S1"]))
            pieces["cranger"] = min(pieces["cranger"], alone(native / "cranger.fmu", plant_in, plant_out))
            pieces["reference"] = min(pieces["reference"], alone(native / "reference.fmu", [], ["x_d", "y_d"]))
            pieces["disturbance"] = min(pieces["disturbance"], alone(native / "disturbance.fmu", [], ["f_u"]))
            pieces["bare"] = min(pieces["bare"], bare_loop(native))
            pieces["cranger_me"] = min(pieces["cranger_me"], alone(REPO / "fmus" / "cranger_me.fmu", plant_in,
                                                                   plant_out))
    finally:
        for c in cosims.values():
            c.close()
    print(f"loop: the paper loop (C-Ranger, BS-IQV, linear, 1600 steps) through our master, best of {repeats} "
          f"interleaved rounds (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores):")
    for v in variants:
        print(f"  {LABELS[v]:48s} {best[v][0] * 1e6:8.1f} us/step wall  {best[v][1] * 1e6:8.1f} us/step CPU")
    print(f"  speed-up all native / all PythonFMU: {best['python'][0] / best['native'][0]:.1f}x wall")
    print("  native FMUs alone through FMPy (set + doStep + get per step): "
          + ", ".join(f"{k} {pieces[k] * 1e6:.2f} us" for k in ("bsiqv", "cranger", "reference", "disturbance"))
          + f"; the hand-written cranger_me {pieces['cranger_me'] * 1e6:.2f} us")
    print(f"  the four twins in a bare Python ctypes loop (no master): {pieces['bare'] * 1e6:.2f} us/step; "
          f"the master's own share of the all-native step: {(best['native'][0] - pieces['bare']) * 1e6:.1f} us")
    return {"python_us": best["python"][0] * 1e6, "native_us": best["native"][0] * 1e6,
            "native_cpu_us": best["native"][1] * 1e6, "bare_us": pieces["bare"] * 1e6}


def compiled_floor() -> float:
    """The compiled floor (benchmarks/bench_compiled.py) in a fresh process with numba on [us/step]."""
    code = ("import json, bench_compiled as b; from plant_fmu import compiled\n"
            "print('@@' + json.dumps([compiled.ENABLED, b.time_compiled_floor()]), flush=True)\n"
            "from orchestrator.interrupt import exit_process; exit_process(0)\n")
    env = dict(os.environ, IQV_NUMBA="1", PYTHONPATH=os.pathsep.join([str(REPO), str(REPO / "benchmarks")]))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=REPO)
    line = next((ln for ln in res.stdout.splitlines() if ln.startswith("@@")), None)
    if line is None:
        raise RuntimeError(f"compiled floor failed:\n{res.stderr[-2000:]}")
    enabled, us = json.loads(line[2:])
    if not enabled:
        raise RuntimeError("numba is not installed: the compiled floor would run as Python")
    return float(us)


def chost(repeats: int) -> dict[str, float]:
    from interop.chost.cloop import run_loop

    sc = native_scenario(Scenario())
    host, host_cpu, floor = float("inf"), float("inf"), float("inf")
    for _ in range(repeats):
        run = run_loop(sc, repeats=3)
        host, host_cpu = min(host, run.us_per_step), min(host_cpu, run.cpu_us_per_step)
        floor = min(floor, compiled_floor())
    print(f"chost: the same loop of twins in the C host (interop/chost/cloop.c) {host:.2f} us/step wall, "
          f"{host_cpu:.2f} us/step CPU; the compiled floor (numba, nothing recorded) {floor:.2f} us/step: "
          f"{host / floor:.2f}x the floor (best of {repeats} alternating rounds)")
    return {"host_us": host, "floor_us": floor}


def mc(n: int) -> dict[str, float]:
    import numpy as np

    from orchestrator.campaign import Campaign, make_factor, run_campaign

    errs = [make_factor(f"error.{p}", "uniform(-0.2, 0.2)") for p in ("m11", "m22", "m33", "X_u", "N_r")]
    out, tables = {}, {}
    for native in (True, False):
        camp = Campaign(factors=errs, design="random", samples=n, seed=1, native=native)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            table = run_campaign(camp, tmp, workers=2, progress=False)
            out["native" if native else "python"] = time.perf_counter() - t0
        tables[native] = table.sort_values("index")
    ok = {k: int((t["status"] == "ok").sum()) for k, t in tables.items()}
    cols = ["MIA_xe", "MIA_ye", "RMS_e", "MIAC_tau_u", "MIAC_tau_r", "mean_K"]
    same = all(np.array_equal(tables[True][c].to_numpy(), tables[False][c].to_numpy()) for c in cols)
    print(f"mc: {n} C-Ranger Monte-Carlo cases on 2 workers (campaign engine, LocalCluster): native twins "
          f"{out['native']:.1f} s ({n / out['native']:.1f} cases/s, {ok[True]} ok), PythonFMU {out['python']:.1f} s "
          f"({n / out['python']:.1f} cases/s, {ok[False]} ok); the two tables' indices identical: {same}")
    return {"native_s": out["native"], "python_s": out["python"]}


def cases() -> None:
    from helpers import probe

    all18 = [[v, law, t] for law in ("bsiqv", "gismc", "adsmc") for v in ("cranger", "ropos_c1", "ropos_c2")
             for t in ("linear", "complex")]
    runs = probe("native_loop_probe", {"cases": all18, "plant": "native"}, timeout=3600)["runs"]
    same = [r for r in runs if r["bit_identical"]]
    worst = max(runs, key=lambda r: r["max_scaled"])
    print(f"cases: {len(same)} of {len(runs)} paper cases all native are bit-identical to all PythonFMU "
          f"(largest difference {worst['max_scaled']:.1e} of a column's scale, {worst['case']})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default="loop,chost,mc,cases")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mc-cases", type=int, default=1000)
    args = ap.parse_args()
    from orchestrator.build.targets import build_fmus

    build_fmus()
    sys.path.insert(0, str(REPO / "tests"))   # tests/helpers.py: the probes
    only = args.only.split(",")
    if "loop" in only:
        loop(args.repeats)
    if "chost" in only:
        chost(args.repeats)
    if "mc" in only:
        mc(args.mc_cases)
    if "cases" in only:
        cases()
    sys.stdout.flush()
    os._exit(0)   # PythonFMU instances are loaded (docs/design.md F14)


if __name__ == "__main__":
    main()
