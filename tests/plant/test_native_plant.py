"""The native plant FMUs ``fmus/<vehicle>_me.fmu``: FMI 2.0 Model Exchange + Co-Simulation in C, no Python.

Measured on this machine (gcc 12.2, FMPy 0.3.32's CVode), with the stated tolerances below:

* derivatives (fmi2GetDerivatives) vs ``VesselDynamics.derivatives`` at 300 random states and
  saturating inputs: max |diff| 1.8e-15 (abs, values up to ~1e2); vs the matrix form ``model.rhs``:
  1.9e-15 relative.  Stated: 1e-12 relative.
* Co-Simulation, 1600 steps with time-varying saturating inputs, vs the PythonFMU plant: max |diff|
  3.6e-15 m (x, y), 0 rad (psi), 1.1e-16 m/s.  Stated: 1e-12.
* Model Exchange under CVode (BDF, rtol 1e-10), 80 s, vs scipy ``solve_ivp`` (DOP853, rtol = atol
  = 1e-12) of ``model.rhs``: 1.1e-7 m, 2.1e-8 rad.  Stated: 1e-6 m / rad.  Without the four
  event indicators at the saturation kinks CVode stepped across them and was 2.3e-6 m off.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from helpers import REPO, assert_valid_with_units, crosscheck, probe, run_cli

from plant_fmu.vehicles import load_vehicle

H = 0.05
N = 1600
STATE0 = (0.7, 0.7, math.pi / 4, 0.3, -0.1, 0.05)


def md_root(path: Path) -> ElementTree.Element:
    with zipfile.ZipFile(path) as z:
        return ElementTree.fromstring(z.read("modelDescription.xml"))


# -- the FMU file ---------------------------------------------------------------------------------
@pytest.mark.parametrize("vehicle", ["cranger", "ropos_c2_sym"])
def test_native_plant_validates_and_has_the_pythonfmu_plants_interface(fmus, vehicle):
    native, python = fmus / f"{vehicle}_me.fmu", fmus / f"{vehicle}.fmu"
    root = assert_valid_with_units(native)
    assert root.get("fmiVersion") == "2.0" and root.get("numberOfEventIndicators") == "4"
    me, cs = root.find("ModelExchange"), root.find("CoSimulation")
    assert me is not None and cs is not None and me.get("modelIdentifier") == cs.get("modelIdentifier")
    with zipfile.ZipFile(native) as z:
        names = z.namelist()
    assert f"binaries/linux64/{cs.get('modelIdentifier')}.so" in names
    assert not [n for n in names if n.startswith("resources/")]          # nothing for a Python to import
    ident = root.find("VendorAnnotations/Tool[@name='iqv-cosim']/Identity").attrib
    assert ident["kind"] == "plant" and ident["name"] == vehicle and root.get("version").endswith(ident["build"])

    ours = {sv.get("name"): sv for sv in root.iter("ScalarVariable")}
    theirs = {sv.get("name"): sv for sv in md_root(python).iter("ScalarVariable")}
    assert set(theirs) <= set(ours)
    for name, sv in theirs.items():
        mine = ours[name]
        assert mine.get("causality") == sv.get("causality"), name
        assert mine.get("description").startswith(sv.get("description")), name
        t, m = next(iter(sv)), next(iter(mine))
        assert (m.tag, m.get("unit")) == (t.tag, t.get("unit")), name
        if sv.get("causality") in ("parameter", "input"):
            assert mine.get("variability") == sv.get("variability") and float(m.get("start")) == float(t.get("start"))
    p = load_vehicle(vehicle)
    for name, value in p.numeric().items():   # the data file's values (single source of truth)
        assert float(ours[name].find("Real").get("start")) == value, name
    # Model Exchange: six states with derivatives
    index = {sv.get("name"): i for i, sv in enumerate(root.iter("ScalarVariable"), start=1)}
    for s, unit in zip(("x", "y", "psi", "u", "v", "r"), ("m/s", "m/s", "rad/s", "m/s2", "m/s2", "rad/s2")):
        real = ours[f"der({s})"].find("Real")
        assert real.get("derivative") == str(index[s]) and real.get("unit") == unit
    from fmpy import read_model_description

    md = read_model_description(str(native))
    assert md.numberOfContinuousStates == 6
    assert [d.variable.name for d in md.derivatives] == ["der(x)", "der(y)", "der(psi)", "der(u)", "der(v)", "der(r)"]


def test_iqv_build_help_lists_the_native_targets_and_what_their_hosts_need():
    res = run_cli("-m", "orchestrator.cli", "build", "--help")
    assert res.returncode == 0
    for name in ("cranger_me.fmu", "ropos_c1_me.fmu", "ropos_c2_sym_me.fmu", "cranger.fmu"):
        assert name in res.stdout, name
    assert "Model Exchange + Co-Simulation" in res.stdout and "no Python at run time" in res.stdout


def test_native_build_is_idempotent_and_clean(tmp_path):
    from orchestrator.build.native import build_native_plant
    from orchestrator.build.targets import TARGETS, build_one, expected_version, fmu_version

    path, built, _ = build_one(TARGETS["ropos_c1_me"], tmp_path)
    assert built and fmu_version(path) == expected_version(TARGETS["ropos_c1_me"])
    mtime = path.stat().st_mtime_ns
    assert build_one(TARGETS["ropos_c1_me"], tmp_path)[1] is False and path.stat().st_mtime_ns == mtime
    assert build_native_plant("ropos_c1", tmp_path / "again").warnings == ""   # -Wall -Wextra: no warning


@pytest.mark.parametrize("env, words", [
    ({"PATH": "/nonexistent", "CC": ""}, "no C compiler found (looked for $CC, cc, gcc, clang on PATH)"),
    ({"CC": "/nonexistent/cc"}, "CC=/nonexistent/cc: no such compiler"),
])
def test_without_a_c_compiler_the_build_fails_with_one_line(tmp_path, env, words):
    full = dict(os.environ, PYTHONPATH=str(REPO), **env)
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "build", "cranger_me", "--dest", str(tmp_path)],
                         capture_output=True, text=True, env=full, cwd=REPO, timeout=120)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 1 and len(lines) == 1, res.stderr   # a build that cannot be done: 1 (every command)
    assert lines[0].startswith("iqv-build: error: ") and words in lines[0]
    # iqv-cosim asked for a native plant that must be built: the same single line, exit 1 (after the one warning
    # line of the PythonFMU FMUs it built first, without their loader shim: orchestrator/build/shim.py)
    full["IQV_FMU_DIR"] = str(tmp_path)
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "cosim", "--plant", "cranger_me.fmu", "--out",
                          str(tmp_path / "run")], capture_output=True, text=True, env=full, cwd=REPO, timeout=120)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 2 and lines[0].startswith("warning: ") and words in lines[0], res.stderr
    assert res.returncode == 1 and words in lines[1], res.stderr


# -- Model Exchange -------------------------------------------------------------------------------
@pytest.mark.parametrize("vehicle, s23", [("cranger", 1), ("ropos_c1", -1)])
def test_derivatives_equal_the_model_functions_at_random_states(fmus, vehicle, s23):
    res = probe("native_probe", "derivatives_at_random_states",
                {"fmu": str(fmus / f"{vehicle}_me.fmu"), "n": 300, "seed": 12, "s23": s23})
    fmu, scalar, matrix = (np.array(res[k]) for k in ("fmu", "scalar", "matrix"))
    scale = np.maximum(1.0, np.abs(matrix))
    assert (np.abs(fmu - scalar) / scale).max() < 1e-12
    assert (np.abs(fmu - matrix) / scale).max() < 1e-12
    out, ref = np.array(res["fmu_outputs"]), np.array(res["ref_outputs"])
    assert (np.abs(out - ref) / np.maximum(1.0, np.abs(ref))).max() < 1e-12   # sat(tau) now, zeta, K
    p = load_vehicle(vehicle)
    assert (np.abs(out[:, 0]) == p.tau_u_max).sum() > 50         # many points saturated ...
    assert (np.abs(out[:, 0]) < p.tau_u_max).sum() > 50          # ... and many not
    np.testing.assert_array_equal(res["der_variables"], res["last"])   # der(x) ... as variables too


def test_model_exchange_under_cvode_matches_solve_ivp_over_80_s(fmus):
    from scipy.integrate import solve_ivp

    sys.path.insert(0, str(REPO / "tests" / "probes"))
    from native_probe import me_inputs

    from plant_fmu.model import rhs, saturate

    res = probe("native_probe", "me_under_cvode",
                {"fmu": str(fmus / "cranger_me.fmu"), "t_final": 80.0, "rtol": 1e-10, "state0": list(STATE0)})
    p = load_vehicle("cranger")

    def f(t, s, s23=1):
        u = me_inputs(t)
        return rhs(t, s, p, (saturate(u[0], p.tau_u_max), 0.0, saturate(u[1], p.tau_r_max)), u[2:], s23)

    t = np.array(res["time"])
    ref = solve_ivp(f, (0.0, 80.0), STATE0, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t).y.T
    err = np.abs(np.array(res["states"]) - ref)
    assert err[:, :3].max() < 1e-6 and err[:, 3:].max() < 1e-6, err.max(axis=0)
    applied = np.array(res["applied"])
    assert (np.abs(applied[:, 0]) == p.tau_u_max).sum() > 100 and (np.abs(applied[:, 1]) == p.tau_r_max).sum() > 100
    assert len(res["events"]) >= 8                                      # the saturation kinks were located
    assert np.hypot(*np.diff(ref[:, :2], axis=0).T).sum() > 10.0 and np.ptp(ref[:, 2]) > 1.0   # moved, turned
    other = solve_ivp(f, (0.0, 80.0), STATE0, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t, args=(-1,)).y.T
    assert np.abs(other[:, :3] - ref[:, :3]).max() > 1e-3                # the check has teeth (s23 flipped)


# -- Co-Simulation --------------------------------------------------------------------------------
@pytest.mark.parametrize("vehicle, s23, n_sub, scale", [("cranger", 1, 10, 1.0), ("ropos_c2", -1, 4, 30.0)])
def test_cs_equals_the_pythonfmu_plant_step_by_step(fmus, vehicle, s23, n_sub, scale):
    sys.path.insert(0, str(REPO))
    from interop.crosscheck import prescribed_inputs

    inputs = prescribed_inputs(N, H, scale, scale)
    params = {**dict(zip(("x0", "y0", "psi0", "u0", "v0", "r0"), STATE0)), "s23": s23, "n_substeps": n_sub}
    outs = ["x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied", "zeta1", "zeta2", "zeta3",
            "delta_zeta1", "delta_zeta2", "K", "K1", "K2", "K3"]
    runs = {k: np.array(probe("native_probe", "cs_run", {"fmu": str(fmus / f"{vehicle}{k}.fmu"), "inputs": inputs,
                                                         "params": params, "outputs": outs}))
            for k in ("", "_me")}
    python, native = runs[""], runs["_me"]
    assert python.shape == native.shape == (N + 1, len(outs))
    d = np.abs(python - native) / np.maximum(1.0, np.abs(python))
    assert d.max() < 1e-12, dict(zip(outs, d.max(axis=0)))
    p = load_vehicle(vehicle)
    assert (python[:, 6] == p.tau_u_max).sum() > 50 and python[0, 6] == native[0, 6] == 0.0


def test_closed_loop_on_the_native_cs_plant_equals_the_pythonfmu_plant(fmus, tmp_path):
    from helpers import read_csv

    outs = {}
    for label, plant in (("native", "cranger_me.fmu"), ("python", "cranger.fmu")):
        res = run_cli("-m", "orchestrator.cli", "cosim", "--plant", plant, "--out", str(tmp_path / label), "--no-plots",
                      "-q")
        assert res.returncode == 0, res.stderr
        outs[label] = read_csv(tmp_path / label / "timeseries.csv")
    a, b = outs["native"], outs["python"]
    assert a.keys() == b.keys()
    for col in a:
        assert np.abs(a[col] - b[col]).max() <= 1e-9 * max(1.0, np.abs(b[col]).max()), col


def test_fmu_state_round_trip_corrupt_state_and_reset(fmus):
    res = probe("native_probe", "state_round_trip", {"fmu": str(fmus / "cranger_me.fmu")})
    assert res["first"] == res["second"]                   # restored from the serialized bytes: bit-identical
    assert res["first"] != res["initial"]
    assert res["after_reset"] == res["initial"]
    assert "fmi2DeSerializeFMUstate" in res["corrupt"] and "not a serialized state of this FMU" in res["corrupt"]


@pytest.mark.parametrize("params, after_init, inputs, where, words", [
    ({"m33": 0.01}, None, [], "initialise", ["M is not positive definite", "m33=0.01"]),
    ({"m11": -5.0}, None, [], "initialise", ["m11 = -5 must be > 0"]),
    ({"X_uu": -90.0}, None, [], "initialise", ["drag coefficient X_uu = -90 must be >= 0"]),
    ({"n_substeps": 0}, None, [], "initialise", ["parameter n_substeps = 0 must be >= 1"]),
    ({"s23": 2}, None, [], "initialise", ["parameter s23 = 2 must be +1 or -1"]),
    ({"tau_r_max": 0.0}, None, [], "initialise", ["thrust limit tau_r_max = 0 must be > 0"]),
    ({"x0": float("inf")}, None, [], "initialise", ["parameter x0 = inf is not finite"]),
    ({}, {"m33": 30.0}, [], "set after initialisation", ["m33 is a fixed parameter"]),
    ({}, None, [[0.0] * 6, [float("nan"), 0, 0, 0, 0, 0]], "step 1", ["input tau_u = nan is not finite"]),
    ({"tau_u_max": 1e308}, None, [[0.0] * 6, [1e308, 0, 0, 0, 0, 0]], "step 1",
     ["state u became", "plant blew up; last finite state kept"]),
])
def test_bad_values_give_an_error_status_naming_the_variable(fmus, params, after_init, inputs, where, words):
    res = crosscheck("bad", fmu=str(fmus / "cranger_me.fmu"), params=params, inputs=inputs, after_init=after_init)
    assert res["where"] == where, res
    assert " returned error" in res["message"], res["message"]
    for w in words:
        assert w in res["message"], (w, res["message"])
    assert res["fatal"] is False and [s for s, _ in res["log"] if s >= 3] == [3]


# -- hosts without Python -------------------------------------------------------------------------
def test_the_c_host_runs_the_native_plant_without_libpython(fmus, tmp_path):
    sys.path.insert(0, str(REPO))
    from interop.chost import run as chost

    fmu = fmus / "cranger_me.fmu"
    res = chost.run_fmu(fmu, 400, H, inputs={"tau_u": 90.0, "tau_r": 3.0, "f_u": 15.0},
                        build_dir=tmp_path, preload_python=False)
    assert "LD_PRELOAD" not in res["env"] and "PYTHONPATH" not in res["env"]
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp_path / "unzipped")
    lib = next((tmp_path / "unzipped" / "binaries" / "linux64").glob("*.so"))
    if shutil.which("nm"):                                            # binutils
        nm = subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True, text=True)
        assert nm.returncode == 0 and "Py" not in nm.stdout and "cos" in nm.stdout   # libm, not libpython
    row = [90.0, 0.0, 3.0, 15.0, 0.0, 0.0]
    fmpy_rows = np.array(crosscheck("run", fmu=str(fmu), inputs=[row] * 400)["rows"])[:, :6]
    np.testing.assert_array_equal(np.array(res["rows"]), fmpy_rows)


def test_libcosim_runs_the_native_plant_like_fmpy(fmus):
    import importlib.util

    if importlib.util.find_spec("libcosimpy") is None:
        pytest.skip("libcosimpy (OSP's libcosim) is not installed")
    fmu, names = str(fmus / "cranger_me.fmu"), ["x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied"]
    cosim = crosscheck("libcosim", fmu=fmu, n_steps=400, inputs={"tau_u": 90.0, "tau_r": 3.0, "f_u": 15.0},
                       outputs=names)
    assert cosim["ok"]
    fmpy_rows = crosscheck("run", fmu=fmu, inputs=[[90.0, 0.0, 3.0, 15.0, 0.0, 0.0]] * 400)["rows"]
    # libcosim's step is 50,000,000 ns, converted back to seconds: last-bit differences (measured 7e-15)
    np.testing.assert_allclose(cosim["final"], fmpy_rows[-1], rtol=1e-13, atol=1e-13)
