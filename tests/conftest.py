"""Shared fixtures: the FMUs are built once per session (idempotent, in subprocesses)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# the test folders are grouped by subject (tests/fmu, tests/cosim, ...); all of them import helpers.py from here
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="session")
def fmus() -> Path:
    """The folder with all freshly built FMUs (``iqv-build``; a no-op when they are up to date)."""
    from orchestrator.build.targets import build_fmus, fmu_dir

    build_fmus()
    return fmu_dir()


@pytest.fixture(scope="module")
def client(fmus):
    """A real Dask LocalCluster of 2 worker processes (one thread each) and its client, per test module; a
    case whose worker dies is not re-run by the scheduler (the campaign engine retries it once itself)."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 0,  # as our own LocalCluster (CLUSTER_CONFIG)
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    c = Client(cluster, set_as_default=False)
    yield c
    c.close()
    cluster.close()
