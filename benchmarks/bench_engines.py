"""Our master against libcosim, ecos and a minimal C loop, on the same FMUs, side by side in one run (issue 23).

Run: .venv/bin/python benchmarks/bench_engines.py [--rounds 5] [--native-dir fmus/native] [--only engines,choice,gil]

The systems are the ones ``iqv-cosim --write-system`` writes for the paper's default case in the Jacobi ordering
(C-Ranger, BS-IQV, linear path, h = 0.05 s; ``OspSystemStructure.xml`` for libcosim, ``SystemStructure.ssd`` for
ecos and our master):

* ``PythonFMU``: our four PythonFMU FMUs (``fmus/``);
* ``PythonFMU, model math in numba``: the same FMUs in a process with ``IQV_NUMBA=1`` (what the campaign
  workers run: the FMUs' vessel RK4 and control law compiled, :mod:`plant_fmu.compiled`), in every engine;
* ``all native``: their native C twins (``--native-dir``: ``fmus/native`` once the twins are built there by
  ``iqv-build``, or a folder of them built elsewhere).

Every figure is CPU time per 0.05 s step, marginal: the set-up (loading, instantiation, initialisation) is
not in it.  Our master: (CPU of a run of N2 steps - CPU of a run of N1 steps) / (N2 - N1), on one
CoSimulation, the Python loop (today's master) and the compiled loop alternately, best of three each;
libcosim (libcosimpy, with the last-value observer ``orchestrator.systems.libcosim`` uses) and ecos (ecospy,
in-process, no listener): the CPU of ``step(N)`` after a warm-up, best of three; the C loop
(``benchmarks/c_loop.c``: dlopen, Jacobi, one fmi2SetReal/fmi2DoStep/fmi2GetReal per FMU and step, nothing
recorded): the same in a C process (for the PythonFMU system with libpython preloaded, as any non-Python host
needs).  Each engine runs in its own fresh process per round, the rounds interleave the engines, and each
ratio is formed within a round; the table gives medians over the rounds (and the range of ours).

``choice``: the two ways to compile the loop, measured on the same systems in one run: the C library the
master uses (``orchestrator/cosim/loop.c``) and the same loop in numba (``benchmarks/numba_loop.py``), per
step and what each costs a fresh process before its first step (cold: nothing cached; warm: cached).

``gil``: what the compiled loop's letting the GIL go around each step (``PyEval_SaveThread`` /
``PyEval_RestoreThread``, so that a second signal's watchdog and other threads run while an FMU computes)
costs against keeping it, on one CoSimulation per process, alternately.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(REPO))

N1, N2 = 1600, 4800          # our master: runs of 80 s and 240 s
WARMUP, MEASURE = 200, 3200  # the other engines: warm-up steps, then steps measured

OURS = r"""
import json, sys, time
sys.path.insert(0, {here!r})
from orchestrator.cosim import master
from orchestrator.cosim.compiled_loop import CompiledLoop
from orchestrator.cosim.master import CoSimulation
from orchestrator.systems.structure import read_system
loops = {loops!r}
if "numba" in loops:
    import numba_loop
spec = read_system({ssd!r})
cosim = CoSimulation(spec.components, connections=spec.connections, parameters=spec.parameters)
h = spec.h
best = {{(loop, n): 1e9 for loop in loops for n in ({n1}, {n2})}}
used = {{}}
try:
    for _ in range(3):
        for loop in loops:
            master.CompiledLoop = numba_loop.NumbaLoop if loop == "numba" else CompiledLoop
            for n in ({n1}, {n2}):
                c0 = time.process_time()
                r = cosim.run(n * h, h, ordering="jacobi", loop="python" if loop == "python" else "compiled")
                best[(loop, n)] = min(best[(loop, n)], time.process_time() - c0)
                assert r.complete, r.error
                used[loop] = r.loop
finally:
    cosim.close()
out = {{loop: (best[(loop, {n2})] - best[(loop, {n1})]) / ({n2} - {n1}) * 1e6 for loop in loops}}
print("@@" + json.dumps({{"us": out, "used": used}}), flush=True)
from orchestrator.interrupt import exit_process; exit_process(0)
"""

LIBCOSIM = r"""
import json, time
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_osp_config_file({folder!r})
ex.add_observer(CosimObserver.create_last_value())
assert ex.step({warmup})
best = 1e9
for _ in range(3):
    c0 = time.process_time()
    assert ex.step({measure})
    best = min(best, time.process_time() - c0)
print("@@" + json.dumps({{"us": best / {measure} * 1e6}}), flush=True)
from orchestrator.interrupt import exit_process; exit_process(0)
"""

ECOS = r"""
import json, time
import ecospy
ecospy.EcosLib.set_log_level("err")
sim = ecospy.EcosSimulation(ssp_path={folder!r}, step_size={h!r})
assert sim.init(parameter_set="iqv-cosim")
sim.step({warmup})
best = 1e9
for _ in range(3):
    c0 = time.process_time()
    sim.step({measure})
    best = min(best, time.process_time() - c0)
print("@@" + json.dumps({{"us": best / {measure} * 1e6}}), flush=True)
from orchestrator.interrupt import exit_process; exit_process(0)
"""


def _python(code: str, env: dict[str, str] | None = None) -> dict:
    full = dict(os.environ, PYTHONPATH=str(REPO), **(env or {}))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=full)
    line = next((ln for ln in res.stdout.splitlines() if ln.startswith("@@")), None)
    if line is None:
        raise RuntimeError(f"worker failed:\n{res.stderr[-3000:]}")
    return json.loads(line[2:])


def write_system(folder: Path, native_dir: Path | None) -> Path:
    """The paper's default case, Jacobi, as ``iqv-cosim --write-system`` writes it (native twins if given)."""
    from orchestrator.model.scenario import Scenario
    from orchestrator.systems.structure import spec_from_scenario, write_osp, write_ssd

    sc = Scenario(ordering="jacobi")
    if native_dir is not None:
        roles = {"plant": "cranger", "controller": "bsiqv", "reference": "reference", "disturbance": "disturbance"}
        twin = {role: str(native_dir / f"{name}.fmu") for role, name in roles.items()}
        sc = Scenario(ordering="jacobi", vehicle="cranger", controller_law="bsiqv", **twin)
    spec = spec_from_scenario(sc)
    folder.mkdir(parents=True, exist_ok=True)
    write_osp(spec, folder)
    write_ssd(spec, folder)
    return folder


def c_loop_binary(build: Path) -> Path:
    """benchmarks/c_loop.c compiled (gcc, FMPy's FMI 2.0 headers)."""
    from orchestrator.build.native import find_compiler, fmi2_header_dir

    exe = build / "c_loop"
    cmd = [*find_compiler().command, "-O2", "-std=c99", f"-I{fmi2_header_dir()}", str(HERE / "c_loop.c"), "-o",
           str(exe), "-ldl"]
    subprocess.run(cmd, check=True)
    return exe


def c_loop_plan(folder: Path, unzip: Path) -> str:
    """The plan c_loop.c reads: the FMUs (unzipped), the parameter values, the connections, the steps."""
    from fmpy import extract

    from orchestrator.fmu import describe_fmu
    from orchestrator.systems.structure import read_system

    spec = read_system(folder / "SystemStructure.ssd")
    lines, vr = [], {}
    for name, path in spec.components.items():
        d = describe_fmu(path)
        where = Path(extract(str(path), unzipdir=str(unzip / name)))
        ident = d.identifiers["CoSimulation"]
        lines.append(f"fmu {name} {where / 'binaries' / 'linux64' / (ident + '.so')} {d.md.guid} "
                     f"{(where / 'resources').as_uri()}")
        vr[name] = {n: (v.valueReference, v.type) for n, v in d.variables.items()}
    for name, values in spec.parameters.items():
        for var, value in values.items():
            ref, kind = vr[name][var]
            tag = {"Real": "real", "Integer": "int", "Enumeration": "int", "Boolean": "bool"}[kind]
            lines.append(f"{tag} {name} {ref} {float(value)!r}")
    for c in spec.connections:
        assert (c.gain, c.offset) == (1.0, 0.0)
        lines.append(f"conn {c.src} {vr[c.src][c.src_var][0]} {c.dst} {vr[c.dst][c.dst_var][0]}")
    lines.append(f"run {spec.h!r} {WARMUP} {MEASURE}")
    return "\n".join(lines) + "\n"


def c_loop(exe: Path, plan: str, python_fmus: bool, extra: dict[str, str]) -> float:
    env = dict(os.environ, **extra)
    if python_fmus:  # a non-Python host needs libpython preloaded for PythonFMU binaries (interop/README.md)
        from interop.chost.run import host_environment

        env = host_environment(env)
    best = 1e9
    for _ in range(3):
        res = subprocess.run([str(exe)], input=plan, capture_output=True, text=True, env=env, timeout=600)
        if res.returncode != 0:
            raise RuntimeError(f"c_loop exited {res.returncode}: {res.stderr[-2000:]}")
        best = min(best, float(res.stdout.split()[-1]))
    return best


def engines(rounds: int, systems: dict[str, tuple[Path, dict[str, str]]], exe: Path, plans: dict[str, str]) -> None:
    cols = ("python", "compiled", "libcosim", "ecos", "c")
    data: dict[str, dict[str, list[float]]] = {s: {c: [] for c in cols} for s in systems}
    ratios: dict[str, dict[str, list[float]]] = {s: {} for s in systems}
    used = {}
    for _ in range(rounds):
        for name, (folder, env) in systems.items():
            ours = _python(OURS.format(here=str(HERE), loops=["python", "compiled"],
                                       ssd=str(folder / "SystemStructure.ssd"), n1=N1, n2=N2), env)
            used[name] = ours["used"]
            row = {"python": ours["us"]["python"], "compiled": ours["us"]["compiled"],
                   "libcosim": _python(LIBCOSIM.format(folder=str(folder), warmup=WARMUP, measure=MEASURE), env)["us"],
                   "ecos": _python(ECOS.format(folder=str(folder), h=0.05, warmup=WARMUP, measure=MEASURE), env)["us"],
                   "c": c_loop(exe, plans[name], name.startswith("PythonFMU"), env)}
            for c in cols:
                data[name][c].append(row[c])
            for c in ("python", "libcosim", "ecos", "c"):
                ratios[name].setdefault(c, []).append(row["compiled"] / row[c])
    print(f"\nCPU per 0.05 s step, marginal [us]; medians of {rounds} interleaved rounds "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    print("| system | our master, Python loop (today) | our master, compiled loop | libcosim | ecos (ecospy, C++) "
          "| minimal C loop |")
    print("|---|---|---|---|---|---|")
    for name in systems:
        med = {c: statistics.median(data[name][c]) for c in cols}
        r = {c: statistics.median(ratios[name][c]) for c in ratios[name]}
        lo, hi = min(data[name]["compiled"]), max(data[name]["compiled"])
        print(f"| {name} | {med['python']:.1f} | **{med['compiled']:.1f}** ({lo:.1f}-{hi:.1f}; {r['python']:.2f}x "
              f"today) | {med['libcosim']:.1f} (ours {r['libcosim']:.2f}x) | {med['ecos']:.1f} (ours {r['ecos']:.2f}x) "
              f"| {med['c']:.2f} (ours {r['c']:.2f}x) |")
    for name in systems:
        print(f"  {name}: every round, compiled / today {_span(ratios[name]['python'])}, / libcosim "
              f"{_span(ratios[name]['libcosim'])}, / ecos {_span(ratios[name]['ecos'])}, / C loop "
              f"{_span(ratios[name]['c'])}; loops: {used[name]}")


def _span(xs: list[float]) -> str:
    return f"{min(xs):.2f}-{max(xs):.2f}"


STARTUP_C = r"""
import json, time
import orchestrator.cosim.master  # what every run imports anyway
t0 = time.perf_counter()
from orchestrator.cosim.loop_library import loop_library, unavailable_reason
lib = loop_library()
print("@@" + json.dumps({"s": time.perf_counter() - t0, "ok": lib is not None, "why": unavailable_reason()}))
"""

STARTUP_NUMBA = r"""
import json, sys, time
sys.path.insert(0, {here!r})
import orchestrator.cosim.master  # what every run imports anyway
t0 = time.perf_counter()
import numba_loop
t1 = time.perf_counter()
import numpy as np
# the loop's first call compiles it (or loads it from numba's cache): a system of no components, one step
z = np.zeros((0, 12), dtype=np.int64)
numba_loop._run(z, np.zeros(1), np.zeros(1), np.zeros(1, dtype=np.int64), np.ones(1), np.zeros(1),
                np.zeros(0, dtype=np.int64), np.zeros((2, 0)), 0, 1, 1, 0.0, 0.05, False, 0,
                np.array([numba_loop._address(numba_loop.ctypes.pythonapi.PyErr_CheckSignals),
                          numba_loop._address(numba_loop.ctypes.pythonapi.PyList_Size), id([])], dtype=np.int64),
                np.zeros(2, dtype=np.int64))
print("@@" + json.dumps({{"import": t1 - t0, "s": time.perf_counter() - t0}}))
"""


def choice(rounds: int, systems: dict[str, tuple[Path, dict[str, str]]]) -> None:
    per: dict[str, dict[str, list[float]]] = {s: {"compiled": [], "numba": [], "python": []} for s in systems}
    for _ in range(rounds):
        for name, (folder, env) in systems.items():
            ours = _python(OURS.format(here=str(HERE), loops=["python", "compiled", "numba"],
                                       ssd=str(folder / "SystemStructure.ssd"), n1=N1, n2=N2), env)
            for k in per[name]:
                per[name][k].append(ours["us"][k])
    start: dict[str, list[float]] = {"c cold": [], "c warm": [], "numba cold": [], "numba warm": [],
                                     "numba import": []}
    for _ in range(rounds):
        with tempfile.TemporaryDirectory() as tmp:
            start["c cold"].append(_python(STARTUP_C, {"IQV_LOOP_CACHE_DIR": tmp})["s"])
            start["c warm"].append(_python(STARTUP_C, {"IQV_LOOP_CACHE_DIR": tmp})["s"])
            cold = _python(STARTUP_NUMBA.format(here=str(HERE)), {"NUMBA_CACHE_DIR": tmp})
            start["numba cold"].append(cold["s"])
            warm = _python(STARTUP_NUMBA.format(here=str(HERE)), {"NUMBA_CACHE_DIR": tmp})
            start["numba warm"].append(warm["s"])
            start["numba import"].append(warm["import"])
    print(f"\nchoice: the loop in C (the master's) or in numba, medians of {rounds} rounds "
          f"(load average {os.getloadavg()[0]:.1f})")
    print("| system | Python loop | C library | numba | numba / C |")
    print("|---|---|---|---|---|")
    for name in systems:
        m = {k: statistics.median(v) for k, v in per[name].items()}
        r = statistics.median(n / c for n, c in zip(per[name]["numba"], per[name]["compiled"]))
        print(f"| {name} (CPU per step, us) | {m['python']:.1f} | {m['compiled']:.1f} | {m['numba']:.1f} | {r:.2f} |")
    s = {k: statistics.median(v) for k, v in start.items()}
    print(f"| before the first step, a fresh process (s) | - | cold {s['c cold']:.3f} (gcc), warm {s['c warm']:.4f} | "
          f"cold {s['numba cold']:.2f}, warm {s['numba warm']:.2f} (of which importing numba "
          f"{s['numba import']:.2f}) | warm {s['numba warm'] / s['c warm']:.0f}x |")


GIL = r"""
import json, sys, time
from orchestrator.cosim import compiled_loop
from orchestrator.cosim.master import CoSimulation
from orchestrator.systems.structure import read_system
spec = read_system({ssd!r})
cosim = CoSimulation(spec.components, connections=spec.connections, parameters=spec.parameters)
h = spec.h
api = compiled_loop._PYTHON_API
variants = {{"released": api, "held": (api[0], api[1], 0, 0)}}  # no PyEval_SaveThread/RestoreThread: kept
best = {{(v, n): 1e9 for v in variants for n in ({n1}, {n2})}}
try:
    for _ in range(3):
        for v, a in variants.items():
            compiled_loop._PYTHON_API = a
            for n in ({n1}, {n2}):
                c0 = time.process_time()
                r = cosim.run(n * h, h, ordering="jacobi", loop="compiled")
                best[(v, n)] = min(best[(v, n)], time.process_time() - c0)
                assert r.complete and r.loop == "compiled", (r.error, r.loop)
finally:
    cosim.close()
print("@@" + json.dumps({{"us": {{v: (best[(v, {n2})] - best[(v, {n1})]) / ({n2} - {n1}) * 1e6 for v in variants}}}}),
      flush=True)
from orchestrator.interrupt import exit_process; exit_process(0)
"""


def gil(rounds: int, systems: dict[str, tuple[Path, dict[str, str]]]) -> None:
    """What letting the GIL go around each step costs the compiled loop: released (the master) against held."""
    per: dict[str, dict[str, list[float]]] = {s: {"released": [], "held": []} for s in systems}
    for _ in range(rounds):
        for name, (folder, env) in systems.items():
            res = _python(GIL.format(ssd=str(folder / "SystemStructure.ssd"), n1=N1, n2=N2), env)["us"]
            for k in per[name]:
                per[name][k].append(res[k])
    print(f"\ngil: the compiled loop letting the GIL go around each step or keeping it, CPU per step [us], medians of "
          f"{rounds} rounds (load average {os.getloadavg()[0]:.1f})")
    print("| system | GIL released (the master) | GIL held | released / held (every round) |")
    print("|---|---|---|---|")
    for name in systems:
        m = {k: statistics.median(v) for k, v in per[name].items()}
        r = [a / b for a, b in zip(per[name]["released"], per[name]["held"])]
        print(f"| {name} | {m['released']:.2f} | {m['held']:.2f} | {statistics.median(r):.3f} ({_span(r)}) |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--native-dir", type=Path, default=REPO / "fmus" / "native")
    ap.add_argument("--only", default="engines,choice,gil")
    args = ap.parse_args()
    from orchestrator.build.targets import build_fmus

    build_fmus()
    if not (args.native_dir / "cranger.fmu").is_file():
        sys.exit(f"no native twins in {args.native_dir} (iqv-build native/cranger native/bsiqv native/reference "
                 "native/disturbance, or --native-dir)")
    work = Path(tempfile.mkdtemp(prefix="iqv-bench-engines-"))
    try:
        python, native = write_system(work / "python", None), write_system(work / "native", args.native_dir.resolve())
        numba = {"IQV_NUMBA": "1"}
        systems = {"PythonFMU": (python, {"IQV_NUMBA": "0"}), "PythonFMU, model math in numba": (python, numba),
                   "all native": (native, {})}
        only = args.only.split(",")
        if "engines" in only:
            exe = c_loop_binary(work)
            plans = {n: c_loop_plan(f, work / "unzip" / str(i)) for i, (n, (f, _)) in enumerate(systems.items())}
            engines(args.rounds, systems, exe, plans)
        if "choice" in only:
            choice(args.rounds, systems)
        if "gil" in only:
            gil(args.rounds, systems)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    sys.stdout.flush()
    os._exit(0)  # PythonFMU instances were loaded (docs/design.md F14)


if __name__ == "__main__":
    t_start = time.perf_counter()
    main()
