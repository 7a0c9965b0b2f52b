"""The closed loop through the real FMUs: against the in-process loop, the paper, and bad plans."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import PAPER, probe

from controller_fmu import reference as ref_mod
from controller_fmu.bsiqv import Law as BsIqv
from controller_fmu.laws import gain_preset
from orchestrator.cosim.inprocess import simulate_inprocess
from orchestrator.results.metrics import tracking_metrics
from plant_fmu.disturbance import paper_disturbance
from plant_fmu.initial_state import PAPER_INITIAL_STATE
from plant_fmu.vehicles import load_vehicle

COMPARED = ["x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied", "K", "K1", "delta_zeta1",
            "x_d", "y_d", "f_u", "f_r", "tau_u", "tau_r", "S1", "S2", "w1_hat", "zeta3_d"]


def paper_row(vehicle, law, trajectory):
    for row in PAPER["runs"]:
        if (row["vehicle"], row["controller"], row["trajectory"]) == (vehicle, law, trajectory):
            return row
    raise KeyError((vehicle, law, trajectory))


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_fmu_run_equals_the_in_process_run_of_the_same_functions(fmus, ordering):
    # simulate_inprocess starts at PAPER_INITIAL_STATE unless told otherwise: the FMU run starts there too
    fmu = probe("loop_probe", "scenario_run", {"scenario": {"ordering": ordering, "x0": list(PAPER_INITIAL_STATE)},
                                               "columns": COMPARED})
    assert fmu["complete"], fmu["error"]
    p = load_vehicle("cranger")
    law = BsIqv(p, gain_preset("bsiqv", "cranger", "linear"))
    ours = simulate_inprocess(p, law, "linear", 80.0, ordering=ordering)
    for c in COMPARED:
        a, b = np.asarray(fmu["data"][c]), ours[c]
        assert a.shape == b.shape == (1601,), c
        assert np.abs(a - b).max() <= 1e-9 * max(1.0, np.abs(b).max()), (c, np.abs(a - b).max())


def test_the_two_orderings_differ_by_the_one_step_delay():
    p = load_vehicle("cranger")
    gs = simulate_inprocess(p, BsIqv(p, gain_preset("bsiqv", "cranger", "linear")), "linear", 80.0)
    ja = simulate_inprocess(p, BsIqv(p, gain_preset("bsiqv", "cranger", "linear")), "linear", 80.0,
                            ordering="jacobi")
    # Jacobi applies at [t_k, t_k+h] the command computed at t_(k-1) ...
    np.testing.assert_array_equal(ja["tau_u_applied"][2:6],
                                  np.clip(ja["tau_u"][0:4], -p.tau_u_max, p.tau_u_max))
    # ... Gauss-Seidel the one computed at t_k
    np.testing.assert_array_equal(gs["tau_u_applied"][1:5],
                                  np.clip(gs["tau_u"][0:4], -p.tau_u_max, p.tau_u_max))
    # both converge; the trajectories differ but by little (stated tolerance: 0.05 m)
    assert np.abs(gs["x"] - ja["x"]).max() < 0.05 and np.abs(gs["x"] - ja["x"]).max() > 1e-6


@pytest.mark.parametrize("vehicle", ["cranger", "ropos_c1"])
def test_paper_case_linear_through_fmus_converges_within_limits_and_matches_the_papers_order(fmus, vehicle):
    res = probe("loop_probe", "scenario_run", {"scenario": {"plant": f"{vehicle}.fmu"}})
    assert res["complete"], res["error"]
    assert res["info"] == {"vehicle": vehicle, "law": "bsiqv"}
    d = {k: np.asarray(v) for k, v in res["data"].items()}
    p = load_vehicle(vehicle)
    assert np.abs(d["tau_u_applied"]).max() <= p.tau_u_max
    assert np.abs(d["tau_r_applied"]).max() <= p.tau_r_max
    m = tracking_metrics(d, p.tau_u_max, p.tau_r_max)
    assert m.final_position_error < 0.1
    row = paper_row(vehicle, "bsiqv", "linear")
    # Stated tolerance (measured, see the issue note): the force/torque indices within 45 %, the
    # error indices within a factor of 4 of the paper, but MIA_ye on C-Ranger: from the shared start (17 deg)
    # ours is 0.13 of the paper's (99 % of it accrues in the first 20 s; docs/paper/report.md, Targets)
    for k in ("MIAC_tau_u", "MIAC_tau_r"):
        assert 1 / 1.45 < getattr(m, k) / row[k] < 1.45, (k, getattr(m, k), row[k])
    for k in ("MIA_xe", "MIA_ye", "RMS_e"):
        low = 0.1 if (vehicle, k) == ("cranger", "MIA_ye") else 0.25
        assert low < getattr(m, k) / row[k] < 4.0, (k, getattr(m, k), row[k])


def test_default_connections_by_name_and_the_unconnected_inputs(fmus):
    res = probe("loop_probe", "plan_error", {"components": {
        "controller": str(fmus / "bsiqv.fmu"), "plant": str(fmus / "cranger.fmu"),
        "reference": str(fmus / "reference.fmu")}})
    assert res["message"] == ""
    assert "controller.tau_u -> plant.tau_u" in res["connections"]
    assert "plant.psi -> controller.psi" in res["connections"]
    assert "reference.yd_ddot -> controller.yd_ddot" in res["connections"]
    assert sorted(res["unconnected"]) == ["plant.f_r", "plant.f_u", "plant.f_v"]


@pytest.mark.parametrize("connections, words", [
    ([["plant", "x", "controller", "x"], ["plant", "y", "controller", "x"]], "connected twice"),
    ([["plant", "x", "controller", "tau_u"]], "controller.tau_u is an output, not an input"),
    ([["plant", "tau_u", "controller", "x"]], "plant.tau_u is an input, not an output"),
    ([["plant", "m11", "controller", "x"]], "plant.m11 is a parameter, not an output"),
    ([["plant", "xx", "controller", "x"]], "no variable named 'xx'; did you mean x"),
    ([["boat", "x", "controller", "x"]], "no component named 'boat'"),
    ([["plant", "x", "plant", "tau_u"]], "cannot feed itself"),
])
def test_impossible_connections_are_refused_before_running(fmus, connections, words):
    res = probe("loop_probe", "plan_error", {"components": {
        "controller": str(fmus / "bsiqv.fmu"), "plant": str(fmus / "cranger.fmu")}, "connections": connections})
    assert words in res["message"], res["message"]


def test_ambiguous_name_match_is_refused(fmus):
    res = probe("loop_probe", "plan_error", {"components": {
        "controller": str(fmus / "bsiqv.fmu"), "plant": str(fmus / "cranger.fmu"),
        "plant2": str(fmus / "ropos_c1.fmu")}})
    assert "matches outputs of several components" in res["message"]


def test_reference_and_disturbance_fmus_equal_the_pure_functions(fmus):
    for traj in (0, 1):
        res = probe("loop_probe", "source_run", {"fmu": str(fmus / "reference.fmu"),
                                                 "params": {"trajectory": traj, "x_off": 1.5, "t_start": 2.0},
                                                 "n": 400})
        rows = np.array(res["rows"])
        kind = ref_mod.TRAJECTORIES[traj]
        expect = np.array([ref_mod.reference(kind, k * 0.05, 2.0, 1.5, 0.0) for k in range(401)])
        np.testing.assert_allclose(rows, expect, rtol=0, atol=1e-12)  # t_k + h vs (k+1) h: an ulp
        # the derivatives are those of the positions (central differences, 0.05 s)
        t = np.arange(401) * 0.05
        np.testing.assert_allclose(np.gradient(rows[:, 1], t)[5:-5], rows[5:-5, 3], atol=1e-4)
        np.testing.assert_allclose(np.gradient(rows[:, 3], t)[5:-5], rows[5:-5, 5], atol=1e-5)
    on = np.array(probe("loop_probe", "source_run", {"fmu": str(fmus / "disturbance.fmu"),
                                                     "params": {"scale": 0.5}, "n": 100})["rows"])
    np.testing.assert_allclose(on, [paper_disturbance(k * 0.05, 0.5) for k in range(101)], atol=1e-15)
    off = np.array(probe("loop_probe", "source_run", {"fmu": str(fmus / "disturbance.fmu"),
                                                      "params": {"enabled": 0}, "n": 10})["rows"])
    assert not off.any()


def test_controller_fmu_state_restore_replays_and_reset_clears_it(fmus):
    rng = np.random.default_rng(7)
    samples = [[0.7 + 0.1 * k * 0.05, 0.7, 0.8, 0.1, 0.0, 0.05, 0.2 * k * 0.05, 0.2 * k * 0.05, 0.2, 0.2, 0, 0]
               for k in range(60)]
    samples = (np.array(samples) + rng.normal(scale=0.01, size=(60, 12))).tolist()
    res = probe("loop_probe", "controller_state", {"fmu": str(fmus / "bsiqv.fmu"), "samples": samples,
                                                   "split": 25})
    assert res["a"] == res["b"] == res["c"]
    assert res["after_reset"] == res["initial"]
    w1 = res["outputs"].index("w1_hat")
    assert res["first_part"][-1][w1] > 0          # the adaptive estimate moved ...
    assert res["after_reset"][w1] == 0.0          # ... and reset cleared it
    assert "xc" in res["blob"]


@pytest.mark.parametrize("fmu, params, inputs, garbage, words", [
    ("bsiqv", {}, {"psi": float("inf")}, False, "input psi = inf is not finite"),
    ("gismc", {}, {"x_d": float("nan")}, False, "input x_d = nan is not finite"),
    ("adsmc", {"m13": 1e200}, {}, False, "M is not positive definite"),
    ("bsiqv", {}, {}, True, "cannot deserialize an FMU state"),
    ("cranger", {}, {}, True, "cannot deserialize an FMU state"),
    ("reference", {"t_start": float("inf")}, {}, False, "parameter t_start = inf is not finite"),
])
def test_bad_values_never_make_our_fmus_fatal(fmus, fmu, params, inputs, garbage, words):
    res = probe("loop_probe", "never_fatal", {"fmu": str(fmus / f"{fmu}.fmu"), "params": params,
                                              "init_inputs": inputs, "garbage_state": garbage})
    assert words in res["message"], res["message"]
    assert res["fatal"] is False


SET_UNDER_THE_FMU_NAME = """
from orchestrator.build import fmu_dir
from orchestrator.cosim.master import CoSimulation
from orchestrator.errors import PlanError
from orchestrator.interrupt import exit_process
cosim = CoSimulation({"plant": fmu_dir() / "cranger.fmu"}, aliases={"plant": {"mass": ("m11", 1.0, 0.0)}})
try:
    cosim.set_parameters({"plant": {"m11": 200.0}})
except PlanError as exc:
    print("PlanError:", exc)
cosim.close()
exit_process(0)
"""


def test_a_parameter_set_under_the_fmus_own_name_of_a_renamed_variable_is_one_line(fmus):
    # was an AttributeError ('NoneType' object has no attribute 'causality')
    import subprocess
    import sys

    from helpers import REPO

    res = subprocess.run([sys.executable, "-c", SET_UNDER_THE_FMU_NAME], capture_output=True, text=True, cwd=REPO,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == ("PlanError: plant.m11 is presented as plant.mass by the mapping; "
                                  "set it under that name"), res.stdout
