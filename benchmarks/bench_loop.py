"""One 80 s closed-loop run (C-Ranger, BS-IQV, linear): FMU master against the same functions in-process.

Run: .venv/bin/python benchmarks/bench_loop.py [--repeats 5]
Prints medians over interleaved repeats: the in-process loop, the FMU master's stepping time, the
FMU run including load/initialisation, and the CLI end to end (with and without figures).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from controller_fmu.bsiqv import Law
from controller_fmu.laws import gain_preset
from orchestrator.build.targets import build_fmus
from orchestrator.cosim.inprocess import simulate_inprocess
from orchestrator.cosim.plan import build_cosimulation
from orchestrator.model.scenario import Scenario
from plant_fmu.vehicles import load_vehicle


def inprocess() -> float:
    p = load_vehicle("cranger")
    t0 = time.perf_counter()
    simulate_inprocess(p, Law(p, gain_preset("bsiqv", "cranger", "linear")), "linear", 80.0)
    return time.perf_counter() - t0


def fmu_run() -> tuple[float, float]:
    t0 = time.perf_counter()
    cosim, _ = build_cosimulation(Scenario())
    try:
        res = cosim.run(80.0)
    finally:
        cosim.close()
    return res.wall_time, time.perf_counter() - t0


def cli(plots: bool) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "orchestrator.cli", "cosim", "--out", str(Path(tmp) / "r"), "-q"]
        if not plots:
            cmd.append("--no-plots")
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    build_fmus()
    a, b, c, d, e = [], [], [], [], []
    for _ in range(args.repeats):
        a.append(inprocess())
        step, total = fmu_run()
        b.append(step)
        c.append(total)
        d.append(cli(False))
        e.append(cli(True))
    med = statistics.median
    print(f"in-process loop, same functions, no FMI : {med(a):6.3f} s")
    print(f"FMU master, stepping 1600 steps          : {med(b):6.3f} s  ({med(b) / 1600 * 1e6:.0f} us/step)")
    print(f"FMU master incl. load/init/free          : {med(c):6.3f} s")
    print(f"share of the FMU stepping time spent in FMI and the master: {(med(b) - med(a)) / med(b):.0%} "
          f"(ratio FMU / in-process {med(b) / med(a):.2f})")
    print(f"iqv-cosim end to end, --no-plots         : {med(d):6.3f} s")
    print(f"iqv-cosim end to end, with the 7 figures : {med(e):6.3f} s")


if __name__ == "__main__":
    main()
