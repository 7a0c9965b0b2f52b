"""Cost of one 0.05 s plant step through FMPy against the same step called directly, side by side.

Run: .venv/bin/python benchmarks/bench_plant.py [--repeats 5] [--steps 1600]
Prints medians over the repeats and their ratio; also the build time of each plant FMU.  Both sides use the
path of this process: compiled when numba is installed, pure Python unless IQV_NUMBA=1
(benchmarks/bench_compiled.py puts the two side by side).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from orchestrator.build.targets import TARGETS, build_one
from orchestrator.fmu import Fmu
from plant_fmu import compiled
from plant_fmu.initial_state import PAPER_INITIAL_STATE
from plant_fmu.model import VesselDynamics, saturate
from plant_fmu.vehicles import load_vehicle


def direct(steps: int) -> float:
    p = load_vehicle("cranger")
    dyn = VesselDynamics(p)
    state = PAPER_INITIAL_STATE
    t0 = time.perf_counter()
    for _ in range(steps):
        tu, tr = saturate(60.0, p.tau_u_max), saturate(3.0, p.tau_r_max)
        state = dyn.step(state, tu + 15.0, -1.5, tr + 1.0, 0.05, 10)
        dyn.observe(*state[3:])
    return (time.perf_counter() - t0) / steps


def through_fmpy(path: Path, steps: int) -> float:
    with Fmu(path) as f:
        f.instantiate(0.0)
        f.initialise({})
        put, buf = f.real_setter(["tau_u", "tau_r", "f_u", "f_v", "f_r"])
        get = f.real_getter(["x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied", "K"])
        buf[:] = [60.0, 3.0, 15.0, -1.5, 1.0]
        t0 = time.perf_counter()
        for k in range(steps):
            put()
            f.do_step(k * 0.05, 0.05)
            get()
        return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=1600)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("cranger", "ropos_c1", "ropos_c2"):
            times = [build_one(TARGETS[name], Path(tmp) / str(i), force=True)[2] for i in range(3)]
            print(f"build {name}.fmu: median {statistics.median(times) * 1e3:.0f} ms over 3 builds")
        path = build_one(TARGETS["cranger"], Path(tmp), force=True)[0]
        d, f = [], []
        for _ in range(args.repeats):  # interleaved, so both see the same machine load
            d.append(direct(args.steps))
            f.append(through_fmpy(path, args.steps))
    md, mf = statistics.median(d), statistics.median(f)
    print("model math: " + ("compiled (numba)" if compiled.ENABLED else f"pure Python ({compiled.REASON})"))
    print(f"plant step, 10 RK4 substeps, direct Python call: {md * 1e6:7.1f} us")
    print(f"plant step through FMPy (setReal+doStep+getReal): {mf * 1e6:7.1f} us")
    print(f"ratio FMPy / direct: {mf / md:.2f}  (FMI overhead {(mf - md) * 1e6:.1f} us per step)")


if __name__ == "__main__":
    main()
