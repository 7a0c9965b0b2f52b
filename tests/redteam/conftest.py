"""Fixtures of the red-team tests (issue 22): the hostile FMUs, built once per session."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="session")
def client(fmus):
    """One LocalCluster of 2 worker processes for every red-team module (tests/conftest.py's, per session)."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    c = Client(cluster, set_as_default=False)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="session")
def hostile_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("hostile_fmus")


@pytest.fixture(scope="session")
def hostile(hostile_dir, fmus) -> Path:
    """The hostile third-party Model Exchange vessel (redteam_assets/model_hostile_vessel.h)."""
    from redteam_fmus import hostile_vessel_fmu

    return hostile_vessel_fmu(hostile_dir)


@pytest.fixture(scope="session")
def hostile_cs(hostile_dir, fmus) -> Path:
    """The same vessel as a co-simulation FMU (the master steps it in its compiled loop)."""
    from redteam_fmus import hostile_vessel_fmu

    return hostile_vessel_fmu(hostile_dir, "CoSimulation")


@pytest.fixture(scope="session")
def raising_fmi3(hostile_dir) -> Path:
    """A third-party pythonfmu3 ME vessel whose derivative function raises (redteam_assets/raising_vessel3.py)."""
    dest = hostile_dir / "fmi3"
    fmu = dest / "RaisingVessel3.fmu"
    if not fmu.exists():
        dest.mkdir(exist_ok=True)
        res = subprocess.run([sys.executable, "-m", "pythonfmu3", "build", "-f", str(HERE / "redteam_assets" /
                              "raising_vessel3.py"), "-d", str(dest)], capture_output=True, text=True, cwd=dest)
        assert fmu.exists(), res.stdout + res.stderr
    return fmu
