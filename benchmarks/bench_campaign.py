"""The campaign engine's speed: per-case overhead, worker scaling, the paper suite, Monte-Carlo throughput.

Run: .venv/bin/python benchmarks/bench_campaign.py [--only overhead,scaling,paper,mc,tasks,inprocess]
     [--mc-cases 1000]

Sections (each prints what it measured; timings on a shared machine are noisy, so the comparisons are
made side by side in one run):

overhead   this process as one worker, C-Ranger/BS-IQV 80 s cases on warm instances, the PythonFMU FMUs and
           their native twins (``--native``), in the loop the workers use (the compiled one; the table's
           ``loop`` column is printed): case wall time against the master's stepping time, the rest split
           into planning, fmi2Reset + initialisation + metrics, and the row; and the same case as a fresh
           ``iqv-cosim`` process (what one-process-per-run costs), and the compiled loop's own set-up per case
           (its bus and its struct over the arrays; built once per warm CoSimulation and re-armed per case).
           Numba as on the workers: run it with ``IQV_NUMBA=1`` for the workers' compiled model math
scaling    the same 60-case campaign on running LocalClusters of 1 and of 2 workers, interleaved
           (1, 2, 1, 2, 1, 2): throughput ratio (each run includes the campaign's own planning and writing)
paper      the 18 main paper cases (no figures) and the whole 83-run suite through the engine
mc         an N-case C-Ranger Monte-Carlo (model error, uniform +-0.2 on m11, m22, m33, X_u, N_r) through
           the PythonFMU FMUs and through their native twins on 2 workers
tasks      the native Monte-Carlo with one case per task against the default (cases joined into tasks of
           about 0.25 s), alternately, twice each
inprocess  the same Monte-Carlo with the in-process engine (batches of 64 cases per task): cases/s and
           the time 100,000 cases would take at that rate
"""

from __future__ import annotations

import argparse
import logging
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from orchestrator.build.targets import build_fmus
from orchestrator.campaign import Campaign, make_factor, run_campaign
from orchestrator.campaign.engine import CLUSTER_CONFIG
from orchestrator.model.scenario import Scenario

REPO = Path(__file__).resolve().parents[1]


def overhead(n: int = 12) -> None:
    """Per-case overhead on a warm worker, PythonFMU FMUs and their native twins (the compiled loop, as the
    workers run it): a case's wall time against its stepping, and where the rest goes."""
    from orchestrator.campaign.cases import cosim_command
    from orchestrator.campaign.expand import expand
    from orchestrator.campaign.worker import close_warm, outcome_row, run_fmu_case, warm_cosimulation
    from orchestrator.cosim import master
    from orchestrator.cosim.plan import plan_scenario
    from orchestrator.cosim.run import run_plan

    setup: list[float] = []  # the compiled loop's own set-up per case: its bus and its struct over the arrays
    timed = [(cls, name, getattr(cls, name)) for cls, name in ((master.CoSimulation, "_compiled_loop"),
                                                              (master._Bus, "__init__"))]

    def timing(fn):  # noqa: ANN001, ANN202
        def wrapped(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                setup[-1] += time.perf_counter() - t
        return wrapped

    for native in (False, True):
        cases = expand(Campaign(native=native, factors=[make_factor("x0.psi", f"0.5:1.0:{n + 1}")]))
        run_fmu_case(cases[0])  # loads the FMUs (not counted)
        for cls, name, fn in timed:
            setattr(cls, name, timing(fn))
        rows = []
        setup.clear()
        for c in cases[1:]:
            setup.append(0.0)
            rows.append(run_fmu_case(c))
        for cls, name, fn in timed:
            setattr(cls, name, fn)
        parts: dict[str, list[float]] = {"plan": [], "run": [], "step": [], "row": []}
        for c in cases[1:]:  # the same case in its parts: planning, run_plan (reset, initialisation,
            t0 = time.perf_counter()  # stepping, metrics), filling the row
            plan = plan_scenario(c.to_scenario(), build_missing=False)
            t1 = time.perf_counter()
            outcome = run_plan(plan, cosim=warm_cosimulation(plan))
            t2 = time.perf_counter()
            outcome_row({}, outcome)
            t3 = time.perf_counter()
            parts["plan"].append(t1 - t0)
            parts["run"].append(t2 - t1 - outcome.result.wall_time)
            parts["step"].append(outcome.result.wall_time)
            parts["row"].append(t3 - t2)
        close_warm()
        wall = statistics.median(r["wall_s"] for r in rows)
        step = statistics.median(r["step_s"] for r in rows)
        med = {k: statistics.median(v) for k, v in parts.items()}
        fresh = []
        for c in cases[1:4]:
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "orchestrator.cli", "cosim", *cosim_command(c), "--out",
                                tmp + "/r", "--no-plots", "-q"], check=True, cwd=REPO)
                fresh.append(time.perf_counter() - t0)
        loops = sorted({str(r["loop"]) for r in rows})
        print(f"overhead ({'native twins' if native else 'PythonFMU'}, loop {', '.join(loops)}, numba "
              f"{sorted({bool(r['compiled']) for r in rows})}): warm case {wall * 1e3:.1f} ms = stepping "
              f"{step * 1e3:.1f} ms + {(wall - step) * 1e3:.1f} ms ({100 * (wall - step) / step:.1f} % of the "
              f"stepping), median of {len(rows)}; the rest: planning {med['plan'] * 1e3:.1f} ms, reset + "
              f"initialisation + metrics {med['run'] * 1e3:.1f} ms, the row {med['row'] * 1e3:.2f} ms; "
              f"a fresh iqv-cosim process per case {statistics.median(fresh):.3f} s (median of {len(fresh)}); "
              f"the compiled loop's own set-up (bus and loop struct) {statistics.median(setup) * 1e3:.3f} ms a case "
              f"({100 * statistics.median(setup) / step:.2f} % of the stepping)")


def _campaign(n: int, t_final: float | None = None) -> Campaign:
    return Campaign(base=Scenario(t_final=t_final), factors=[make_factor("x0.psi", f"0.2:1.2:{n}")])


def scaling(n: int = 60) -> None:
    import dask
    from distributed import Client, LocalCluster

    clients = {}
    with dask.config.set(CLUSTER_CONFIG):
        for workers in (1, 2):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                                   silence_logs=logging.ERROR)
            clients[workers] = (Client(cluster, set_as_default=False), cluster)
    times: dict[int, list[float]] = {1: [], 2: []}
    try:
        for workers in (1, 2, 1, 2, 1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                table = run_campaign(_campaign(n), tmp, client=clients[workers][0], progress=False)
                times[workers].append(time.perf_counter() - t0)
                assert (table["status"] == "ok").all()
    finally:
        for client, cluster in clients.values():
            client.close()
            cluster.close()
    one, two = statistics.median(times[1]), statistics.median(times[2])
    print(f"scaling: {n} cases (C-Ranger/BS-IQV 80 s) on a running LocalCluster, interleaved 1/2/1/2/1/2: "
          f"1 worker {one:.2f} s ({n / one:.2f} cases/s), 2 workers {two:.2f} s ({n / two:.2f} cases/s); "
          f"throughput ratio {one / two:.2f} (medians of 3; all runs 1 worker {[round(t, 2) for t in times[1]]}, "
          f"2 workers {[round(t, 2) for t in times[2]]})")


def paper() -> None:
    from orchestrator.suite.cases import evidence_cases, main_cases
    from orchestrator.suite.runs import run_suite

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_suite(main_cases(), Path(tmp), 2, lambda c: False, progress=False)
        main = time.perf_counter() - t0
    assert all(r["complete"] for r in res.values())
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_suite(main_cases() + evidence_cases(), Path(tmp), 2, lambda c: False, progress=False)
        full = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_suite(main_cases() + evidence_cases(), Path(tmp), 2, lambda c: c.tag == "main", progress=False)
        plots = time.perf_counter() - t0
    print(f"paper: 18 main cases {main:.1f} s; 83 runs {full:.1f} s without figures, {plots:.1f} s with the "
          "main runs' panels (2 workers, cluster start-up included, report not included)")


def _mc(n: int, engine: str, out: str, native: bool = False, batch: int | None = None) -> tuple[float, object]:
    errs = [make_factor(f"error.{p}", "uniform(-0.2, 0.2)") for p in ("m11", "m22", "m33", "X_u", "N_r")]
    camp = Campaign(factors=errs, design="random", samples=n, seed=1, engine=engine, native=native)
    t0 = time.perf_counter()
    table = run_campaign(camp, out, workers=2, progress=False, batch=batch)
    return time.perf_counter() - t0, table


def mc(n: int) -> None:
    for native in (False, True):
        with tempfile.TemporaryDirectory() as tmp:
            wall, table = _mc(n, "fmu", tmp, native)
        ok = int((table["status"] == "ok").sum())
        print(f"mc: {n} C-Ranger cases through the {'native twins' if native else 'PythonFMU FMUs'} on 2 workers: "
              f"{wall:.1f} s ({n / wall:.2f} cases/s, {ok} ok); stepping {table['step_s'].sum():.1f} s of "
              f"{table['wall_s'].sum():.1f} s worker time")


def tasks(n: int, rounds: int = 2) -> None:
    """The FMU engine's tasks: one case per task (``batch=1``) against cases joined into tasks of about
    FMU_TASK_S (the default), the same N-case native Monte-Carlo, alternately."""
    walls: dict[str, list[float]] = {"one case per task": [], "joined (default)": []}
    for _ in range(rounds):
        for label, batch in (("one case per task", 1), ("joined (default)", None)):
            with tempfile.TemporaryDirectory() as tmp:
                wall, table = _mc(n, "fmu", tmp, native=True, batch=batch)
            assert int((table["status"] == "ok").sum()) == n
            walls[label].append(wall)
    one, joined = walls["one case per task"], walls["joined (default)"]
    print(f"tasks: {n} native cases on 2 workers, {rounds} rounds alternately: one case per task "
          f"{', '.join(f'{w:.1f}' for w in one)} s; joined {', '.join(f'{w:.1f}' for w in joined)} s; "
          f"joined / one per task {', '.join(f'{j / o:.2f}' for j, o in zip(joined, one))}")


def inprocess(n: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        wall, table = _mc(n, "inprocess", tmp)
    rate = n / wall
    print(f"inprocess: {n} C-Ranger cases, in-process engine on 2 workers: {wall:.1f} s ({rate:.2f} cases/s); "
          f"100,000 cases at this rate: {100_000 / rate / 60:.0f} min")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default="overhead,scaling,paper,mc,tasks,inprocess")
    ap.add_argument("--mc-cases", type=int, default=1000)
    ap.add_argument("--inprocess-cases", type=int, default=400)
    ap.add_argument("--scaling-cases", type=int, default=60)
    args = ap.parse_args()
    build_fmus()
    only = args.only.split(",")
    if "overhead" in only:
        overhead()
    if "scaling" in only:
        scaling(args.scaling_cases)
    if "paper" in only:
        paper()
    if "mc" in only:
        mc(args.mc_cases)
    if "tasks" in only:
        tasks(args.mc_cases)
    if "inprocess" in only:
        inprocess(args.inprocess_cases)


if __name__ == "__main__":
    main()
    from orchestrator.interrupt import exit_process

    exit_process(0)
