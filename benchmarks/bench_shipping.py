"""What it costs to send a campaign's FMUs to its workers (``--ship-fmus``), on a real ``dask scheduler``.

Run: .venv/bin/python benchmarks/bench_shipping.py [--workers 2] [--rounds 3]

Starts a ``dask scheduler`` and ``--workers`` one-thread ``dask worker`` processes on localhost (they share
this machine's files, so ``--ship-fmus never`` works too), then runs the same small campaign (the three
PythonFMU laws x 2 headings on C-Ranger, 5 s each; then the same on the native twins) with ``--ship-fmus
always`` and ``never``, alternately, ``--rounds`` times each, and prints per mode: the bytes sent to each
worker, the client's read-and-hash time, the registration time (to the scheduler, every worker checked and
stored them), the campaign's wall time, and whether the result columns of the two modes are equal bit for
bit.  Every process it starts is ended at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RUN_COLUMNS = ("worker", "pid", "wall_s", "step_s", "instance_runs", "attempts")
CAMPAIGNS = {
    "pythonfmu": ["--vary", "controller=bsiqv.fmu,gismc.fmu,adsmc.fmu", "--vary", "x0.psi=0,0.5", "--t-final", "5"],
    "native": ["--native", "--vary", "controller=bsiqv.fmu,gismc.fmu,adsmc.fmu", "--vary", "x0.psi=0,0.5",
               "--t-final", "5"],
}


def _dask() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "dask"]


def _end(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)
    except ProcessLookupError:
        pass
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def main() -> None:
    import pandas as pd
    from distributed import Client

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg", IQV_NUMBA=os.environ.get("IQV_NUMBA", "0"),
               DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0")
    tmp = Path(tempfile.mkdtemp(prefix="iqv_bench_ship_"))
    procs = [subprocess.Popen([*_dask(), "scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address",
                               ":0", "--scheduler-file", str(tmp / "s.json")], env=env, cwd=tmp,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        while not (tmp / "s.json").is_file():
            time.sleep(0.05)
        address = json.loads((tmp / "s.json").read_text())["address"]
        for i in range(args.workers):
            procs.append(subprocess.Popen([*_dask(), "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--host", "127.0.0.1", "--no-dashboard", "--local-directory",
                                           str(tmp / f"w{i}")], env=env, cwd=tmp, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL, start_new_session=True))
        with Client(address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(args.workers, timeout=120)
        print(f"{args.workers} worker(s) on {address}; IQV_NUMBA={env['IQV_NUMBA']}")
        for label, campaign in CAMPAIGNS.items():
            stats: dict[str, list[tuple[float, float, float, int]]] = {"always": [], "never": []}
            tables: dict[str, object] = {}
            for r in range(args.rounds):
                for mode in ("always", "never"):
                    out = tmp / f"{label}-{mode}-{r}"
                    t0 = time.perf_counter()
                    subprocess.run([sys.executable, "-m", "orchestrator.cli", "sweep", "--scheduler", address,
                                    *campaign, "--ship-fmus", mode, "--out", str(out), "-q", "--no-plots"],
                                   check=True, env=env, cwd=REPO)
                    wall = time.perf_counter() - t0
                    sent = json.loads((out / "campaign.json").read_text())["cluster"].get("fmus_sent") or {}
                    stats[mode].append((wall, sent.get("read_and_hash_s", 0.0), sent.get("send_s", 0.0),
                                        sent.get("bytes_per_worker", 0)))
                    frame = pd.read_parquet(out / "results.parquet").sort_values("key").reset_index(drop=True)
                    tables[mode] = frame[[c for c in frame.columns if c not in RUN_COLUMNS]]
            equal = tables["always"].equals(tables["never"])  # type: ignore[attr-defined]
            for mode, rows in stats.items():
                wall, read, send, nbytes = (statistics.median(x) for x in zip(*rows))
                print(f"{label:9s} --ship-fmus {mode:6s}: {nbytes / 1e6:5.2f} MB per worker, read+hash {read:.3f} s, "
                      f"sent+stored {send:.3f} s, whole iqv-sweep {wall:.2f} s (median of {len(rows)})")
            print(f"{label:9s} result columns equal bit for bit between the modes: {equal}")
    finally:
        for p in reversed(procs):
            _end(p)


if __name__ == "__main__":
    main()
