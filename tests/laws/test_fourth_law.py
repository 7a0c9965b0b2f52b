"""Adding a law needs one module and its gains, nothing else: proved end to end on a copy of the packages.

A trivial law (constant surge force, no yaw moment, one state: the elapsed time) is written into a
copy of plant_fmu, controller_fmu and orchestrator in a temporary folder, with its gain presets in
the copy's gains.json.  In that copy, in subprocesses, ``iqv-build`` builds its FMU and ``iqv-cosim``
runs it in the closed loop with the paper's plant, reference and disturbance FMUs; the result is held
to the closed-form surge response of the vehicle, and to the in-process twin running the same law.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO
from scipy.integrate import quad
from test_law_contract import check_behaviour, check_declarations

from plant_fmu.vehicles import load_vehicle

LAW_SOURCE = '''"""Constant thrust: a fixed surge force, no yaw moment (tests/laws/test_fourth_law.py)."""

from __future__ import annotations

from .contract import LawBase, LawStep


class Law(LawBase):
    """tau_u = T (saturated to the nominal limit), tau_r = 0; the state counts the elapsed time."""

    TITLE = "Constant thrust"
    GAINS = ("T",)
    GAIN_UNITS = {"T": "N"}
    GAIN_DOC = {"T": "surge force commanded at every step"}
    STATES = ("elapsed",)
    MONITORS = ("elapsed",)
    MONITOR_UNITS = {"elapsed": "s"}
    MONITOR_DOC = {"elapsed": "time since the start: the law's one state at t_k"}

    def step(self, meas, ref, state, h):
        (elapsed,) = state
        limit = float(self.nominal.tau_u_max)
        tau_u = min(max(self.gains["T"], -limit), limit)
        return LawStep(tau_u, 0.0, self.State(elapsed + h), self.Monitors(elapsed))
'''
#: the law's gains; on C-Ranger's complex path the run must use 25 N (the FMU's start value is the linear 40 N)
PRESETS = {"cranger/linear": {"T": 40.0}, "cranger/complex": {"T": 25.0}}
#: plant parameters set to zero so that the surge motion decouples (v = r = 0 for ever): no m13 (M^-1
#: couples nothing into surge) and no yaw moment from surge drag (N_u, N_uu)
DECOUPLE = {"m13": 0.0, "N_u": 0.0, "N_uu": 0.0}


def surge_speed(t, p, T):
    """u(t) of m11 u_dot = T - X_u u - X_uu u |u|, u(0) = 0 (a Riccati equation, solved in closed form)."""
    a, b, m = p.X_u, p.X_uu, p.m11
    root = math.sqrt(a * a + 4.0 * b * T)
    u1, u2 = (-a + root) / (2.0 * b), (-a - root) / (2.0 * b)       # the steady speed and the other root
    e = np.exp(-b * (u1 - u2) / m * np.asarray(t))
    return u1 * (1.0 - e) / (1.0 - (u1 / u2) * e)


@pytest.fixture(scope="module")
def copy_with_a_fourth_law(tmp_path_factory):
    root = tmp_path_factory.mktemp("fourth_law") / "repo"
    root.mkdir()
    for pkg in ("plant_fmu", "controller_fmu", "orchestrator"):
        shutil.copytree(REPO / pkg, root / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copy(REPO / "pyproject.toml", root / "pyproject.toml")
    # the one module ...
    (root / "controller_fmu" / "constant_thrust.py").write_text(LAW_SOURCE)
    # ... and its gains in the data file
    gains_file = root / "controller_fmu" / "data" / "gains.json"
    data = json.loads(gains_file.read_text())
    data["laws"]["constant_thrust"] = PRESETS
    gains_file.write_text(json.dumps(data, indent=1))
    return root


def run_in(root: Path, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(root), MPLBACKEND="Agg", IQV_FMU_DIR=str(root / "fmus"))
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=root)


def test_the_law_module_alone_satisfies_the_contract(copy_with_a_fourth_law):
    spec = importlib.util.spec_from_file_location("controller_fmu.constant_thrust",
                                                  copy_with_a_fourth_law / "controller_fmu" / "constant_thrust.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    check_declarations(module.Law)
    check_behaviour(module.Law(load_vehicle("cranger"), PRESETS["cranger/linear"]))


def test_a_fourth_law_builds_and_runs_in_the_closed_loop_from_its_module_and_gains_alone(copy_with_a_fourth_law):
    root = copy_with_a_fourth_law
    # the copy, not the installed packages, is what runs
    where = run_in(root, "-c", "import controller_fmu.laws as m; print(m.__file__, m.law_names())")
    assert where.stdout.startswith(str(root)) and "constant_thrust" in where.stdout, where.stderr
    built = run_in(root, "-m", "orchestrator.cli", "build", "constant_thrust")
    assert built.returncode == 0, built.stderr
    assert (root / "fmus" / "constant_thrust.fmu").is_file()
    out = root / "run"
    sets = [a for k, v in DECOUPLE.items() for a in ("--set", f"plant.{k}={v}")]
    res = run_in(root, "-m", "orchestrator.cli", "cosim", "--plant", "cranger.fmu",
                 "--controller", "constant_thrust.fmu",
                 "--trajectory", "complex", "--no-disturbance", "--t-final", "60", *sets, "--out", str(out),
                 "--no-plots", "-q")
    assert res.returncode == 0, res.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["derived"]["gain_preset"] == "constant_thrust / cranger / complex"
    with open(out / "timeseries.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    d = {name: np.array([float(r[i]) for r in rows[1:]]) for i, name in enumerate(rows[0])}
    t = d["time"]
    assert len(t) == 1201 and t[-1] == pytest.approx(60.0)

    # the law: T of the complex preset at every step, no yaw moment, its state counted the steps
    T = PRESETS["cranger/complex"]["T"]
    assert np.all(d["controller.tau_u"] == T) and np.all(d["controller.tau_r"] == 0.0)
    np.testing.assert_allclose(d["controller.elapsed"][:-1], t[:-1], rtol=0, atol=1e-9)
    # the plant, decoupled: pure surge along the initial heading, u(t) in closed form (RK4 error ~1e-10)
    p = load_vehicle("cranger").replace(**DECOUPLE)
    assert np.abs(d["plant.v"]).max() == 0.0 and np.abs(d["plant.r"]).max() == 0.0
    assert np.all(d["plant.psi"] == d["plant.psi"][0])
    np.testing.assert_allclose(d["plant.u"], surge_speed(t, p, T), rtol=0, atol=1e-8)
    assert d["plant.u"][-1] == pytest.approx(surge_speed(1e6, p, T), rel=1e-6)    # at its steady speed by 60 s
    travelled = np.array([quad(lambda s: float(surge_speed(s, p, T)), 0.0, tk, epsabs=1e-12)[0] for tk in t[::100]])
    psi0 = d["plant.psi"][0]
    np.testing.assert_allclose(d["plant.x"][::100] - d["plant.x"][0], math.cos(psi0) * travelled, atol=1e-7)
    np.testing.assert_allclose(d["plant.y"][::100] - d["plant.y"][0], math.sin(psi0) * travelled, atol=1e-7)
    np.testing.assert_allclose(d["plant.K"], 0.5 * p.m11 * d["plant.u"] ** 2, rtol=1e-12)


def test_the_in_process_twin_runs_a_law_without_a_kernel(copy_with_a_fourth_law):
    root = copy_with_a_fourth_law
    code = ("import json, numpy as np\n"
            "from controller_fmu.laws import law_class, gain_preset\n"
            "from orchestrator.cosim.inprocess import simulate_inprocess\n"
            "from plant_fmu.vehicles import load_vehicle\n"
            f"p = load_vehicle('cranger').replace(**{DECOUPLE!r})\n"
            "law = law_class('constant_thrust')(p, gain_preset('constant_thrust', 'cranger', 'linear'))\n"
            "d = simulate_inprocess(p, law, 'linear', 20.0, disturbance_scale=0.0)\n"
            "print(json.dumps({k: d[k].tolist() for k in ('u', 'x', 'tau_u', 'elapsed')}))\n")
    res = run_in(root, "-c", code)
    assert res.returncode == 0, res.stderr
    d = json.loads(res.stdout)
    t = np.arange(401) * 0.05
    p = load_vehicle("cranger").replace(**DECOUPLE)
    np.testing.assert_allclose(d["u"], surge_speed(t, p, PRESETS["cranger/linear"]["T"]), rtol=0, atol=1e-8)
    np.testing.assert_allclose(d["elapsed"][:-1], t[:-1], atol=1e-9)
    assert set(d["tau_u"]) == {40.0}
