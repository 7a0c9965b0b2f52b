"""Interoperability: a native C vessel FMU, cross-checked against our model, and our PythonFMU plant in a C host.

Everything is built for real with gcc (``interop/native_vessel/build.py``,
``interop/chost/run.py``); FMUs are loaded through FMPy only in subprocesses
(``python -m interop.crosscheck``) or in the C host, never in the pytest process.

Measured agreement (this machine, gcc 12.2, glibc libm, 1600 steps of 0.05 s,
time-varying input with both thrust limits hit): native C FMU vs
``plant_fmu.model.VesselDynamics`` max |diff| = 2.0e-14 m (x, y), 3.6e-15 rad
(psi), 2.2e-16 m/s / rad/s (u, v, r), 0 for the saturated forces; ROPOS C2 with
s23 = -1 and 4 substeps: 1.5e-14 m.  The tolerances below (1e-10 m and rad,
1e-11 m/s and rad/s) leave a margin of ~5000x and are still far below what a
modelling difference produces (flipping s23 alone moves the C-Ranger heading by
~1e-2 rad).  Our PythonFMU plant equals the model functions exactly (same code).
"""

from __future__ import annotations

import importlib.util
import json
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

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:  # the interop package is not installed; it lives in the source tree
    sys.path.insert(0, str(REPO))

from interop import crosscheck  # noqa: E402
from interop.chost import run as chost  # noqa: E402
from interop.native_vessel import build as native  # noqa: E402
from plant_fmu.vehicles import load_vehicle  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="gcc is not installed: the native FMU and the C host are compiled with gcc")

H = 0.05
N = 1600  # 80 s
STATE0 = (0.7, 0.7, math.pi / 4, 0.3, -0.1, 0.05)  # [m, m, rad, m/s, m/s, rad/s]
#: measured max |diff| ~2e-14 m, ~4e-15 rad, ~2e-16 m/s (see the module docstring)
TOL_POSITION = 1e-10   # x, y [m] and psi [rad]
TOL_VELOCITY = 1e-11   # u, v [m/s] and r [rad/s]
CHOST_INPUTS = {"tau_u": 90.0, "tau_r": 3.0, "f_u": 15.0}


def in_subprocess(task: str, timeout: float = 120, **kwargs) -> dict:
    """Run ``interop.crosscheck.<task>(**kwargs)`` in a fresh interpreter; return its JSON result."""
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, "-m", "interop.crosscheck"], input=json.dumps({"task": task, **kwargs}),
                         capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)
    for line in res.stdout.splitlines():
        if line.startswith("@@RESULT@@"):
            assert res.returncode == 0, f"crosscheck exited {res.returncode}:\n{res.stderr[-3000:]}"
            return json.loads(line[len("@@RESULT@@"):])
    raise AssertionError(f"crosscheck {task} gave no result (rc {res.returncode}):\n{res.stdout[-2000:]}\n"
                         f"{res.stderr[-3000:]}")


@pytest.fixture(scope="module")
def native_fmus(tmp_path_factory) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("native")
    return {v: native.build_native_fmu(v, dest) for v in ("cranger", "ropos_c2")}


@pytest.fixture(scope="module")
def plant_fmu(tmp_path_factory) -> Path:
    """Our PythonFMU plant, built from this tree into a private folder (as ``iqv-build`` builds fmus/cranger.fmu),
    so that a concurrent rebuild of fmus/ cannot swap the file under the test."""
    from orchestrator.build.targets import TARGETS, build_one

    path, _, _ = build_one(TARGETS["cranger"], tmp_path_factory.mktemp("plant"), force=True)
    return path


def assert_trajectories_agree(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape == (N + 1, 8)
    d = np.abs(a - b)
    assert d[:, :3].max() < TOL_POSITION, d[:, :3].max(axis=0)
    assert d[:, 3:6].max() < TOL_VELOCITY, d[:, 3:6].max(axis=0)
    np.testing.assert_array_equal(a[:, 6:], b[:, 6:])  # saturated forces: the same clip of the same numbers


# -- the native FMU ------------------------------------------------------------------------------
def test_native_fmu_builds_and_fmpy_validate_finds_no_problem(native_fmus):
    from fmpy.validation import validate_fmu

    for vehicle, path in native_fmus.items():
        assert validate_fmu(str(path)) == [], vehicle
        with zipfile.ZipFile(path) as z:
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
            ident = root.find("CoSimulation").get("modelIdentifier")
            assert f"binaries/linux64/{ident}.so" in z.namelist()
        assert root.get("fmiVersion") == "2.0" and root.find("ModelExchange") is None
        assert root.find("DefaultExperiment").attrib == {"startTime": "0.0", "stopTime": "80.0", "stepSize": "0.05"}
        deg = root.find("UnitDefinitions/Unit[@name='deg']/BaseUnit")
        assert deg.get("rad") == "1" and float(deg.get("factor")) == math.pi / 180
        svs = {sv.get("name"): sv for sv in root.iter("ScalarVariable")}
        assert all(sv.get("description") for sv in svs.values())
        assert svs["position[3]"].find("Real").get("unit") == "deg"
        assert svs["velocity[3]"].find("Real").get("unit") == "deg/s"
        assert {f"{n}[{i}]" for n in ("force", "disturbance") for i in (1, 2, 3)} <= {
            n for n, sv in svs.items() if sv.get("causality") == "input"}
        assert svs["n_substeps"].find("Integer").get("start") == "10"
        # parameter start values are those of the vehicle data file (single source of truth)
        p = load_vehicle(vehicle)
        for name, value in p.numeric().items():
            assert float(svs[name].find("Real").get("start")) == value, name
        assert float(svs["initialPosition[3]"].find("Real").get("start")) == 45.0


@pytest.mark.parametrize("vehicle, s23, n_sub, scale", [("cranger", 1, 10, (1.0, 1.0)),
                                                         ("ropos_c2", -1, 4, (12.0, 42.0))])
def test_native_fmu_matches_our_model_functions_over_80_s(native_fmus, vehicle, s23, n_sub, scale):
    inputs = crosscheck.prescribed_inputs(N, H, *scale)
    res = in_subprocess("run", fmu=str(native_fmus[vehicle]), inputs=inputs,
                        params=crosscheck.native_parameters(STATE0, s23=s23, n_substeps=n_sub))
    fmu = np.array(res["rows"])
    ref = np.array(crosscheck.model_trajectory(vehicle, inputs, STATE0, H, n_sub, s23))
    assert_trajectories_agree(fmu, ref)
    p = load_vehicle(vehicle)
    assert (ref[:, 6] == p.tau_u_max).sum() > 50 and (np.abs(ref[:, 7]) == p.tau_r_max).sum() > 10  # limits hit
    assert np.hypot(*np.diff(ref[:, :2], axis=0).T).sum() > 5.0 and np.ptp(ref[:, 2]) > 1.0  # moved and turned
    # the check has teeth: a model with the other c23 sign is far outside the tolerance
    other = np.array(crosscheck.model_trajectory(vehicle, inputs, STATE0, H, n_sub, -s23))
    assert np.abs(fmu[:, 2] - other[:, 2]).max() > 1e3 * TOL_POSITION
    # force[2] (sway thrust) is ignored, with one warning
    warnings = [m for s, m in res["log"] if s == 1]
    assert len(warnings) == 1 and "force[2]" in warnings[0] and "ignored" in warnings[0]
    # degrees at the interface
    np.testing.assert_allclose(np.array(res["raw"])[:, 2], np.degrees(fmu[:, 2]), rtol=1e-15, atol=0)


def test_our_pythonfmu_plant_matches_the_model_functions_and_the_native_fmu(native_fmus, plant_fmu):
    inputs = crosscheck.prescribed_inputs(N, H)
    plant = np.array(in_subprocess("run", fmu=str(plant_fmu), inputs=inputs,
                                   params=crosscheck.plant_parameters(STATE0))["rows"])
    ref = np.array(crosscheck.model_trajectory("cranger", inputs, STATE0, H))
    np.testing.assert_allclose(plant, ref, rtol=0, atol=1e-12)  # same code: measured 0.0
    nat = np.array(in_subprocess("run", fmu=str(native_fmus["cranger"]), inputs=inputs,
                                 params=crosscheck.native_parameters(STATE0))["rows"])
    assert_trajectories_agree(plant, nat)


@pytest.mark.parametrize("params, after_init, inputs, where, words", [
    ({"m33": 0.01}, None, [], "initialise", ["M is not positive definite", "m33 = 0.01", "m13", "m23"]),
    ({"m11": -5.0}, None, [], "initialise", ["not positive definite", "parameter m11 = -5"]),
    ({"X_uu": -90.0}, None, [], "initialise", ["parameter X_uu = -90 must be >= 0"]),
    ({"n_substeps": 0}, None, [], "initialise", ["parameter n_substeps = 0 must be >= 1"]),
    ({"s23": 2}, None, [], "initialise", ["parameter s23 = 2 must be +1 or -1"]),
    ({"tau_r_max": 0.0}, None, [], "initialise", ["parameter tau_r_max = 0 must be > 0"]),
    ({}, {"m33": 30.0}, [], "set after initialisation", ["m33 is a fixed parameter"]),
    ({}, None, [[0.0] * 6, [float("nan"), 0, 0, 0, 0, 0]], "step 1", ["input force[1] = nan is not finite"]),
    ({"tau_u_max": 1e308}, None, [[0.0] * 6, [1e308, 0, 0, 0, 0, 0]], "step 1",
     ["state velocity[1] (surge) became", "last finite state is kept"]),
])
def test_native_fmu_bad_values_give_error_status_naming_the_variable(native_fmus, params, after_init, inputs,
                                                                    where, words):
    res = in_subprocess("bad", fmu=str(native_fmus["cranger"]), params=params, inputs=inputs, after_init=after_init)
    assert res["where"] == where, res
    assert " returned error" in res["message"], res["message"]   # fmi2Error, not fatal, not discard
    for w in words:
        assert w in res["message"], (w, res["message"])
    assert res["fatal"] is False
    assert [s for s, _ in res["log"] if s >= 3] == [3]            # exactly one error logged, via the callback


def test_native_fmu_without_bad_values_runs_clean(native_fmus):
    res = in_subprocess("bad", fmu=str(native_fmus["cranger"]), params={"m33": 30.0, "s23": -1},
                        inputs=[[100.0, 0, 5, 0, 0, 0]] * 20)
    assert res["where"] is None and res["message"] == "" and not [s for s, _ in res["log"] if s >= 1]


def test_native_fmu_runs_under_libcosim_like_under_fmpy(native_fmus):
    if importlib.util.find_spec("libcosimpy") is None:
        pytest.skip("libcosimpy (OSP's libcosim) is not installed")
    fmu = str(native_fmus["cranger"])
    cosim = in_subprocess("libcosim", fmu=fmu, n_steps=400,
                          inputs={"force[1]": 90.0, "force[3]": 3.0, "disturbance[1]": 15.0})
    assert cosim["ok"]
    fmpy_raw = in_subprocess("run", fmu=fmu, inputs=[[90.0, 0, 3.0, 15.0, 0, 0]] * 400)["raw"]
    np.testing.assert_allclose(cosim["final"], fmpy_raw[-1], rtol=1e-13, atol=1e-13)


# -- the C host ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def host_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("chost")
    chost.build_host(d)
    return d


def test_c_host_runs_our_pythonfmu_plant_with_the_same_outputs_as_fmpy(plant_fmu, host_dir):
    res = chost.run_fmu(plant_fmu, N, H, inputs=CHOST_INPUTS, build_dir=host_dir)
    c_rows = np.array(res["rows"])
    assert res["steps"] == list(range(N + 1)) and c_rows.shape == (N + 1, 6)
    assert res["env"] == {}   # no LD_PRELOAD, no PYTHONPATH: the FMU's loader shim finds its Python
    row = [CHOST_INPUTS.get(n, 0.0) for n in crosscheck.COMMON_INPUTS]
    fmpy_rows = np.array(in_subprocess("run", fmu=str(plant_fmu), inputs=[row] * N)["rows"])[:, :6]
    assert np.abs(c_rows - fmpy_rows).max() <= 1e-12   # measured: bit-identical
    assert c_rows[-1, 0] > 30.0 and abs(c_rows[-1, 3] - c_rows[-2, 3]) < 1e-9  # ran to a steady surge speed
    print(f"C host: {res['us_per_step']:.1f} us/step (PythonFMU plant)")


def test_c_host_also_runs_the_native_fmu_like_fmpy(native_fmus, host_dir):
    fmu = native_fmus["cranger"]
    names = ["position[1]", "position[2]", "position[3]", "velocity[1]", "velocity[2]", "velocity[3]"]
    res = chost.run_fmu(fmu, 400, H, inputs={"force[1]": 90.0, "force[3]": 3.0, "disturbance[1]": 15.0},
                        outputs=names, build_dir=host_dir)
    fmpy_raw = np.array(in_subprocess("run", fmu=str(fmu), inputs=[[90.0, 0, 3.0, 15.0, 0, 0]] * 400)["raw"])
    np.testing.assert_array_equal(np.array(res["rows"]), fmpy_raw[:, :6])


def test_c_host_without_preloaded_libpython_cannot_load_pythonfmus_own_binary(plant_fmu, host_dir, tmp_path):
    # PythonFMU's binary as PythonFMU builds it (what our FMUs carried before the loader shim, and still carry
    # when built without a C compiler): every Py_* symbol undefined.  Ours loads in the same host as it is.
    from interop.hosts.exits import without_shim

    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    for fmu, rc in ((without_shim(plant_fmu, tmp_path / "pythonfmu.fmu"), 3), (plant_fmu, 0)):
        d = tmp_path / fmu.stem
        with zipfile.ZipFile(fmu) as z:
            z.extractall(d)
        root = ElementTree.parse(d / "modelDescription.xml").getroot()
        lib = d / "binaries" / "linux64" / (root.find("CoSimulation").get("modelIdentifier") + ".so")
        res = subprocess.run([str(host_dir / "chost"), str(lib), root.get("guid"), (d / "resources").as_uri(),
                              "1", "0.05", "-o", "0"], capture_output=True, text=True, env=env, timeout=60)
        assert res.returncode == rc, res.stderr
        if rc:
            assert "undefined symbol: _Py" in res.stderr and "needs libpython preloaded" in res.stderr


def test_missing_libpython_is_explained(monkeypatch):
    real = chost.sysconfig.get_config_var
    fake = {"LIBDIR": "/nonexistent/lib", "LIBPL": None, "MULTIARCH": None, "Py_ENABLE_SHARED": 0,
            "INSTSONAME": "libpython3.11.a", "LDLIBRARY": "libpython3.11.a"}
    monkeypatch.setattr(chost.sysconfig, "get_config_var", lambda n: fake[n] if n in fake else real(n))
    monkeypatch.setattr(chost.sys, "base_prefix", "/nonexistent")
    monkeypatch.delenv("IQV_LIBPYTHON", raising=False)
    with pytest.raises(chost.HostError) as exc:
        chost.find_libpython()
    msg = str(exc.value)
    assert "cannot find the shared libpython" in msg and "--enable-shared" in msg and "IQV_LIBPYTHON" in msg
