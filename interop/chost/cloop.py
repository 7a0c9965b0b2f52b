"""Run a scenario's closed loop in the C host ``cloop.c``: FMUs without Python, outside any Python process.

``python -m interop.chost.cloop [--native] [--plant cranger.fmu] [--controller bsiqv.fmu] [--trajectory linear]
[--repeats N]`` prints the host's time per step; :func:`run_loop` returns the recorded rows.

The scenario is planned by our own planner (:func:`orchestrator.cosim.plan.plan_scenario`: the gain preset,
the start, the nominal model, the connections by name), then handed to the C host as a text file: each FMU's
extracted binary, GUID and resources, the values to set, the connections and the recorded columns (every Real
output, as the master records them).  The host runs the master's Gauss-Seidel scheme (controller, plant,
sources) and the importers' life cycle (instantiate, set up, initialise, step, terminate, free, ``dlclose``),
so its rows can be compared with ``CoSimulation.run``'s bit for bit.  Only FMUs that need no Python in the
host are meant for it: the native twins (``--native``: :func:`orchestrator.cosim.native.native_scenario`) and
the ``*_me`` plants.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "cloop.c"
DEFAULT_BUILD = HERE.parent / "build"


class LoopError(RuntimeError):
    """The C loop host could not be built or failed (the message says why)."""


class LoopRun(NamedTuple):
    """What :func:`run_loop` measured."""

    columns: list[str]          #: ``component.variable``, as the master names its recorded columns
    rows: np.ndarray            #: N_STEPS + 1 rows of the recorded columns (row 0: after initialisation)
    us_per_step: float          #: the stepping loop's wall time per step, best of the repeats [us]
    cpu_us_per_step: float      #: the same in process CPU time [us]
    returncode: int
    stderr: str


def build_loop_host(build_dir: Path = DEFAULT_BUILD, cc: str | None = None) -> Path:
    """Compile ``cloop.c`` into ``build_dir/cloop`` (skipped if the binary is newer than the source)."""
    from .run import compile_host

    return compile_host(SOURCE, Path(build_dir) / "cloop", cc or os.environ.get("CC") or "gcc", LoopError)


def loop_plan(plan: Any, folder: Path, repeats: int = 1) -> tuple[str, list[str]]:
    """The C host's plan file for an :class:`orchestrator.cosim.plan.Plan`, its FMUs extracted under ``folder``;
    returns the text and the recorded columns."""
    from orchestrator.model.connections import match_by_name
    from orchestrator.model.roles import ROLES

    sc = plan.scenario
    lines: list[str] = []
    columns: list[str] = []
    bus: dict[tuple[str, str], int] = {}
    for role in ROLES:
        desc = plan.descriptions[role]
        if "CoSimulation" not in desc.interfaces or desc.fmi_version != "2.0":
            raise LoopError(f"{role}: {desc.path.name} is not an FMI 2.0 Co-Simulation FMU")
        where = folder / role
        with zipfile.ZipFile(desc.path) as z:
            z.extractall(where)
            if "resources/slavemodule.txt" in z.namelist():
                raise LoopError(f"{role}: {desc.path.name} is a PythonFMU FMU (it needs Python in the host); "
                                "use its native twin (--native)")
        lib = where / "binaries" / desc.platform_dir / f"{desc.identifiers['CoSimulation']}.so"
        (where / "resources").mkdir(exist_ok=True)
        lines.append(f"fmu {role} {lib} {desc.md.guid} {(where / 'resources').as_uri()}")
    for role in ROLES:
        variables = plan.descriptions[role].variables
        for name, value in plan.views[role].to_real(plan.parameters.get(role, {})).items():
            v = variables[name]
            if v.type == "Real":
                lines.append(f"real {role} {v.valueReference} {float(value).hex()}")
            else:
                lines.append(f"int {role} {v.valueReference} {int(value)}")
    for role in ROLES:
        for name, v in plan.descriptions[role].variables.items():
            if v.causality == "output" and v.type == "Real":
                bus[(role, name)] = len(bus)
                lines.append(f"out {role} {v.valueReference}")
                columns.append(f"{role}.{name}")
    for c in match_by_name(plan.views):
        vr = plan.descriptions[c.dst].variables[c.dst_var].valueReference
        lines.append(f"conn {c.dst} {vr} {bus[(c.src, c.src_var)]} {float(c.gain).hex()} {float(c.offset).hex()}")
    lines += [f"record {i}" for i in range(len(bus))]
    n_steps = int(round(sc.final_time / sc.h))
    if sc.ordering != "gauss-seidel":
        raise LoopError(f"the C loop host runs the gauss-seidel ordering only, not {sc.ordering}")
    lines.append(f"run {0.0.hex()} {float(sc.final_time).hex()} {float(sc.h).hex()} {n_steps} "
                 f"{list(ROLES).index('plant')} {repeats}")
    return "\n".join(lines) + "\n", columns


def run_loop(sc: Any, repeats: int = 1, timeout: float = 600.0, build_dir: Path = DEFAULT_BUILD) -> LoopRun:
    """Plan ``sc`` (an :class:`orchestrator.model.scenario.Scenario`) and run it in the C host ``repeats`` times;
    the rows are the last run's, the times the best.  A failing host raises :class:`LoopError`."""
    from orchestrator.cosim.plan import plan_scenario

    exe = build_loop_host(build_dir)
    plan = plan_scenario(sc)
    with tempfile.TemporaryDirectory(prefix="cloop_") as tmp:
        text, columns = loop_plan(plan, Path(tmp), repeats)
        (Path(tmp) / "plan.txt").write_text(text)
        env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
        res = subprocess.run([str(exe), str(Path(tmp) / "plan.txt")], capture_output=True, text=True, env=env,
                             timeout=timeout, cwd=tmp)
    if res.returncode != 0:
        raise LoopError(f"cloop exited with {res.returncode}:\n{res.stderr[-3000:]}")
    body = [ln for ln in res.stdout.splitlines() if ln and not ln.startswith("#")]
    rows = np.array([[float.fromhex(x) for x in ln.split()] for ln in body])
    wall, cpu = (float(x) for x in res.stdout.rsplit("# us_per_step ", 1)[1].split())
    return LoopRun(columns, rows, wall, cpu, res.returncode, res.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    from orchestrator.cosim.native import native_scenario
    from orchestrator.model.scenario import Scenario

    ap = argparse.ArgumentParser(prog="python -m interop.chost.cloop", description=__doc__.split("\n\n")[0])
    ap.add_argument("--plant", default="cranger.fmu")
    ap.add_argument("--controller", default="bsiqv.fmu")
    ap.add_argument("--trajectory", default="linear")
    ap.add_argument("--native", action="store_true", help="the native twins of our FMUs")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    sc = Scenario(plant=args.plant, controller=args.controller, trajectory=args.trajectory)
    run = run_loop(native_scenario(sc) if args.native else sc, repeats=args.repeats)
    print(f"{len(run.rows) - 1} steps, {len(run.columns)} columns: {run.us_per_step:.3f} us/step wall, "
          f"{run.cpu_us_per_step:.3f} us/step CPU (best of {args.repeats})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
