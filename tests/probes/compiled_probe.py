"""The compiled path in a fresh interpreter (numba on, or off with IQV_NUMBA=0): tests/plant/test_compiled_kernels.py.

Usage: echo '[<experiment>, {...kwargs}]' | python compiled_probe.py; prints @@RESULT@@<json>.
"""

from __future__ import annotations

import importlib
import json
import sys
import time

import numpy as np

#: option variants run besides the paper's cases (each on C-Ranger, linear path)
VARIANTS = {"bsiqv": [{"anti_windup": 1}, {"delta_sign": -1}, {"zeta_dot_method": 1}, {"lambda2_literal": 1}],
            "gismc": [{"switching": 1}, {"anti_windup": 0}],
            "adsmc": [{"guidance": 0}, {"accel_filter_ms": 0}, {"switching": 1}, {"anti_windup": 0}]}


def paper_cases(out: str) -> dict:
    """The paper's 18 cases in-process, the Jacobi ordering and the option variants; every column to ``out``."""
    from controller_fmu.laws import gain_preset, law_class
    from controller_fmu.reference import FINAL_TIME
    from orchestrator.cosim.inprocess import simulate_inprocess
    from plant_fmu import compiled
    from plant_fmu.vehicles import load_vehicle

    runs = []
    for law in ("bsiqv", "gismc", "adsmc"):
        for vehicle in ("cranger", "ropos_c1", "ropos_c2"):
            for trajectory in ("linear", "complex"):
                runs.append((law, vehicle, trajectory, {}, "gauss-seidel"))
        runs.append((law, "cranger", "linear", {}, "jacobi"))
        runs += [(law, "cranger", "linear", opts, "gauss-seidel") for opts in VARIANTS[law]]
    data = {}
    t0 = time.perf_counter()
    for law, vehicle, trajectory, opts, ordering in runs:
        p = load_vehicle(vehicle)
        L = law_class(law)
        d = simulate_inprocess(p, L(p, gain_preset(law, vehicle, trajectory), **opts), trajectory,
                               FINAL_TIME[trajectory], ordering=ordering)
        key = f"{law}|{vehicle}|{trajectory}|{json.dumps(opts, sort_keys=True)}|{ordering}"
        data.update({f"{key}|{c}": v for c, v in d.items()})
    np.savez(out, **data)
    return {"enabled": compiled.ENABLED, "reason": compiled.REASON, "runs": len(runs),
            "seconds": time.perf_counter() - t0}


def _vendored(suffix: str) -> list:
    return [m for name, m in sys.modules.items() if name.startswith("iqvlib_") and name.endswith(suffix)]


def fmu_start(plant: str, controller: str, steps: int) -> dict:
    """Load a plant and a controller FMU, initialise and step them; report the vendored kernels' cache use."""
    t0 = time.perf_counter()
    from orchestrator.fmu import Fmu

    plant_fmu, ctrl_fmu = Fmu(plant), Fmu(controller)
    for f in (plant_fmu, ctrl_fmu):
        f.instantiate(0.0)
        f.initialise({})
    t_init = time.perf_counter() - t0
    for k in range(steps):
        ctrl_fmu.do_step(k * 0.05, 0.05)
        plant_fmu.do_step(k * 0.05, 0.05)
    t_first = time.perf_counter() - t0
    stats = {}
    enabled = []
    for suffix, names in ((".plant_fmu.kernels", ("vessel_step", "vessel_observe")),
                          (".bsiqv", ("step_kernel",))):
        for module in _vendored(suffix):
            for n in names:
                fn = getattr(module, n)
                hits, misses = getattr(fn, "_cache_hits", {}), getattr(fn, "_cache_misses", {})
                stats[f"{module.__name__}.{n}"] = [sum(hits.values()), sum(misses.values())]
    for module in _vendored(".plant_fmu.compiled"):
        enabled.append([module.__name__, module.ENABLED, module.REASON, str(module.cache_dir())])
    out = plant_fmu.get(["x", "y", "psi", "u", "v", "r"]) + ctrl_fmu.get(["tau_u", "tau_r", "S1", "w1_hat"])
    for f in (ctrl_fmu, plant_fmu):
        f.close()
    return {"stats": stats, "compiled": enabled, "init_s": t_init, "first_steps_s": t_first, "values": out}


def scenario(t_final: float, controller: str = "bsiqv.fmu") -> dict:
    """A short closed loop through the FMU master; every column."""
    from orchestrator.cosim.plan import build_cosimulation
    from orchestrator.cosim.run import plant_view
    from orchestrator.model.scenario import Scenario

    sc = Scenario(controller=controller, t_final=t_final)
    cosim, _ = build_cosimulation(sc)
    try:
        res = cosim.run(sc.final_time, sc.h, ordering=sc.ordering)
    finally:
        cosim.close()
    assert res.complete, res.error
    return {k: np.asarray(v).tolist() for k, v in plant_view(res).items()}


if __name__ == "__main__":
    from orchestrator.interrupt import exit_process

    name, kwargs = json.loads(sys.stdin.read())
    importlib.invalidate_caches()
    result = globals()[name](**kwargs)
    print("@@RESULT@@" + json.dumps(result))
    sys.stdout.flush()
    exit_process(0)  # see orchestrator.interrupt.exit_process
