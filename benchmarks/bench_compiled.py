"""The compiled path (numba) against pure Python, side by side: per-step costs, the FMU master, start-up.

Run: .venv/bin/python benchmarks/bench_compiled.py [--repeats 5] [--no-fmu] [--no-startup]

Every figure is a median over ``--repeats`` interleaved rounds; in each round every measurement runs
in a fresh worker process, once with IQV_NUMBA=1 and once with IQV_NUMBA=0, one after the other, so both
see the same machine load.  Per-step figures are for C-Ranger, BS-IQV, the linear path, 80 s
(1600 steps of 0.05 s, 10 RK4 substeps), timed after a warm-up run in the same process:

* compiled floor: the whole loop (reference, disturbance, law, plant) as one compiled function that
  records nothing (:func:`time_compiled_floor`); without numba the same function runs as Python;
* in-process loop: :func:`orchestrator.cosim.inprocess.simulate_inprocess`, all columns recorded
  (:func:`time_inprocess`);
* plant step and law step: ``VesselDynamics.step`` and ``Law.step`` called from Python, one per
  0.05 s step (what the FMU slaves call);
* FMU master: ``CoSimulation.run`` stepping the default scenario (load and initialisation excluded);
* start-up: a fresh process that loads the plant and the BS-IQV FMU, initialises them and takes 20
  steps, with an empty numba cache, with the cache filled by the previous process, and without numba.

The functions ``time_*`` are importable (``sys.path`` holding this folder): each times the path of the
calling process (numba with IQV_NUMBA=1); :func:`side_by_side` runs both in workers.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
STEPS = 1600


def _paper_case() -> tuple[Any, Any]:
    from controller_fmu.bsiqv import Law
    from controller_fmu.laws import gain_preset
    from plant_fmu.vehicles import load_vehicle

    p = load_vehicle("cranger")
    return p, Law(p, gain_preset("bsiqv", "cranger", "linear"))


def floor_loop(c_law: Any, xc: tuple[float, ...], c_plant: Any, x0: tuple[float, ...], kind: int, h: float,
               n: int, n_sub: int, tau_u_max: float, tau_r_max: float) -> tuple[float, ...]:
    """The closed loop with nothing recorded (Gauss-Seidel): the least a step can cost."""
    state = x0
    for k in range(n):
        t = k * h
        ref = reference_at(kind, t)          # noqa: F821  (bound by specialise)
        f = disturbance(t, 1.0)              # noqa: F821
        tau_u, tau_r, xc, _mon = law_step(c_law, state, ref, xc, h)   # noqa: F821
        x, y, psi, u, v, r = state
        state = vessel_step(c_plant, x, y, psi, u, v, r, saturate(tau_u, tau_u_max) + f[0], f[1],  # noqa: F821
                            saturate(tau_r, tau_r_max) + f[2], h, n_sub)   # noqa: F821
    return state


def time_compiled_floor(steps: int = STEPS, repeats: int = 3) -> float:
    """Microseconds per step of :func:`floor_loop` (compiled when numba is on), best of ``repeats``."""
    from orchestrator.cosim import inprocess
    from plant_fmu import compiled
    from plant_fmu.kernels import saturate, vessel_step
    from plant_fmu.model import VesselDynamics

    p, law = _paper_case()
    loop = compiled.specialise(floor_loop, compiled=compiled.ENABLED, law_step=law.kernel,
                               reference_at=inprocess.paper_reference, disturbance=inprocess.disturbance,
                               vessel_step=vessel_step, saturate=saturate)
    args = (law.kernel_constants, tuple(law.reset()), VesselDynamics(p).kernel_constants,
            (0.7, 0.7, 0.7853981633974483, 0.0, 0.0, 0.0), 0, 0.05, steps, 10, p.tau_u_max, p.tau_r_max)
    loop(*args)                              # compile / load from the cache
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        loop(*args)
        best = min(best, time.perf_counter() - t0)
    return best / steps * 1e6


def time_inprocess(steps: int = STEPS, repeats: int = 3) -> float:
    """Microseconds per step of ``simulate_inprocess`` (every column recorded), best of ``repeats``."""
    from orchestrator.cosim.inprocess import simulate_inprocess

    p, law = _paper_case()
    simulate_inprocess(p, law, "linear", steps * 0.05)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate_inprocess(p, law, "linear", steps * 0.05)
        best = min(best, time.perf_counter() - t0)
    return best / steps * 1e6


def time_plant_step(steps: int = STEPS) -> float:
    """Microseconds per ``VesselDynamics.step`` (0.05 s, 10 RK4 substeps) called from Python."""
    from plant_fmu.model import VesselDynamics

    p, _ = _paper_case()
    dyn = VesselDynamics(p)
    state = (0.7, 0.7, 0.78, 0.0, 0.0, 0.0)
    dyn.step(state, 75.0, -1.5, 4.0, 0.05, 10)
    t0 = time.perf_counter()
    for _ in range(steps):
        state = dyn.step(state, 75.0, -1.5, 4.0, 0.05, 10)
    return (time.perf_counter() - t0) / steps * 1e6


def time_law_step(name: str = "bsiqv", steps: int = STEPS) -> float:
    """Microseconds per ``Law.step`` on a moving sample, called from Python (as the controller FMU does)."""
    from controller_fmu.laws import gain_preset, law_class
    from plant_fmu.vehicles import load_vehicle

    p = load_vehicle("cranger")
    law = law_class(name)(p, gain_preset(name, "cranger", "linear"))
    meas, ref = (1.3, 0.4, 0.9, 0.25, -0.05, 0.03), (1.0, 0.8, 0.2, 0.2, 0.0, 0.0)
    state = law.step(meas, ref, law.reset(), 0.05).state
    t0 = time.perf_counter()
    for _ in range(steps):
        law.step(meas, ref, state, 0.05)
    return (time.perf_counter() - t0) / steps * 1e6


def time_fmu_master(repeats: int = 2) -> float:
    """Microseconds per step of the FMU master on the default scenario (stepping only), best of ``repeats``."""
    from orchestrator.build.targets import build_fmus
    from orchestrator.cosim.plan import build_cosimulation
    from orchestrator.model.scenario import Scenario

    build_fmus()
    best = float("inf")
    cosim, _ = build_cosimulation(Scenario())
    try:
        for _ in range(repeats + 1):         # the first run loads / compiles the kernels
            res = cosim.run(80.0)
            best = min(best, res.wall_time / (len(res.time) - 1))
    finally:
        cosim.close()
    return best * 1e6


def time_startup(cache_dir: str) -> dict[str, float]:
    """Seconds from a fresh process to 20 steps of the plant and the BS-IQV FMU (import + load + init + steps)."""
    code = ("import time; t0 = time.perf_counter()\n"
            "from orchestrator.build.targets import fmu_dir\n"
            "from orchestrator.fmu import Fmu\n"
            "from orchestrator.interrupt import exit_process\n"
            "fs = [Fmu(fmu_dir() / n) for n in ('cranger.fmu', 'bsiqv.fmu')]\n"
            "for f in fs: f.instantiate(0.0); f.initialise({})\n"
            "t1 = time.perf_counter()\n"
            "for k in range(20):\n"
            "    for f in fs: f.do_step(k * 0.05, 0.05)\n"
            "t2 = time.perf_counter()\n"
            "for f in fs: f.close()\n"
            "print(t1 - t0, t2 - t0, flush=True); exit_process(0)\n")
    env = dict(os.environ, PYTHONPATH=str(REPO), IQV_NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True,
                         cwd=REPO).stdout.split()
    return {"to_initialised": float(out[0]), "to_20_steps": float(out[1])}


MEASUREMENTS = {
    "compiled floor (whole loop, nothing recorded)": "time_compiled_floor",
    "in-process loop (simulate_inprocess)": "time_inprocess",
    "plant step from Python (VesselDynamics.step)": "time_plant_step",
    "BS-IQV step from Python (Law.step)": "time_law_step",
}


def worker(names: list[str], numba: bool) -> dict[str, float]:
    """Run the named ``time_*`` functions in a fresh process with numba on or off."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(Path(__file__).parent)]))
    env["IQV_NUMBA"] = "1" if numba else "0"
    code = ("import json, sys, bench_compiled as b\n"
            "from plant_fmu import compiled\n"
            f"names = {names!r}\n"
            "out = {n: getattr(b, n)() for n in names}\n"
            "out['enabled'] = compiled.ENABLED\n"
            "print('@@' + json.dumps(out), flush=True)\n"
            "from orchestrator.interrupt import exit_process; exit_process(0)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=REPO)
    line = next((ln for ln in res.stdout.splitlines() if ln.startswith("@@")), None)
    if line is None:
        raise RuntimeError(f"worker failed:\n{res.stderr[-2000:]}")
    out = json.loads(line[2:])
    assert out.pop("enabled") is numba, "the worker did not run the path asked for"
    return out


def side_by_side(repeats: int = 5, fmu: bool = True) -> dict[str, dict[str, float]]:
    """Medians over interleaved rounds: {measurement: {"numba": us, "python": us}}."""
    names = list(MEASUREMENTS.values()) + (["time_fmu_master"] if fmu else [])
    samples: dict[str, dict[str, list[float]]] = {n: {"numba": [], "python": []} for n in names}
    for _ in range(repeats):
        for mode in ("numba", "python"):
            for n, v in worker(names, mode == "numba").items():
                samples[n][mode].append(v)
    return {n: {m: statistics.median(v) for m, v in d.items()} for n, d in samples.items()}


def startup(repeats: int = 3) -> dict[str, float]:
    """Medians of :func:`time_startup`: empty cache, filled cache, no numba (seconds to 20 steps)."""
    from orchestrator.build.targets import build_fmus

    build_fmus()
    os.environ["IQV_NUMBA"] = "1"
    rows: dict[str, list[float]] = {"numba, empty cache": [], "numba, cache filled": [], "no numba": []}
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as cache:
            rows["numba, empty cache"].append(time_startup(cache)["to_20_steps"])
            rows["numba, cache filled"].append(time_startup(cache)["to_20_steps"])
        os.environ["IQV_NUMBA"] = "0"
        try:
            rows["no numba"].append(time_startup(tempfile.gettempdir())["to_20_steps"])
        finally:
            os.environ["IQV_NUMBA"] = "1"
    return {k: statistics.median(v) for k, v in rows.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-fmu", action="store_true", help="skip the FMU master")
    ap.add_argument("--no-startup", action="store_true", help="skip the start-up measurement")
    args = ap.parse_args()
    res = side_by_side(args.repeats, fmu=not args.no_fmu)
    labels = {v: k for k, v in MEASUREMENTS.items()} | {"time_fmu_master": "FMU master, default scenario"}
    head = f"us per 0.05 s step (median of {args.repeats})"
    print(f"{head:48s} {'numba':>9s} {'Python':>9s} {'ratio':>7s}")
    for n, d in res.items():
        print(f"{labels[n]:48s} {d['numba']:9.2f} {d['python']:9.2f} {d['python'] / d['numba']:7.1f}")
    floor = res["time_compiled_floor"]
    print(f"in-process loop / compiled floor: {res['time_inprocess']['numba'] / floor['numba']:.2f} with numba, "
          f"{res['time_inprocess']['python'] / floor['numba']:.1f} without")
    if not args.no_startup:
        for k, v in startup(max(1, args.repeats // 2)).items():
            print(f"start-up to 20 FMU steps, {k:22s} {v:6.2f} s")


if __name__ == "__main__":
    main()
