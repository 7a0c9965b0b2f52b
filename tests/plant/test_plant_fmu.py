"""The plant FMUs, built for real and run through FMPy (and libcosimpy) in subprocesses."""

from __future__ import annotations

import json
import math
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest
from helpers import assert_valid_with_units, probe
from scipy.integrate import solve_ivp

from plant_fmu import model
from plant_fmu.initial_state import PAPER_INITIAL_STATE
from plant_fmu.vehicles import load_vehicle

PLANTS = ["cranger", "ropos_c1", "ropos_c2", "cranger_sym", "ropos_c1_sym", "ropos_c2_sym"]
OUT = ["x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied", "zeta1", "zeta2", "zeta3",
       "delta_zeta1", "delta_zeta2", "K", "K1", "K2", "K3"]
H = 0.05


def prescribed_inputs(n: int, scale_u: float = 1.0, scale_r: float = 1.0) -> list[list[float]]:
    """A time-varying input row [tau_u, tau_r, f_u, f_v, f_r] per step; tau_u exceeds 120 N at times."""
    rows = []
    for k in range(n):
        t = k * H
        rows.append([scale_u * (60.0 + 70.0 * math.sin(0.3 * t)),
                     scale_r * (8.0 * math.sin(0.2 * t) + 4.0 * math.cos(0.05 * t)),
                     15.0 + 3.0 * math.sin(0.05 * t),
                     5.0 * math.sin(0.02 * t) - 1.5 * math.cos(0.01 * t),
                     5.0 * math.sin(0.02 * t) + math.cos(0.04 * t)])
    return rows


@pytest.mark.parametrize("name", PLANTS)
def test_fmpy_validate_finds_no_problem_and_every_real_has_a_unit(fmus, name):
    path = fmus / f"{name}.fmu"
    root = assert_valid_with_units(path)
    units = {sv.get("name"): sv.find("Real").get("unit") for sv in root.iter("ScalarVariable")
             if sv.find("Real") is not None}
    assert (units["tau_u"], units["tau_r"], units["psi"], units["r"], units["K"]) == ("N", "N.m", "rad", "rad/s", "J")
    assert root.find("DefaultExperiment").get("stepSize") == "0.05"
    # parameter start values come from the vehicle data file (single source of truth)
    p = load_vehicle(name)
    starts = {sv.get("name"): float(sv.find("Real").get("start")) for sv in root.iter("ScalarVariable")
              if sv.get("causality") == "parameter" and sv.find("Real") is not None}
    for k, v in p.numeric().items():
        assert starts[k] == v, k


def test_module_and_class_names_are_unique_per_fmu(fmus):
    seen_modules, seen_ids = set(), set()
    for name in PLANTS:
        with zipfile.ZipFile(fmus / f"{name}.fmu") as z:
            module = z.read("resources/slavemodule.txt").decode().strip()
            ident = ElementTree.fromstring(z.read("modelDescription.xml")).find("CoSimulation").get("modelIdentifier")
        assert module.startswith(f"iqv_{name}_")
        seen_modules.add(module)
        seen_ids.add(ident)
    assert len(seen_modules) == len(seen_ids) == len(PLANTS)


def reference_trajectory(name: str, inputs: list[list[float]]) -> np.ndarray:
    """scipy solve_ivp (DOP853, rtol 1e-10) of the matrix-form model, inputs held over each step."""
    p = load_vehicle(name)
    state = np.array(PAPER_INITIAL_STATE, dtype=float)
    out = [state.copy()]
    for k, (tu, tr, fu, fv, fr) in enumerate(inputs):
        tau = (model.saturate(tu, p.tau_u_max), 0.0, model.saturate(tr, p.tau_r_max))
        sol = solve_ivp(model.rhs, (k * H, (k + 1) * H), state, args=(p, tau, (fu, fv, fr)),
                        method="DOP853", rtol=1e-10, atol=1e-12)
        state = sol.y[:, -1]
        out.append(state.copy())
    return np.array(out)


@pytest.mark.parametrize("name, scale", [("cranger", (1.0, 1.0)), ("ropos_c2", (12.0, 40.0))])
def test_fmu_trajectory_matches_solve_ivp_over_80_s(fmus, name, scale):
    inputs = prescribed_inputs(1600, *scale)
    res = probe("plant_probe", "run", {"fmu": str(fmus / f"{name}.fmu"), "inputs": inputs})
    fmu = np.array(res["rows"])[:, :6]
    ref = reference_trajectory(name, inputs)
    assert np.abs(fmu[:, :2] - ref[:, :2]).max() < 1e-6   # m
    assert np.abs(fmu[:, 2] - ref[:, 2]).max() < 1e-6     # rad
    path_length = np.hypot(*np.diff(fmu[:, :2], axis=0).T).sum()
    assert path_length > 10.0 and np.abs(fmu[:, 2]).max() > 1.0   # it really moved and turned


def test_fmu_outputs_equal_direct_calls_of_the_model_functions(fmus):
    name = "cranger"
    inputs = prescribed_inputs(400)
    res = probe("plant_probe", "run", {"fmu": str(fmus / f"{name}.fmu"), "inputs": inputs})
    rows = np.array(res["rows"])
    p = load_vehicle(name)
    dyn = model.VesselDynamics(p)
    state = PAPER_INITIAL_STATE
    for k, (tu, tr, fu, fv, fr) in enumerate(inputs):
        tu_s, tr_s = model.saturate(tu, p.tau_u_max), model.saturate(tr, p.tau_r_max)
        state = dyn.step(state, tu_s + fu, fv, tr_s + fr, H, 10)
        z1, z2, z3, K, K1, K2, K3 = dyn.observe(*state[3:])
        expect = [*state, tu_s, tr_s, z1, z2, z3, z1 - state[3], z2 - state[4], K, K1, K2, K3]
        np.testing.assert_allclose(rows[k + 1], expect, rtol=0, atol=1e-12)
        # and the observables agree with the matrix-form functions
        nu = state[3:]
        np.testing.assert_allclose(rows[k + 1][13:17], model.kinetic_energies(p, nu), rtol=1e-12)
    assert rows[:, 6].max() == p.tau_u_max  # saturation was exercised


@pytest.mark.parametrize("name", ["cranger", "ropos_c1"])
def test_kinetic_energy_never_increases_without_forces(fmus, name):
    params = {"u0": 1.2, "v0": -0.4, "r0": 0.5}
    res = probe("plant_probe", "run", {"fmu": str(fmus / f"{name}.fmu"), "inputs": [[0.0] * 5] * 600,
                                       "params": params})
    K = np.array(res["rows"])[:, OUT.index("K")]
    assert K[0] > 1.0
    assert np.all(np.diff(K) <= 1e-12 * K[0])
    assert K[-1] < 0.05 * K[0]


def test_symmetric_twin_reports_zeta_equal_nu_exactly(fmus):
    res = probe("plant_probe", "run", {"fmu": str(fmus / "cranger_sym.fmu"),
                                       "inputs": prescribed_inputs(300)})
    rows = np.array(res["rows"])
    np.testing.assert_array_equal(rows[:, 8:11], rows[:, 3:6])
    assert not rows[:, 11:13].any()
    asym = np.array(probe("plant_probe", "run", {"fmu": str(fmus / "cranger.fmu"),
                                                 "inputs": prescribed_inputs(300)})["rows"])
    assert np.abs(asym[:, 11]).max() > 1e-3  # the shifted vehicle does have Delta zeta


def test_state_save_restore_replays_identically_and_reset_returns_initial_outputs(fmus):
    res = probe("plant_probe", "state_replay", {"fmu": str(fmus / "cranger.fmu"),
                                                "inputs": prescribed_inputs(200), "split": 80})
    assert res["first"] == res["second"] == res["third"]
    assert res["after_reset"] == res["initial_start_values"]
    assert res["after_reset"][:3] == list(PAPER_INITIAL_STATE[:3])
    blob = json.loads(res["blob"])
    assert {"x", "u", "tau_u", "failure"} <= set(blob)


def test_saturation_is_applied_and_reported(fmus):
    inputs = [[1000.0, 100.0, 0.0, 0.0, 0.0]] * 5 + [[-1000.0, -100.0, 0.0, 0.0, 0.0]] * 5
    rows = np.array(probe("plant_probe", "run", {"fmu": str(fmus / "cranger.fmu"), "inputs": inputs})["rows"])
    assert list(rows[1:6, 6]) == [120.0] * 5 and list(rows[1:6, 7]) == [32.0] * 5
    assert list(rows[6:, 6]) == [-120.0] * 5 and list(rows[6:, 7]) == [-32.0] * 5


@pytest.mark.parametrize("params, inputs, words, at_step", [
    ({"m33": 1.0}, [], "initialisation failed.*M is not positive definite.*N3", None),
    ({"m11": -3.0}, [], "initialisation failed.*m11", None),
    ({"n_substeps": 0}, [], "n_substeps = 0 must be >= 1", None),
    ({"x0": float("nan")}, [], "initial state x0 = nan", None),
    ({}, [[0.0] * 5, [float("nan"), 0, 0, 0, 0]], "discard.*input tau_u = nan is not finite", 1),
    ({}, [[0.0, 0, 0, 0, float("inf")]], "input f_r = inf is not finite", 0),
    ({"tau_u_max": 1e308}, [[0.0] * 5, [1e308, 0, 0, 0, 0]], "state .* became .*blew up", 1),
    ({"m13": 1e200}, [], "M is not positive definite: N3 = .*-inf", None),                 # overflow in m13^2
    ({"r0": 1e300}, [[0.0] * 5], "plant blew up", 0),             # inf/nan (or cos(inf)) inside an RK4 stage
])
def test_bad_input_gives_an_error_status_with_the_variable_named(fmus, params, inputs, words, at_step):
    res = probe("plant_probe", "bad", {"fmu": str(fmus / "cranger.fmu"), "params": params, "inputs": inputs})
    import re

    assert re.search(words, res["message"]), res["message"]
    assert res["message"].startswith("cranger (cranger.fmu):")
    assert res["fatal"] is False          # error/discard, never fatal: the host survives and frees it
    assert res["step"] == at_step
    if at_step is not None:               # the last good state is kept, not overwritten
        assert all(map(math.isfinite, res["rows"][-1][:6]))
        assert res["rows"][-1] == res["rows"][-2]


@pytest.mark.parametrize("h", [0.0, -0.05, float("inf")])
def test_non_positive_or_infinite_step_size_is_refused(fmus, h):
    res = probe("plant_probe", "bad", {"fmu": str(fmus / "cranger.fmu"), "params": {},
                                       "inputs": [[0.0] * 5], "h": h})
    assert f"communication step size {h!r} must be > 0" in res["message"], res["message"]
    assert res["step"] == 0 and res["fatal"] is False


def test_many_fmus_and_reloads_in_one_process(fmus):
    paths = [str(fmus / f"{n}.fmu") for n in ("cranger", "ropos_c1", "cranger")]
    res = probe("plant_probe", "many_loads", {"fmus": paths, "rounds": 6})
    finals = res["finals"]
    assert all(r == finals[0] for r in finals)           # every round identical
    assert finals[0][0] == finals[0][2]                  # two instances of one FMU independent and equal
    assert finals[0][0][1] == 28.6 and finals[0][1][1] == 7457.0


def test_plant_runs_under_libcosimpy_with_the_same_outputs(fmus):
    const = {"tau_u": 90.0, "tau_r": 3.0, "f_u": 15.0, "f_v": -1.5, "f_r": 1.0}
    n = 400
    cosim = probe("plant_probe", "libcosim", {"fmu": str(fmus / "cranger.fmu"), "inputs_const": const,
                                              "n_steps": n})["final"]
    ours = probe("plant_probe", "run", {"fmu": str(fmus / "cranger.fmu"),
                                        "inputs": [list(const.values())] * n})["rows"][-1]
    np.testing.assert_allclose(cosim, ours, rtol=0, atol=1e-12)
    assert abs(ours[0] - PAPER_INITIAL_STATE[0]) > 1.0


def test_an_exception_inside_the_rk4_step_is_a_discard_not_fatal(fmus):
    # on the symmetric twin a yaw moment of 1e200 N m drives psi to inf inside an RK4 stage: cos(inf) raises
    # in pure Python and gives nan in compiled code; either way a discard naming the blow-up
    res = probe("plant_probe", "bad", {"fmu": str(fmus / "cranger_sym.fmu"), "params": {},
                                       "inputs": [[0.0, 0.0, 0.0, 0.0, 1e200]]})
    assert "blew up" in res["message"] and res["fatal"] is False, res["message"]
    assert res["rows"][-1][:6] == res["rows"][0][:6]   # the initial state is kept
