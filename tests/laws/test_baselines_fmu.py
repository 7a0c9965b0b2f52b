"""GISMC and ADSMC as drop-in controller FMUs: the symmetric twin, the paper's qualitative findings."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import probe, run_cli

from orchestrator.results.metrics import body_frame_errors, tracking_metrics
from plant_fmu.initial_state import PAPER_INITIAL_STATE


def run(**scenario):
    # the figures of these tests were measured from the former default start psi0 = pi/4 (the in-process
    # comparison's default start too); the paper presets now start each law at its calibrated psi0
    scenario.setdefault("x0", list(PAPER_INITIAL_STATE))
    res = probe("loop_probe", "scenario_run", {"scenario": scenario})
    assert res["complete"], res["error"]
    return res, {k: np.asarray(v) for k, v in res["data"].items()}


@pytest.mark.parametrize("controller", ["gismc", "adsmc"])
def test_baselines_track_the_linear_path_on_the_symmetric_twin(fmus, controller):
    # what these laws were designed for: no centre-of-mass shift (and, for GISMC, no sway disturbance,
    # which its design does not compensate: with the paper's f_v its lateral error stays ~0.17 m)
    res, d = run(plant="cranger_sym.fmu", controller=f"{controller}.fmu", disturbance_on=False)
    assert res["info"] == {"vehicle": "cranger_sym", "law": controller}
    m = tracking_metrics(d, 120.0, 32.0)
    assert m.final_position_error < 0.1, m.final_position_error
    assert m.max_abs_tau_u_applied <= 120.0 and m.max_abs_tau_r_applied <= 32.0


def test_adsmc_also_tracks_the_twin_with_the_disturbance_on(fmus):
    _, d = run(plant="cranger_sym.fmu", controller="adsmc.fmu")
    assert tracking_metrics(d).final_position_error < 0.1


def late(d, frac=0.25):
    t = d["time"]
    return t >= t[-1] - frac * (t[-1] - t[0])


def test_gismc_lateral_error_on_c_ranger_is_large_and_does_not_settle(fmus):
    # explicit criteria (Table 5 "Error y_e: -"): over the last 20 s the mean |y_e| exceeds 0.1 m
    # (twice BS-IQV's delta offset) and it is not shrinking by more than 1 cm per 10 s
    _, d = run(controller="gismc.fmu")
    _, y_e = body_frame_errors(d["x"], d["y"], d["psi"], d["x_d"], d["y_d"])
    w = late(d)
    assert np.mean(np.abs(y_e[w])) > 0.1
    slope = np.polyfit(d["time"][w], np.abs(y_e[w]), 1)[0]
    assert slope > -0.001
    _, b = run(controller="bsiqv.fmu")
    _, y_b = body_frame_errors(b["x"], b["y"], b["psi"], b["x_d"], b["y_d"])
    assert np.mean(np.abs(y_b[late(b)])) < 0.01       # while BS-IQV's settles


def test_both_baselines_use_less_control_effort_than_bsiqv_on_c_ranger_linear(fmus):
    effort = {}
    for c in ("bsiqv", "gismc", "adsmc"):
        _, d = run(controller=f"{c}.fmu")
        effort[c] = tracking_metrics(d).MIAC_tau
    # Table 5 "CIV ++": measured 25.5 and 25.5 N against 65.6 N; asserted with margin
    assert effort["gismc"] < 0.6 * effort["bsiqv"] and effort["adsmc"] < 0.6 * effort["bsiqv"]


@pytest.mark.parametrize("controller", ["gismc", "adsmc"])
def test_swapping_the_controller_needs_only_the_controller_option(fmus, tmp_path, controller):
    out = tmp_path / controller
    res = run_cli("-m", "orchestrator.cli", "cosim", "--controller", f"{controller}.fmu", "--out", str(out),
                  "--t-final", "10", "--no-plots")
    assert res.returncode == 0, res.stderr
    man = json.loads((out / "manifest.json").read_text())
    assert man["derived"]["gain_preset"] == f"{controller} / cranger / linear"
    assert "controller.tau_u -> plant.tau_u" in man["connections"]
    assert man["unconnected_inputs"] == []
    assert json.loads((out / "metrics.json").read_text())["complete"] is True


@pytest.mark.parametrize("controller", ["gismc", "adsmc"])
def test_baseline_fmu_run_equals_the_in_process_run(fmus, controller):
    import importlib

    from controller_fmu.laws import gain_preset
    from orchestrator.cosim.inprocess import simulate_inprocess
    from plant_fmu.vehicles import load_vehicle

    res, d = run(controller=f"{controller}.fmu", t_final=40.0)
    p = load_vehicle("cranger")
    Law = importlib.import_module(f"controller_fmu.{controller}").Law
    ours = simulate_inprocess(p, Law(p, gain_preset(controller, "cranger", "linear")), "linear", 40.0)
    for c in ("x", "y", "psi", "tau_u", "tau_r", "S1", "S2"):
        assert np.abs(d[c] - ours[c]).max() <= 1e-9 * max(1.0, np.abs(ours[c]).max()), c
