"""Cost of a Model Exchange participant in our loop against the same model as a co-simulation FMU, side by side.

The loop: a proportional controller (native FMI 3.0 CS) and the first-order lag of tests/assets (native
FMI 2.0), the lag run as co-simulation (its own RK4, 10 substeps), as Model Exchange with our RK4 (10
substeps) and with CVode (the default, rtol 1e-8).  The controller changes the lag's input every step, so every
Model Exchange step starts with an input event and a solver restart.  Rounds are interleaved.

Run: .venv/bin/python benchmarks/bench_model_exchange.py [--repeats 5] [--steps 4000]
Prints the median stepping time per communication step of each variant and its ratio to co-simulation.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from assets.c_fmus import CS, ME, build_test_fmu  # noqa: E402

from orchestrator.cosim.master import Connection, CoSimulation  # noqa: E402
from orchestrator.fmu.solvers import SolverOptions  # noqa: E402
from orchestrator.interrupt import exit_process  # noqa: E402

VARIANTS = {"co-simulation": None, "ME rk4": SolverOptions("rk4"), "ME cvode": SolverOptions("cvode")}


def per_step(folder: Path, solver: SolverOptions | None, steps: int, h: float = 0.05) -> float:
    comps = {"controller": folder / "gain_fmi3_cs.fmu", "plant": folder / "lag_fmi2_csme.fmu"}
    conns = [Connection("plant", "y", "controller", "y"), Connection("controller", "u", "plant", "u")]
    cosim = CoSimulation(comps, connections=conns, parameters={"plant": {"t_on": 1e9}}, solver=solver)
    try:
        res = cosim.run(steps * h, h)
    finally:
        cosim.close()
    assert res.complete, res.error
    return res.wall_time / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=4000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        build_test_fmu("gain", 3, (CS,), folder)
        build_test_fmu("lag", 2, (ME, CS), folder)
        times: dict[str, list[float]] = {k: [] for k in VARIANTS}
        for _ in range(args.repeats):
            for name, solver in VARIANTS.items():
                times[name].append(per_step(folder, solver, args.steps))
    base = statistics.median(times["co-simulation"])
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:14s} {med * 1e6:8.1f} us/step   x{med / base:5.2f}")


if __name__ == "__main__":
    main()
    exit_process(0)
