"""Where a step goes, from the compiled floor to the command line, as one table (issue 9's targets).

Run: .venv/bin/python benchmarks/bench_speed.py [--repeats 5] [--old PATH]

Every row is a median over ``--repeats`` interleaved rounds; in each round every measurement runs in
a fresh worker process, once with the compiled path (``IQV_NUMBA=1``) and once without
(``IQV_NUMBA=0``), one after the other, so both see the same machine load.  C-Ranger, BS-IQV, the
linear path, 80 s: 1600 steps of 0.05 s, 10 RK4 substeps.

* compiled floor: the whole loop as one compiled function that records nothing;
* in-process loop: ``orchestrator.cosim.inprocess.simulate_inprocess`` (every column recorded);
* FMU master: ``CoSimulation.run`` on the default scenario, stepping only (four PythonFMU FMUs);
* libcosim: the same four FMUs stepped by libcosim (Jacobi), from the system file we write;
* ``iqv-cosim --no-plots``: the whole command, wall time (FMUs already built).

``--old PATH`` adds the in-process loop, the FMU master and ``iqv-cosim`` of another checkout (e.g. a
worktree of the commit before the speed work) to the same rounds, pure Python, for "today" figures
measured side by side.  Ratios are formed within one round and the medians of the ratios printed.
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

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent

WORKER = """
import json, sys, time
sys.path.insert(0, {here!r})
out = {{}}
import bench_compiled as b
out["floor"] = b.time_compiled_floor()
out["inprocess"] = b.time_inprocess()
out["master"] = b.time_fmu_master()
from plant_fmu import compiled
out["enabled"] = compiled.ENABLED
print("@@" + json.dumps(out), flush=True)
from orchestrator.interrupt import exit_process; exit_process(0)
"""

OLD_WORKER = """
import json, time
from controller_fmu.bsiqv import Law
try:  # the old layout first (a newer module of the same name may be importable from the editable install)
    from controller_fmu.common import gain_preset
except ImportError:
    from controller_fmu.laws import gain_preset
from orchestrator.cosim.inprocess import simulate_inprocess
from plant_fmu.vehicles import load_vehicle
try:
    from orchestrator.model.scenario import build_cosimulation
except ImportError:
    from orchestrator.cosim.plan import build_cosimulation
from orchestrator.model.scenario import Scenario
p = load_vehicle("cranger")
best = 1e9
for _ in range(3):
    t0 = time.perf_counter(); simulate_inprocess(p, Law(p, gain_preset("bsiqv", "cranger", "linear")), "linear", 80.0)
    best = min(best, time.perf_counter() - t0)
cosim, _ = build_cosimulation(Scenario())
m = 1e9
for _ in range(3):
    m = min(m, cosim.run(80.0).wall_time)
cosim.close()
print("@@" + json.dumps({"inprocess": best / 1600 * 1e6, "master": m / 1600 * 1e6}), flush=True)
from orchestrator.interrupt import exit_process; exit_process(0)
"""


def _env(repo: Path, env: dict[str, str]) -> dict[str, str]:
    """The child's environment: ours without PYTHONDONTWRITEBYTECODE (a user's Python keeps its .pyc files,
    and without them every start compiles our modules again: 70 ms of a run here)."""
    out = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return dict(out, PYTHONPATH=str(repo), MPLBACKEND="Agg", **env)


def _python(code: str, repo: Path, env: dict[str, str]) -> dict:
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=repo,
                         env=_env(repo, env))
    line = next((ln for ln in res.stdout.splitlines() if ln.startswith("@@")), None)
    if line is None:
        raise RuntimeError(f"worker failed in {repo}:\n{res.stderr[-3000:]}")
    return json.loads(line[2:])


def _cli(repo: Path, env: dict[str, str]) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "orchestrator.cli", "cosim", "--out", str(Path(tmp) / "r"), "-q", "--no-plots"]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=repo, env=_env(repo, env))
        return time.perf_counter() - t0


def _libcosim() -> float:
    code = ("import json, sys, tempfile, time\n"
            "from orchestrator.systems.structure import spec_from_scenario, write_osp\n"
            "from orchestrator.model.scenario import Scenario\n"
            "from orchestrator.systems.libcosim import run_libcosim\n"
            "d = tempfile.mkdtemp(); write_osp(spec_from_scenario(Scenario()), d)\n"
            "t0 = time.perf_counter(); run_libcosim(d + '/OspSystemStructure.xml', 1600, {'plant': ['x']})\n"
            "print('@@' + json.dumps({'libcosim': (time.perf_counter() - t0) / 1600 * 1e6}), flush=True)\n"
            "from orchestrator.interrupt import exit_process; exit_process(0)\n")
    return _python(code, REPO, {"IQV_NUMBA": "0"})["libcosim"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--old", type=Path, help="another checkout to measure side by side (pure Python)")
    args = ap.parse_args()
    from orchestrator.build.targets import build_fmus

    build_fmus()
    if args.old:
        subprocess.run([sys.executable, "-c", "from orchestrator.build.targets import build_fmus; build_fmus()"],
                       check=True, cwd=args.old, env=dict(os.environ, PYTHONPATH=str(args.old)))
    rows: dict[str, list[float]] = {}

    def add(key: str, value: float) -> None:
        rows.setdefault(key, []).append(value)

    for mode in ("1", "0"):  # warm-up: fill the pyc and numba caches of both checkouts
        _cli(REPO, {"IQV_NUMBA": mode})
    if args.old:
        _cli(args.old, {})
    for _ in range(args.repeats):
        for mode, env in (("compiled", {"IQV_NUMBA": "1"}), ("python", {"IQV_NUMBA": "0"})):
            out = _python(WORKER.format(here=str(HERE)), REPO, env)
            assert out.pop("enabled") is (mode == "compiled"), "the worker did not run the path asked for"
            for k, v in out.items():
                add(f"{k} [{mode}]", v)
            add(f"iqv-cosim --no-plots [{mode}]", _cli(REPO, env))
            add(f"ratio master / in-process [{mode}]", out["master"] / out["inprocess"])
            add(f"ratio in-process / floor [{mode}]", out["inprocess"] / out["floor"])
        add("libcosim [python]", _libcosim())
        if args.old:
            old = _python(OLD_WORKER, args.old, {})
            add("in-process, old checkout", old["inprocess"])
            add("master, old checkout", old["master"])
            add("ratio master / in-process, old checkout", old["master"] / old["inprocess"])
            add("iqv-cosim --no-plots, old checkout", _cli(args.old, {}))
    print(f"{'measurement (median of ' + str(args.repeats) + ' interleaved rounds)':<58}{'value':>12}")
    for key, vals in rows.items():
        unit = "" if key.startswith("ratio") else (" s" if "iqv-cosim" in key else " us/step")
        print(f"{key:<58}{statistics.median(vals):>12.3g}{unit}")


if __name__ == "__main__":
    main()
