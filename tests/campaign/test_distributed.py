"""A campaign on a real Dask cluster over TCP on localhost: ``dask scheduler`` + two ``dask worker`` processes.

One worker process is killed (SIGKILL) in the middle of the campaign; the campaign still completes
every case, the killed worker's task running again on a live worker.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import REPO

from orchestrator.campaign import Campaign, make_factor, run_campaign
from orchestrator.model.scenario import Scenario


def _dask(*args: str, env: dict) -> subprocess.Popen:
    # the `dask` console script of this interpreter's environment
    exe = Path(sys.executable).with_name("dask")
    cmd = [str(exe), *args] if exe.is_file() else [sys.executable, "-m", "dask", *args]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=REPO,
                            start_new_session=True)


@pytest.fixture(scope="module")
def cluster(fmus, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dask")
    sched_file = tmp / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg",
               DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0",    # the client retries a lost case once
               DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")  # a worker holds only the case it runs
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address", ":0",
                   "--scheduler-file", str(sched_file), env=env)]
    deadline = time.monotonic() + 60
    while not sched_file.is_file() and time.monotonic() < deadline:
        time.sleep(0.1)
    address = json.loads(sched_file.read_text())["address"]
    assert address.startswith("tcp://127.0.0.1:")
    for i in range(2):
        procs.append(_dask("worker", address, "--nworkers", "1", "--nthreads", "1", "--name", f"w{i}",
                           "--host", "127.0.0.1", "--no-dashboard", env=env))
    from distributed import Client

    client = Client(address, timeout=30, set_as_default=False)
    client.wait_for_workers(2, timeout=60)
    yield address, client
    client.close()
    for p in procs:
        os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def test_campaign_on_a_tcp_scheduler_with_two_workers(cluster, tmp_path):
    address, _ = cluster
    camp = Campaign(base=Scenario(t_final=4.0), factors=[make_factor("controller", ["bsiqv.fmu", "gismc.fmu"]),
                                                         make_factor("x0.psi", "0:1:3")])
    table = run_campaign(camp, tmp_path / "tcp", scheduler=address, progress=False)
    assert len(table) == 6 and (table["status"] == "ok").all()
    assert table["worker"].str.startswith("tcp://127.0.0.1:").all() and table["worker"].nunique() == 2
    assert json.loads((tmp_path / "tcp" / "campaign.json").read_text())["cluster"]["local_cluster"] is False


def test_a_worker_killed_mid_campaign_loses_only_its_task(cluster, tmp_path):
    address, client = cluster
    pids = client.run(os.getpid)                                   # worker address -> process id
    killed: list[int] = []

    def kill_one(row: dict) -> None:
        if not killed and len(seen) >= 3:
            busy = [a for a, keys in client.processing().items() if keys]   # a worker running a case now
            if busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(pids[busy[0]])
        seen.append(row)

    seen: list[dict] = []
    camp = Campaign(base=Scenario(t_final=20.0), factors=[make_factor("x0.psi", "-3:3:14")])  # ~0.3 s a case
    table = run_campaign(camp, tmp_path / "kill", client=client, progress=False, on_row=kill_one)
    assert killed, "no worker was killed"
    assert len(table) == 14 and (table["status"] == "ok").all(), table[["status", "error"]]
    # only the lost task's cases ran again (the engine joins cases into tasks of about 0.25 s, at most an even
    # share of what is left per worker: here at most 7): by us (attempts 2) or, when its result was computed
    # but not yet gathered, by Dask's own rescheduling (attempts stay 1; CI saw "Couldn't gather 1 keys,
    # rescheduling")
    assert (table["attempts"] == 2).sum() <= 7
    lost = sorted(int(i) for i in table.loc[table["attempts"] == 2, "index"])
    assert lost == list(range(lost[0], lost[0] + len(lost))) if lost else True  # one task: consecutive cases
    assert table["key"].is_unique
    again = table[table["attempts"] == 2]
    assert killed[0] not in set(again["pid"])                       # ... on a live worker
    assert len(open(tmp_path / "kill" / "cases.jsonl").read().splitlines()) == 14
