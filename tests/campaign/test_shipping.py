"""FMUs that travel with a campaign: a real ``dask scheduler`` and ``dask worker`` that cannot see the client's FMUs.

Isolation: each worker runs in a mount namespace of its own (``unshare --mount``, as root; else an
unprivileged user namespace, ``unshare --user --map-root-user --mount``) in which an empty tmpfs is mounted
over the client's FMU folder (``fmus/``, which is also where the worker itself would look for our FMUs).  The
tests skip, saying why, where neither namespace can be made.  A probe task on the worker shows that the files
are not there; ``--ship-fmus never`` on that worker fails every case ("no such FMU file"); the default sends
them and the table equals a local run's (a LocalCluster on the client's files) bit for bit in every result
column.  A worker that joins after the files were sent gets them (the scheduler hands it the plugin).  A
worker whose local directory is a 256 kB tmpfs cannot store any PythonFMU FMU: its cases are rows with reason
``fmu-transfer`` and the disk's error, and the campaign ends normally.

Both runs use the pure-Python model path (``IQV_NUMBA=0``: no numba start-up on the fresh workers); the
compiled path gives the same numbers (README, "Campaigns").  Processes are waited for by what they publish
(the scheduler file, the worker's name in the scheduler's list), never by fixed sleeps, and each worker's
whole process group is ended after its test.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import REPO

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mount namespaces are Linux's")

#: the result columns that differ between two runs of the same case (where and how long it ran)
RUN_COLUMNS = ("worker", "pid", "wall_s", "step_s", "instance_runs", "attempts")
#: two controllers of the same file name (a PythonFMU FMU and its native twin): two files, two hashes
VARY = ["--vary", "x0.psi=0,0.5", "--vary", "controller=bsiqv.fmu,native/bsiqv.fmu", "--t-final", "5"]
FILES = ("cranger.fmu", "bsiqv.fmu", "native/bsiqv.fmu", "reference.fmu", "disturbance.fmu")


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg", IQV_NUMBA="0",
                DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0",
                DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")


def _dask() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "dask"]


def _namespace(hidden: Path) -> list[str]:
    """The ``unshare`` prefix that lets a shell mount a tmpfs over ``hidden`` (skip if none can)."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1): a mount namespace is needed to hide the client's FMU folder from the worker")
    tried = []
    for prefix in (["unshare", "--mount", "--kill-child"],
                   ["unshare", "--user", "--map-root-user", "--mount", "--kill-child"]):
        probe = f"mount -t tmpfs none {shlex.quote(str(hidden))} && test -z \"$(ls -A {shlex.quote(str(hidden))})\""
        res = subprocess.run([*prefix, "sh", "-c", probe], capture_output=True, text=True, timeout=30)
        if res.returncode == 0:
            return prefix
        tried.append(f"{' '.join(prefix[:-1])}: {res.stderr.strip() or res.returncode}")
    pytest.skip("cannot make a mount namespace that hides the FMU folder from the worker (" + "; ".join(tried) + ")")


def _end(proc: subprocess.Popen) -> None:
    """End a process group we started (SIGTERM, then SIGKILL) and reap its leader."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 30  # the nanny's worker process is in the same group: wait until none is left
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def scheduler(fmus, tmp_path_factory) -> Iterator[tuple[str, object, list[str], Path]]:
    """(address, client, namespace prefix, hidden folder): a ``dask scheduler`` process on localhost."""
    from distributed import Client

    hidden = Path(fmus).resolve()
    prefix = _namespace(hidden)
    tmp = tmp_path_factory.mktemp("ship")
    sched_file = tmp / "scheduler.json"
    proc = subprocess.Popen([*_dask(), "scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address",
                             ":0", "--scheduler-file", str(sched_file)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=_env(), cwd=tmp, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not sched_file.is_file() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert sched_file.is_file(), f"the scheduler did not start (rc {proc.poll()})"
        address = json.loads(sched_file.read_text())["address"]
        client = Client(address, timeout=30, set_as_default=False)
        try:
            yield address, client, prefix, hidden
        finally:
            client.close()
    finally:
        _end(proc)


@contextlib.contextmanager
def _worker(scheduler, tmp: Path, name: str, scratch_size: str | None = None,
            also_hidden: tuple[Path, ...] = ()) -> Iterator[str]:
    """A ``dask worker`` in its own mount namespace, the client's FMU folder (and ``also_hidden``) hidden; its
    address once the scheduler lists it.  ``scratch_size``: its local directory is a tmpfs of that size."""
    address, client, prefix, hidden = scheduler
    scratch = tmp / f"scratch-{name}"
    scratch.mkdir()
    mounts = [f"mount -t tmpfs none {shlex.quote(str(folder))}" for folder in (hidden, *also_hidden)]
    if scratch_size:
        mounts.append(f"mount -t tmpfs -o size={scratch_size} none {shlex.quote(str(scratch))}")
    cmd = shlex.join([*_dask(), "worker", address, "--name", name, "--nworkers", "1", "--nthreads", "1",
                      "--host", "127.0.0.1", "--no-dashboard", "--local-directory", str(scratch)])
    log = open(tmp / f"{name}.log", "w")
    proc = subprocess.Popen([*prefix, "sh", "-c", " && ".join([*mounts, f"exec {cmd}"])], stdout=log,
                            stderr=subprocess.STDOUT, env=_env(), cwd=tmp, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        found = None
        while found is None and proc.poll() is None and time.monotonic() < deadline:
            workers = client.scheduler_info(n_workers=-1)["workers"]
            found = next((a for a, w in workers.items() if w.get("name") == name), None)
            time.sleep(0.05)
        assert found, f"worker {name} did not register (rc {proc.poll()}): {(tmp / f'{name}.log').read_text()[-2000:]}"
        yield found
    finally:
        _end(proc)
        log.close()
        deadline = time.monotonic() + 30  # the scheduler has let it go before the next test counts its workers
        while time.monotonic() < deadline and any(w.get("name") == name for w in
                                                  client.scheduler_info(n_workers=-1)["workers"].values()):
            time.sleep(0.05)


def _sweep_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "orchestrator.cli", "sweep", *args, "--no-plots"]


def _sweep(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(_sweep_cmd(*args), capture_output=True, text=True, timeout=180, env=_env(), cwd=REPO)


def _local_runs(runs: list[tuple[Path, list[str]]]) -> subprocess.Popen:
    """The local reference runs (``--workers 1``, a LocalCluster on the client's files), one after the other
    in a background shell while the remote ones run."""
    script = " && ".join(shlex.join(_sweep_cmd("--workers", "1", *args, "--out", str(out), "-q"))
                         for out, args in runs)
    return subprocess.Popen(["sh", "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(), cwd=REPO, start_new_session=True)


def test_a_campaign_on_a_worker_that_cannot_see_the_fmus_equals_a_local_run(scheduler, fmus, tmp_path):
    hidden = scheduler[3]
    # a third-party plant (the native C vessel of interop/) and its mapping file, in a folder of the client's
    own = tmp_path / "client"
    res = subprocess.run([sys.executable, "-m", "interop.native_vessel.build", "cranger", "--dest", str(own)],
                         capture_output=True, text=True, timeout=120, env=_env(), cwd=REPO)
    assert res.returncode == 0, res.stderr
    shutil.copy(REPO / "interop" / "native_vessel" / "mapping.txt", own / "mapping.txt")
    third = ["--plant", str(own / "Vessel3DOF_cranger.fmu"), "--map", str(own / "mapping.txt"), "--vehicle",
             "cranger", "--vary", "x0.psi=0,0.5", "--t-final", "5"]
    local = _local_runs([(tmp_path / "local", VARY), (tmp_path / "local-third", third)])
    try:
        _remote_runs(scheduler, tmp_path, own, third)
        _, err = local.communicate(timeout=180)
        assert local.returncode == 0, err
    finally:
        if local.poll() is None:
            _end(local)
    cost = _check_equal(tmp_path, hidden, own)
    print(f"shipped to 1 worker: {cost}")


def _remote_runs(scheduler, tmp_path: Path, own: Path, third: list[str]) -> None:
    import pandas as pd

    address, client, _, hidden = scheduler
    with _worker(scheduler, tmp_path, "blind", also_hidden=(own,)) as worker:
        # the worker really lacks the files: its view of the client's FMU folders is an empty tmpfs
        assert (hidden / "native").is_dir()
        assert client.run(os.listdir, str(hidden), workers=[worker])[worker] == []
        assert client.run(os.listdir, str(own), workers=[worker])[worker] == []
        for path in [*(hidden / n for n in FILES), own / "Vessel3DOF_cranger.fmu", own / "mapping.txt"]:
            assert path.is_file()
            assert client.run(os.path.exists, str(path), workers=[worker])[worker] is False
        # ... so without the files travelling every case fails there
        res = _sweep("--scheduler", address, *VARY, "--ship-fmus", "never", "--out", str(tmp_path / "never"), "-q")
        assert res.returncode == 0, res.stderr
        never = pd.read_parquet(tmp_path / "never" / "results.parquet")
        assert (never["status"] == "failed").all() and never["error"].str.contains("no such FMU file").all()
        # by default they travel
        res = _sweep("--scheduler", address, *VARY, "--out", str(tmp_path / "remote"))
        assert res.returncode == 0, res.stderr
        assert "sent 5 file(s) (FMUs" in res.stderr and "Traceback" not in res.stderr
        res = _sweep("--scheduler", address, *third, "--out", str(tmp_path / "remote-third"), "-q")
        assert res.returncode == 0, res.stderr
        (tmp_path / "worker.txt").write_text(worker)


def _check_equal(tmp_path: Path, hidden: Path, own: Path) -> str:
    """The remote tables equal the local ones in every result column; the manifest says what travelled."""
    import pandas as pd

    worker = (tmp_path / "worker.txt").read_text()
    for remote_out, local_out in (("remote", "local"), ("remote-third", "local-third")):
        remote = pd.read_parquet(tmp_path / remote_out / "results.parquet").sort_values("key").reset_index(drop=True)
        local = pd.read_parquet(tmp_path / local_out / "results.parquet").sort_values("key").reset_index(drop=True)
        assert len(remote) == len(local) and (remote["status"] == "ok").all(), remote[["status", "error"]]
        assert remote["worker"].eq(worker).all() and not remote["compiled"].any()
        columns = [c for c in local.columns if c not in RUN_COLUMNS]
        pd.testing.assert_frame_equal(remote[columns], local[columns], check_exact=True)  # bit for bit, NaN where NaN
    assert set(remote["plant"]) == {"Vessel3DOF_cranger"}
    sent = json.loads((tmp_path / "remote-third" / "campaign.json").read_text())["cluster"]["fmus_sent"]
    assert {str(own / "Vessel3DOF_cranger.fmu"), str(own / "mapping.txt")} <= set(sent["files"])

    sent = json.loads((tmp_path / "remote" / "campaign.json").read_text())["cluster"]["fmus_sent"]
    assert sent["distinct_files"] == 5 and sent["not_stored"] == {} and sent["workers_at_start"] == 1
    assert sent["bytes_per_worker"] == sum((hidden / n).stat().st_size for n in FILES)
    for name in FILES:
        assert sent["files"][name] == {"sha256": hashlib.sha256((hidden / name).read_bytes()).hexdigest(),
                                       "name": Path(name).name}
    assert sent["files"]["bsiqv.fmu"]["sha256"] != sent["files"]["native/bsiqv.fmu"]["sha256"]
    local_cluster = json.loads((tmp_path / "local" / "campaign.json").read_text())["cluster"]
    assert local_cluster["local_cluster"] is True and "fmus_sent" not in local_cluster  # auto: LocalCluster keeps paths
    return (f"{sent['bytes_per_worker']} B in {sent['send_s']} s (read and hashed in {sent['read_and_hash_s']} s)")


def test_a_worker_that_joins_after_the_files_were_sent_gets_them(scheduler, tmp_path):
    import pandas as pd

    address, client, _, _ = scheduler
    assert not client.scheduler_info(n_workers=-1)["workers"]
    sweep = subprocess.Popen(_sweep_cmd("--scheduler", address, "--vary", "x0.psi=0,0.5", "--t-final", "2", "--out",
                                        str(tmp_path / "late")), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True, env=_env(), cwd=REPO, start_new_session=True)
    try:
        assert sweep.stderr is not None
        lines = []
        for line in sweep.stderr:  # the client says when the plugin is on the scheduler (with no worker yet)
            lines.append(line)
            if "sent 4 file(s) (FMUs" in line:
                assert "to 0 worker(s)" in line, line
                break
        else:
            raise AssertionError("".join(lines))
        with _worker(scheduler, tmp_path, "late"):
            _, err = sweep.communicate(timeout=120)
            assert sweep.returncode == 0, "".join(lines) + err
    finally:
        if sweep.poll() is None:
            _end(sweep)
    table = pd.read_parquet(tmp_path / "late" / "results.parquet")
    assert len(table) == 2 and (table["status"] == "ok").all(), table[["status", "error"]]


def test_a_worker_that_cannot_store_the_fmus_gives_rows_with_a_reason(scheduler, tmp_path):
    from orchestrator.campaign import Campaign, make_factor, run_campaign
    from orchestrator.model.scenario import Scenario

    address, _, _, _ = scheduler
    with _worker(scheduler, tmp_path, "full", scratch_size="256k"):  # smaller than any PythonFMU FMU
        camp = Campaign(base=Scenario(t_final=2.0), factors=[make_factor("x0.psi", [0.0, 0.5])])
        table = run_campaign(camp, tmp_path / "full", scheduler=address)
    assert len(table) == 2 and (table["status"] == "failed").all()
    assert (table["reason"] == "fmu-transfer").all(), table[["reason", "error"]]
    assert table["error"].str.contains("No space left on device").all(), table["error"].tolist()
    assert table["error"].str.contains("is not on this worker").all()
    stored = json.loads((tmp_path / "full" / "campaign.json").read_text())["cluster"]["fmus_sent"]["not_stored"]
    assert len(stored) == 1 and set(next(iter(stored.values()))) == {"cranger.fmu", "bsiqv.fmu", "reference.fmu",
                                                                     "disturbance.fmu"}


# ---- the parts, in this process (real files; the worker is only its local directory) --------------------------


def test_a_store_checks_the_hash_replaces_a_stale_copy_and_leaves_no_part_file(tmp_path):
    from orchestrator.campaign.shipping import TransferError, store

    data = b"the bytes of an FMU"
    sha = hashlib.sha256(data).hexdigest()
    with pytest.raises(TransferError, match="do not have the SHA-256"):
        store(tmp_path, sha, ["a.fmu"], data + b"!")
    (tmp_path / sha).mkdir(exist_ok=True)
    (tmp_path / sha / "a.fmu").write_bytes(b"a stale file of the same name")
    folder = store(tmp_path, sha, ["a.fmu", "b.fmu"], data)
    assert sorted(p.name for p in folder.iterdir()) == ["a.fmu", "b.fmu"]
    assert (folder / "a.fmu").read_bytes() == data and (folder / "b.fmu").read_bytes() == data
    with pytest.raises(TransferError, match="not a file name"):
        store(tmp_path, sha, ["../escape.fmu"], data)
    assert not (tmp_path / "escape.fmu").exists()


def test_the_plugin_stores_the_files_the_cases_run_on_them_and_teardown_removes_them(fmus, tmp_path):
    import types

    from orchestrator.campaign.cases import make_case
    from orchestrator.campaign.shipping import (
        CACHE_FOLDER,
        TRANSFER_FAILED,
        FmuShipment,
        collect,
        localise,
        run_shipped,
    )
    from orchestrator.model.scenario import Scenario

    vehicle = tmp_path / "client" / "my_vessel.json"
    vehicle.parent.mkdir()
    shutil.copy(REPO / "plant_fmu" / "data" / "cranger.json", vehicle)
    good = make_case(0, Scenario(t_final=1.0, vehicle=str(vehicle)), "fmu", {}, {})
    bad = make_case(1, Scenario(t_final=1.0, mapping=str(tmp_path / "client" / "gone.map")), "fmu", {}, {})
    shipment = collect([good, bad])
    assert set(shipment.where) == {"cranger.fmu", "bsiqv.fmu", "reference.fmu", "disturbance.fmu", str(vehicle),
                                   str(tmp_path / "client" / "gone.map")}
    assert shipment.where[str(tmp_path / "client" / "gone.map")][0] is None  # the client cannot read it: not sent
    worker = types.SimpleNamespace(local_directory=str(tmp_path / "worker"))
    plugin = FmuShipment(shipment.payload, "iqv-fmus-test")
    plugin.setup(worker)
    assert plugin.payload == {}  # the worker keeps the plugin, not the bytes
    here = localise(good, shipment.files_of([good]))
    for field in ("plant", "controller", "reference", "disturbance", "vehicle"):
        path = Path(here.scenario[field])
        assert path.parent.parent == tmp_path / "worker" / CACHE_FOLDER and path.is_file()
        assert hashlib.sha256(path.read_bytes()).hexdigest() == path.parent.name
    assert (here.key, here.label, here.factors) == (good.key, good.label, good.factors)

    def must_not_run(cases, out_root):
        raise AssertionError("a case without its files ran")

    row, = run_shipped(must_not_run, [bad], None, shipment.files_of([bad]))
    assert row["status"] == "failed" and row["reason"] == TRANSFER_FAILED and row["key"] == bad.key
    assert "the client could not send" in row["error"] and "gone.map" in row["error"]
    plugin.teardown(worker)
    assert list((tmp_path / "worker" / CACHE_FOLDER).iterdir()) == []
