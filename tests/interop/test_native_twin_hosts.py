"""The native twins (fmus/native/) in third-party hosts and in C hosts of our own, with no Python in the host.

* a C host that behaves like the common importers (interop/chost/chost.c with --dlclose: load, instantiate,
  step, free, dlclose, exit): every twin, exit status 0, its outputs our master's bit for bit;
* the paper loop of twins in a closed-loop C host (interop/chost/cloop.c, the master's Gauss-Seidel scheme,
  free and dlclose): every recorded column our master's, bit for bit;
* FMPy's command line (``fmpy simulate``): exit status 0, nothing left in its TMPDIR, the results of FMPy on
  the PythonFMU FMUs, bit for bit;
* libcosim (OSP file) and ecos (SSD file; ecospy and the ``ecos`` program, which has no Python in it): the
  loop of twins against our Jacobi master at the tolerances their time keeping allows (tests/interop/test_ecos.py).
"""

from __future__ import annotations

import ctypes.util
import importlib.util
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from helpers import REPO, probe

sys.path.insert(0, str(REPO))

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the C hosts are compiled with gcc")

TWINS = ("bsiqv", "gismc", "adsmc", "reference", "disturbance", "cranger", "cranger_sym", "ropos_c1", "ropos_c1_sym",
         "ropos_c2", "ropos_c2_sym")
#: constant inputs of each kind of twin (the sources have none)
INPUTS = {"controller": {"x": 0.4, "y": 0.9, "psi": 0.3, "u": 0.2, "v": -0.05, "r": 0.02, "x_d": 1.0, "y_d": 1.1,
                         "xd_dot": 0.1, "yd_dot": 0.12, "xd_ddot": 0.0, "yd_ddot": 0.001},
          "plant": {"tau_u": 60.0, "tau_r": 4.0, "f_u": 5.0, "f_v": -3.0, "f_r": 1.0}}
OUTPUTS = {"controller": ["tau_u", "tau_r", "x_e", "y_e", "S1", "S2"], "plant": ["x", "y", "psi", "u", "v", "r", "K"],
           "reference": ["x_d", "y_d", "xd_dot", "yd_dot"], "disturbance": ["f_u", "f_v", "f_r"]}


def _kind(name: str) -> str:
    return {"bsiqv": "controller", "gismc": "controller", "adsmc": "controller", "reference": "reference",
            "disturbance": "disturbance"}.get(name, "plant")


def test_every_twin_runs_in_a_c_host_that_frees_and_dlcloses_like_our_master(fmus):
    from interop.chost.run import run_fmu

    native = fmus / "native"
    runs = [{"fmu": str(native / f"{n}.fmu"), "steps": 400, "h": 0.05, "inputs": INPUTS.get(_kind(n), {}),
             "outputs": OUTPUTS[_kind(n)]} for n in TWINS]
    master = probe("twin_hosts_probe", "master_single", {"runs": runs})
    for name, r, want in zip(TWINS, runs, master):
        got = run_fmu(r["fmu"], steps=400, inputs=r["inputs"], outputs=r["outputs"], dlclose=True)  # raises unless rc 0
        assert got["env"] == {}, got["env"]                    # no libpython preloaded, no PYTHONPATH
        rows = np.array(got["rows"])
        for j, out in enumerate(r["outputs"]):
            assert np.array_equal(rows[:, j], np.array(want[out])), (name, out)
        assert np.isfinite(rows).all() and np.ptp(rows, axis=0).max() > 0, name    # it did something


@pytest.mark.parametrize("case", [("cranger", "bsiqv", "linear"), ("ropos_c1", "gismc", "complex")])
def test_the_paper_loop_of_twins_in_a_closed_loop_c_host_is_our_masters_bit_for_bit(fmus, case):
    from interop.chost.cloop import run_loop
    from orchestrator.cosim.native import native_scenario
    from orchestrator.model.scenario import Scenario

    loop = run_loop(native_scenario(Scenario(plant=f"{case[0]}.fmu", controller=f"{case[1]}.fmu",
                                             trajectory=case[2])))
    assert loop.returncode == 0 and "error" not in loop.stderr.lower(), loop.stderr
    master = probe("twin_hosts_probe", "master_loop", {"plant": f"{case[0]}.fmu", "controller": f"{case[1]}.fmu",
                                                         "trajectory": case[2]})
    assert all("/fmus/native/" in p for p in master["paths"].values())
    values = np.array(master["values"])
    assert sorted(loop.columns) == sorted(master["columns"]) and loop.rows.shape == values.shape
    for j, col in enumerate(loop.columns):
        assert np.array_equal(loop.rows[:, j], values[:, master["columns"].index(col)]), col


@pytest.mark.parametrize("name, start", [("bsiqv", {"x": 0.4, "y_d": 1.2, "xd_dot": 0.1}),
                                         ("cranger", {"tau_u": 60.0, "tau_r": 4.0}),
                                         ("reference", {"trajectory": 1}), ("disturbance", {"scale": 0.5})])
def test_fmpy_simulate_runs_the_twin_with_exit_status_0_like_fmpy_on_the_pythonfmu_fmu(fmus, tmp_path, name, start):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out.csv"
    args = [a for k, v in start.items() for a in (k, repr(v))]
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    res = subprocess.run([str(REPO / ".venv" / "bin" / "fmpy") if (REPO / ".venv" / "bin" / "fmpy").is_file()
                          else "fmpy", "simulate", str(fmus / "native" / f"{name}.fmu"), "--output-file", str(out),
                          "--start-values", *args], capture_output=True, text=True, env={**env, "TMPDIR": str(tmp)},
                         timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert list(tmp.iterdir()) == []                          # nothing left behind (its extraction is removed)
    header, *lines = out.read_text().splitlines()
    columns = [c.strip('"') for c in header.split(",")]
    got = np.array([[float(x) for x in ln.split(",")] for ln in lines])
    want = probe("twin_hosts_probe", "fmpy_simulate", {"fmu": str(fmus / f"{name}.fmu"), "start_values": start})
    assert set(want) == set(columns)
    for j, col in enumerate(columns):
        assert np.array_equal(got[:, j], np.array(want[col], dtype=float)), col
    assert len(got) > 500                                     # the default experiment, 80 s


@pytest.mark.skipif(importlib.util.find_spec("libcosimpy") is None or importlib.util.find_spec("ecospy") is None
                    or ctypes.util.find_library("tbb") is None, reason="libcosimpy and ecospy (with libtbb12)")
def test_libcosim_and_ecos_run_the_loop_of_twins_like_our_jacobi_master(fmus, tmp_path):
    from orchestrator.systems.ecos import run_ecos_cli

    t_final = 80.0
    res = probe("twin_hosts_probe", "systems", {"folder": str(tmp_path), "t_final": t_final})
    assert all("/fmus/native/" in p for p in res["components"].values())
    for host in ("libcosim", "ecospy"):   # both keep their own time (ns ticks, a sum): 1e-9 of each column's scale
        for col, diff in res[host].items():
            assert diff <= 1e-9 * max(1.0, res["scale"][col]), (host, col, diff)
    work = tmp_path / "ecos"
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    cli = run_ecos_cli(res["ssd"], t_final, 0.05, work, env={**env, "TMPDIR": str(tmp_path)})   # raises unless rc 0
    assert len(cli["time"]) == 1601 and math.isclose(cli["time"][-1], t_final)
    for col, want in res["master"].items():   # the ecos program writes 7 significant digits
        want = np.array(want)
        np.testing.assert_allclose(cli[col], want, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(want).max()), err_msg=col)
