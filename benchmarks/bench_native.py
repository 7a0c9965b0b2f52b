"""Stepping cost of the native plant (fmus/cranger_me.fmu) against the PythonFMU plant, side by side.

Run: .venv/bin/python benchmarks/bench_native.py [--repeats 5] [--steps 1600]

Measured interleaved in one run (medians over the repeats):

1. the plant alone, 1600 steps of 0.05 s with 10 RK4 substeps (setReal + doStep + getReal):
   PythonFMU plant and native Co-Simulation plant through FMPy (``orchestrator.fmu.Fmu`` fast path,
   which calls FMPy's Python wrapper of each FMI function), the native plant through the ctypes
   functions of the library FMPy loaded (no wrapper), the native plant in the C host
   (``interop/chost``, no Python in the process) and the PythonFMU plant in the C host (libpython
   preloaded);
2. the paper's 80 s closed loop (C-Ranger, BS-IQV, linear) on our master, stepping time only, with
   either plant;
3. the native plant's Model Exchange interface alone under FMPy's CVode (rtol 1e-10, 80 s,
   time-varying saturating inputs; the driver of ``tests/probes/native_probe.py``).  The closed loop
   with the ME plant needs the master's Model Exchange support and is not measured here.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests" / "probes")]

from interop.chost import run as chost  # noqa: E402
from orchestrator.build.targets import TARGETS, build_one  # noqa: E402
from orchestrator.cosim.plan import build_cosimulation  # noqa: E402
from orchestrator.fmu import Fmu  # noqa: E402
from orchestrator.interrupt import exit_process  # noqa: E402
from orchestrator.model.scenario import Scenario  # noqa: E402

INPUTS = {"tau_u": 60.0, "tau_r": 3.0, "f_u": 15.0, "f_v": -1.5, "f_r": 1.0}
OUTPUTS = ["x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied", "K"]


def through_fmpy(path: Path, steps: int) -> float:
    """Seconds per step of ``path`` through FMPy."""
    with Fmu(path) as f:
        f.instantiate(0.0)
        f.initialise({})
        put, buf = f.real_setter(list(INPUTS))
        get = f.real_getter(OUTPUTS)
        buf[:] = list(INPUTS.values())
        t0 = time.perf_counter()
        for k in range(steps):
            put()
            f.do_step(k * 0.05, 0.05)
            get()
        return (time.perf_counter() - t0) / steps


def through_fmpy_raw(path: Path, steps: int) -> float:
    """Seconds per step of ``path`` calling the ctypes functions of the library FMPy loaded
    (``FMU2Slave.dll.fmi2SetReal`` ..., argument types as FMPy declared them), without FMPy's Python
    wrapper around each call; the status is checked here."""
    from fmpy.fmi2 import fmi2Real, fmi2ValueReference

    with Fmu(path) as f:
        f.instantiate(0.0)
        f.initialise({})
        dll, comp = f.slave.dll, f.slave.component
        set_real, do_step, get_real = dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal
        vin = (fmi2ValueReference * len(INPUTS))(*(f.variable(n).valueReference for n in INPUTS))
        vout = (fmi2ValueReference * len(OUTPUTS))(*(f.variable(n).valueReference for n in OUTPUTS))
        bin_, bout = (fmi2Real * len(INPUTS))(*INPUTS.values()), (fmi2Real * len(OUTPUTS))()
        nin, nout = len(INPUTS), len(OUTPUTS)
        t0 = time.perf_counter()
        for k in range(steps):
            if set_real(comp, vin, nin, bin_) > 1 or do_step(comp, k * 0.05, 0.05, 1) > 1 \
                    or get_real(comp, vout, nout, bout) > 1:
                raise RuntimeError(f"FMI call failed at step {k}")
        elapsed = (time.perf_counter() - t0) / steps
        return elapsed


def in_c_host(path: Path, steps: int, build_dir: Path) -> float:
    """Seconds per step of ``path`` in the C host (its own timing of the set/doStep/get calls)."""
    res = chost.run_fmu(path, steps, 0.05, inputs=INPUTS, outputs=OUTPUTS, every=steps, build_dir=build_dir)
    return res["us_per_step"] * 1e-6


def loop(plant: str) -> float:
    """Stepping time of the paper's 80 s loop with ``plant``."""
    cosim, _ = build_cosimulation(Scenario(plant=plant))
    try:
        return cosim.run(80.0).wall_time
    finally:
        cosim.close()


def me_cvode(path: Path) -> tuple[float, int]:
    from native_probe import me_under_cvode

    t0 = time.perf_counter()
    res = me_under_cvode(str(path), 80.0, 1e-10, [0.7, 0.7, 0.785, 0.3, -0.1, 0.05])
    return time.perf_counter() - t0, res["rhs_calls"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=1600)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp_dir = Path(tmp)
        python = build_one(TARGETS["cranger"], tmp_dir)[0]
        native = build_one(TARGETS["cranger_me"], tmp_dir)[0]
        build_times = [build_one(TARGETS["cranger_me"], tmp_dir / f"b{i}", force=True)[2] for i in range(3)]
        t = {k: [] for k in ("py_fmpy", "nat_fmpy", "nat_raw", "nat_c", "py_c", "loop_py", "loop_nat", "me")}
        calls = 0
        for _ in range(args.repeats):  # interleaved, so every variant sees the same machine load
            t["py_fmpy"].append(through_fmpy(python, args.steps))
            t["nat_fmpy"].append(through_fmpy(native, args.steps))
            t["nat_raw"].append(through_fmpy_raw(native, args.steps))
            t["nat_c"].append(in_c_host(native, args.steps, tmp_dir))
            t["py_c"].append(in_c_host(python, args.steps, tmp_dir))
            t["loop_py"].append(loop("cranger.fmu"))
            t["loop_nat"].append(loop("cranger_me.fmu"))
            seconds, calls = me_cvode(native)
            t["me"].append(seconds)
    m = {k: statistics.median(v) for k, v in t.items()}
    print(f"native FMU build (gcc, generate + compile + zip): median {statistics.median(build_times) * 1e3:.0f} ms "
          "over 3 builds")
    print(f"plant alone, per 0.05 s step ({args.steps} steps, 10 RK4 substeps, medians of {args.repeats}):")
    print(f"  PythonFMU plant through FMPy        {m['py_fmpy'] * 1e6:8.2f} us")
    print(f"  native CS plant through FMPy        {m['nat_fmpy'] * 1e6:8.2f} us   "
          f"({m['py_fmpy'] / m['nat_fmpy']:.1f}x faster than PythonFMU)")
    print(f"  native CS plant, FMPy's ctypes calls {m['nat_raw'] * 1e6:7.2f} us   (no Python wrapper per call)")
    print(f"  native CS plant in the C host       {m['nat_c'] * 1e6:8.2f} us   "
          f"(FMPy / C host = {m['nat_fmpy'] / m['nat_c']:.2f}x, FMPy's ctypes calls / C host = "
          f"{m['nat_raw'] / m['nat_c']:.2f}x; target <= 3x)")
    print(f"  PythonFMU plant in the C host       {m['py_c'] * 1e6:8.2f} us   (libpython preloaded)")
    print("paper loop, 80 s = 1600 steps of 5 FMUs, stepping time:")
    print(f"  with the PythonFMU plant            {m['loop_py'] * 1e3:8.1f} ms")
    print(f"  with the native CS plant            {m['loop_nat'] * 1e3:8.1f} ms   "
          f"(ratio {m['loop_py'] / m['loop_nat']:.2f}x)")
    print(f"native ME plant alone under CVode (rtol 1e-10, 80 s): {m['me'] * 1e3:.1f} ms, {calls} right-hand-side "
          "calls; the ME loop needs the master's Model Exchange support")


if __name__ == "__main__":
    main()
    exit_process(0)
