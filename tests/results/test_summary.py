"""The printed summary, its warnings and the paper column: unit checks and runs made to trigger each warning.

Warnings are checked twice: on signals with a known answer (square waves, constant headings), and on
real runs of ``iqv-cosim`` whose ``timeseries.csv`` is re-read here and measured again by a plain
loop written independently of :mod:`orchestrator.results.summary`.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import numpy as np
import pytest
from helpers import run_cli

from orchestrator.build.targets import fmu_dir
from orchestrator.model.context import RunContext
from orchestrator.model.scenario import Scenario
from orchestrator.paper.case import paper_differences, paper_scenario
from orchestrator.paper.data import paper_row
from orchestrator.paper.start import calibrated_psi0, paper_start
from orchestrator.results import summary
from orchestrator.results.heading import HeadingSeries, heading_figures, heading_series, path_tangent, wrap
from orchestrator.results.summary import (
    CHATTER_DEADBAND,
    CHATTER_MIN_TIME,
    CHATTER_RATE,
    CHATTER_WINDOW,
    FINAL_ERROR_LIMIT,
    RATIO_FLOOR_POSITION,
    SATURATION_SHARE,
    PaperComparison,
    chatter,
    format_summary,
)
from plant_fmu.initial_state import PAPER_INITIAL_STATE

H = 0.05


# -- chattering on signals with a known answer --------------------------------------------------------

@pytest.mark.parametrize("freq", [0.5, 1.0, 2.0, 3.0, 5.0])
def test_chatter_counts_the_sign_changes_of_a_square_wave(freq):
    # +-20 for 30 s from t = 10 s: 2 * freq sign changes per second; 0 elsewhere
    t = np.round(np.arange(0.0, 60.0 + H / 2, H), 10)
    on = (t >= 10.0) & (t < 40.0)
    tau = np.where(on, 20.0 * np.sign(np.sin(2 * np.pi * freq * (t - 10.0) + 1e-9)), 0.0)
    c = chatter(t, tau, limit=32.0)
    rate = 2 * freq
    assert c.peak_rate == pytest.approx(rate, abs=1.0)        # a window may catch one change more or less
    if rate >= CHATTER_RATE + 1:
        assert c.time == pytest.approx(30.0, abs=2 * CHATTER_WINDOW)
        assert c.amplitude == pytest.approx(20.0)
    elif rate < CHATTER_RATE - 1:
        assert c.time == 0.0 and c.amplitude == 0.0


def test_chatter_ignores_changes_inside_the_dead_band_and_slow_swings():
    t = np.arange(0.0, 30.0 + H / 2, H)
    small = 0.9 * CHATTER_DEADBAND * 32.0 * np.sign(np.sin(2 * np.pi * 4 * t + 1e-9))   # 8 changes/s, too small
    assert chatter(t, small, 32.0).time == 0.0
    slow = 30.0 * np.sin(2 * np.pi * 0.2 * t)                                          # 0.4 changes/s
    assert chatter(t, slow, 32.0).time == 0.0
    # the same fast wave, now above the dead band, chatters for the whole run
    assert chatter(t, small / 0.9 * 1.5, 32.0).time == pytest.approx(30.0, abs=CHATTER_WINDOW)


# -- heading -----------------------------------------------------------------------------------------

def test_path_tangent_is_measured_from_north_towards_east():
    assert path_tangent(np.array([1.0]), np.array([0.0]))[0] == pytest.approx(0.0)           # north
    assert path_tangent(np.array([0.0]), np.array([1.0]))[0] == pytest.approx(math.pi / 2)   # east
    assert path_tangent(np.array([0.2]), np.array([0.2]))[0] == pytest.approx(math.pi / 4)   # eq. 56
    assert np.isnan(path_tangent(np.array([0.0]), np.array([0.0]))[0])
    assert wrap(np.array([3 * math.pi, -math.pi, 0.5]))[0] == pytest.approx(math.pi)
    assert wrap(np.array([-math.pi]))[0] == pytest.approx(math.pi)


def test_heading_figures_of_a_vessel_going_stern_first():
    t = np.arange(0.0, 80.0 + H / 2, H)
    # turns from pi/4 through +200 deg and stays there: 20 deg short of stern-first on the linear path
    psi = math.pi / 4 + np.radians(200.0) * np.minimum(t / 20.0, 1.0)
    data = {"time": t, "psi": psi, "xd_dot": np.full_like(t, 0.2), "yd_dot": np.full_like(t, 0.2)}
    s = heading_series(data)
    f = heading_figures(t, s)
    assert f.swing == pytest.approx(np.radians(200.0))
    assert f.late_offset == pytest.approx(np.radians(160.0))   # |wrap(200 deg)| = 160 deg
    assert f.stern_first
    ahead = heading_figures(t, HeadingSeries(s.psi, s.psi_d, np.zeros_like(t)))
    assert not ahead.stern_first and ahead.late_offset == 0.0


# -- the paper comparison ------------------------------------------------------------------------------

def _context(sc, vehicle="cranger", law="bsiqv", x0=None, **paths):
    """The RunContext a plan of ``sc`` would give with our FMUs of ``vehicle`` and ``law`` (x0: the start used)."""
    p = {"plant": f"{vehicle}.fmu", "controller": f"{law}.fmu", "reference": "reference.fmu",
         "disturbance": "disturbance.fmu"}
    p.update(paths)
    used = x0 if x0 is not None else (sc.x0 if sc.x0 is not None else paper_start(law or "bsiqv").x0)
    return RunContext(sc, {k: str(fmu_dir() / v) if "/" not in v else v for k, v in p.items()}, vehicle, law,
                      f"{law} / {vehicle} / {sc.trajectory}", tuple(used))


def test_the_paper_scenario_is_the_default_scenario_for_the_default_case():
    # the default scenario gives no x0 (the paper's start of its law); the paper's case states it
    ref = paper_scenario("cranger", "bsiqv", "linear")
    assert dataclasses.replace(ref, x0=None) == Scenario()
    assert ref.x0 == (0.7, 0.7, calibrated_psi0("bsiqv"), 0.0, 0.0, 0.0)
    assert paper_differences(_context(Scenario())) == []
    assert paper_differences(_context(ref)) == []
    sc = paper_scenario("ropos_c2", "gismc", "complex")
    assert paper_differences(_context(sc, "ropos_c2", "gismc")) == []


@pytest.mark.parametrize("change, words", [
    (dict(ordering="jacobi"), "ordering jacobi (paper: gauss-seidel)"),
    (dict(h=0.01), "step h 0.01 s (paper: 0.05 s)"),
    (dict(t_final=20.0), "t_final 20 s (paper: 80 s)"),
    (dict(disturbance_on=False), "disturbance off"),
    (dict(model_error=0.2), "model error +0.2"),
    (dict(x0=(0.7, 0.7, 0.0, 0.0, 0.0, 0.0)), f"psi0 = 0 rad (0 deg) (paper: {calibrated_psi0('bsiqv'):g} rad"),
    (dict(x0=PAPER_INITIAL_STATE), "psi0 = 0.785398 rad (45 deg) (paper: "),
    (dict(overrides={"controller.k": 1.2}), "--set controller.k=1.2"),
    (dict(mapping="m.txt"), "--map m.txt"),
])
def test_each_difference_from_the_paper_case_is_named(change, words):
    diffs = paper_differences(_context(dataclasses.replace(Scenario(), **change)))
    assert len(diffs) == 1 and words in diffs[0], diffs


def test_a_value_typed_differently_is_still_the_paper_case():
    psi0 = calibrated_psi0("gismc")
    typed = (0.7, 0.7, float(f"{psi0:.17g}") * (1 + 1e-15), 0, 0, 0)
    assert paper_differences(_context(Scenario(controller="gismc.fmu", x0=typed), law="gismc")) == []
    assert PAPER_INITIAL_STATE[2] == pytest.approx(math.pi / 4)  # the plant FMU's own start, unchanged


def test_the_x0_the_plan_used_decides_not_the_scenario_field():
    # a run of the default scenario whose plan resolved another start (e.g. an older calibration) is not the case
    diffs = paper_differences(_context(Scenario(), x0=(0.7, 0.7, 0.0, 0.0, 0.0, 0.0)))
    assert len(diffs) == 1 and diffs[0].startswith("psi0 = 0 rad") and "calibrated" in diffs[0], diffs


def test_other_fmus_or_cases_hide_the_paper_column():
    # a gain preset forced for another vehicle on C-Ranger's plant: ROPOS's paper row must not show
    diffs = paper_differences(_context(Scenario(vehicle="ropos_c1"), "ropos_c1", plant="cranger.fmu"))
    assert any("plant FMU" in d and "cranger.fmu" in d for d in diffs), diffs
    assert paper_differences(_context(Scenario(plant="cranger_sym.fmu"), "cranger_sym")) == [
        "the paper has no cranger_sym / bsiqv / linear case"]
    assert "not one of ours" in paper_differences(_context(Scenario(), vehicle=None))[0]
    third = paper_differences(_context(Scenario(plant="/x/their.fmu"), plant="/x/their.fmu"))
    assert third and "plant FMU /x/their.fmu" in third[0]


# -- ratio warnings ------------------------------------------------------------------------------------

def test_ratio_warnings_band_and_position_floor():
    values = {"MIA_ye": 0.0587, "MIA_xe": 0.0092, "MIAC_tau_r": 7.1325, "MIAC_tau_u": 59.611, "mean_K": 12.42}
    paper = PaperComparison(True, (), values, 2)
    ours = {"MIA_ye": 0.0174,                 # ratio 0.30 but only 0.041 m apart: below the floor
            "MIA_xe": 0.0092 + RATIO_FLOOR_POSITION + 0.01,   # ratio 7.5 and 0.06 m apart: flagged
            "MIAC_tau_r": 19.41,              # ratio 2.72: flagged (no floor for forces)
            "MIAC_tau_u": 59.9,               # ratio 1.00
            "mean_K": 12.42 * 0.49}           # ratio 0.49: flagged
    got = {w.code: w for w in summary._ratio_warnings(ours, paper)}
    assert set(got) == {"paper_ratio_MIA_xe", "paper_ratio_MIAC_tau_r", "paper_ratio_mean_K"}
    assert got["paper_ratio_MIAC_tau_r"].value == pytest.approx(19.41 / 7.1325)
    assert "2.72 x the paper's 7.133 N.m" in got["paper_ratio_MIAC_tau_r"].message


def test_summary_prints_not_settled_and_units_on_every_row():
    m = {"MIA_xe": 0.1, "settling_time": None, "settling_band": 0.1, "final_position_error": 0.3,
         "time_in_saturation_u": 2.0, "time_in_saturation_r": 1.0, "late_mean_abs_heading_offset": math.pi,
         "paper": {"is_paper_case": False, "differences": ["ordering jacobi (paper: gauss-seidel)"]},
         "warnings": [{"message": "not settled: ..."}]}
    lines = format_summary(m).splitlines()
    assert lines[0].split() == ["index", "unit", "ours"]
    rows = {ln[:36].strip(): ln[36:].split() for ln in lines[1:] if ln[:36].strip() in
            {r.label for r in summary.ROWS}}
    assert rows["settling time"] == ["s", "not", "settled", "(band", "0.1", "m)"]
    assert rows["|psi - psi_d|, last 25%"] == ["deg", "180"]
    assert rows["tau_r at its limit"] == ["s", "1"]
    assert all(len(v) >= 2 for v in rows.values())            # a unit and a value on every row
    assert "no paper column: ordering jacobi (paper: gauss-seidel)" in lines
    assert lines[-1] == "warning: not settled: ..."


# -- real runs ---------------------------------------------------------------------------------------

def _run(tmp_path, *args):
    out = tmp_path / "run"
    res = run_cli("-m", "orchestrator.cli", "cosim", "--out", str(out), "--no-plots", *args)
    assert res.returncode == 0, res.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    col = {h: np.array([float(r[i]) for r in rows[1:]]) for i, h in enumerate(rows[0])}
    return res.stdout, metrics, col


def _sign_changes_per_window(t, tau, limit):
    """An independent count: walk the samples, remember the last sign outside the dead band."""
    counts: dict[int, int] = {}
    last = 0
    for ti, v in zip(t, tau):
        if abs(v) <= CHATTER_DEADBAND * limit:
            continue
        s = 1 if v > 0 else -1
        if last and s != last:
            k = int((ti - t[0]) // CHATTER_WINDOW)
            counts[k] = counts.get(k, 0) + 1
        last = s
    return counts


def _codes(metrics):
    return {w["code"] for w in metrics["warnings"]}


def test_the_default_run_starts_at_the_calibrated_heading_and_shows_the_paper_column(fmus, tmp_path):
    stdout, m, col = _run(tmp_path)
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["derived"]["x0_source"] == "calibrated psi0 of bsiqv"
    assert col["plant.psi"][0] == calibrated_psi0("bsiqv") and col["plant.x"][0] == 0.7
    assert m["paper"]["is_paper_case"] and m["paper"]["differences"] == []
    assert stdout.splitlines()[1].split()[-3:] == ["ours", "paper", "ratio"]
    assert "paper: Table 2 of Herman 2025; this run is the paper's case unchanged" in stdout
    # from the shared calibrated start (17 deg) the law turns at full torque for 2 s only; the one warning is the
    # ratio of MIA_ye (ours 0.13 x the paper's: the start transient is short); the stern-first travel is a note
    # under the table (a property of the paper's law, not a fault of the run)
    assert _codes(m) == {"paper_ratio_MIA_ye"}
    assert "note: the vessel goes along its path stern first (mean |psi - psi_d| = 172 deg > 90 deg" in stdout
    assert 0 < m["time_in_saturation_r"] < SATURATION_SHARE * 80
    for name, lim in (("tau_u", 120.0), ("tau_r", 32.0)):
        counts = _sign_changes_per_window(col["time"][:-1], col[f"controller.{name}"][:-1], lim)
        assert max(counts.values(), default=0) < CHATTER_RATE * CHATTER_WINDOW
    assert m["time_in_saturation_u"] < SATURATION_SHARE * 80
    assert m["final_position_error"] < m["settling_band"]
    # every index but MIA_ye (0.13) within a factor 1.5 of the paper's (measured; the lowest other: RMS_e 0.71)
    assert {k for k, r in m["paper"]["ratios"].items() if not 1 / 1.5 <= r <= 1.5} == {"MIA_ye"}
    # the heading: about 239 deg of swing, then stern first (about 172 deg off the path tangent)
    assert math.degrees(m["heading_swing"]) == pytest.approx(239, abs=5)
    assert math.degrees(m["late_mean_abs_heading_offset"]) == pytest.approx(172, abs=3) and m["stern_first"]
    psi_d = np.arctan2(col["reference.yd_dot"], col["reference.xd_dot"])
    off = np.abs(np.angle(np.exp(1j * (col["plant.psi"] - psi_d))))
    assert m["late_mean_abs_heading_offset"] == pytest.approx(off[col["time"] >= 60.0].mean(), rel=1e-9)


def test_the_readme_example_chatters_in_tau_r_and_hides_the_paper_column(fmus, tmp_path):
    stdout, m, col = _run(tmp_path, "--set", "controller.k=1.2", "--set", "plant.n_substeps=20", "--ordering", "jacobi",
                          "--x0", "0.7,0.7,pi/4,0,0,0")
    assert {"chattering_tau_r", "saturation_tau_r"} <= _codes(m) and "chattering_tau_u" not in _codes(m)
    counts = _sign_changes_per_window(col["time"][:-1], col["controller.tau_r"][:-1], 32.0)
    hot = [k for k, n in counts.items() if n >= CHATTER_RATE * CHATTER_WINDOW]
    assert m["chatter_time_tau_r"] == pytest.approx(len(hot) * CHATTER_WINDOW)
    assert m["chatter_time_tau_r"] >= 40.0 and m["peak_sign_changes_tau_r"] == max(counts.values())
    w = next(w for w in m["warnings"] if w["code"] == "chattering_tau_r")
    assert f"for {m['chatter_time_tau_r']:.0f} s" in w["message"] and "+-32 N.m" in w["message"]
    assert not m["paper"]["is_paper_case"] and m["paper"]["values"] is None
    assert m["paper"]["differences"][0] == "ordering jacobi (paper: gauss-seidel)"
    assert m["paper"]["differences"][1].startswith("psi0 = 0.785398 rad (45 deg) (paper: ")
    assert m["paper"]["differences"][2:] == ["--set controller.k=1.2", "--set plant.n_substeps=20"]
    assert "paper" not in stdout.splitlines()[1] and "no paper column: ordering jacobi" in stdout
    assert f"warning: {w['message']}" in stdout.splitlines()


def test_a_surge_gain_that_makes_tau_u_chatter(fmus, tmp_path):
    _, m, col = _run(tmp_path, "--set", "controller.g1=200", "-q")
    assert "chattering_tau_u" in _codes(m)
    counts = _sign_changes_per_window(col["time"][:-1], col["controller.tau_u"][:-1], 120.0)
    assert m["chatter_time_tau_u"] == pytest.approx(
        sum(CHATTER_WINDOW for n in counts.values() if n >= CHATTER_RATE * CHATTER_WINDOW))
    assert m["chatter_time_tau_u"] >= CHATTER_MIN_TIME


def test_weak_thrust_saturates_and_never_settles(fmus, tmp_path):
    _, m, col = _run(tmp_path, "--set", "plant.tau_u_max=10", "-q")
    assert {"saturation_tau_u", "not_settled", "final_error"} <= _codes(m)
    at_limit = np.abs(col["plant.tau_u_applied"][1:]) >= 10.0 * (1 - 1e-12)
    assert m["time_in_saturation_u"] == pytest.approx(np.sum(np.diff(col["time"])[at_limit]))
    final = math.hypot(col["plant.x"][-1] - col["reference.x_d"][-1], col["plant.y"][-1] - col["reference.y_d"][-1])
    assert final > FINAL_ERROR_LIMIT
    w = {w["code"]: w for w in m["warnings"]}
    assert w["final_error"]["value"] == pytest.approx(final) and f"{final:.3g} m" in w["final_error"]["message"]
    assert m["settling_time"] is None


def test_a_paper_case_far_from_the_paper_warns_with_the_ratio(fmus, tmp_path):
    # ROPOS Case 1, GISMC, complex path at its calibrated heading: MIAC tau_r 2.5 x the paper's (measured)
    stdout, m, _ = _run(tmp_path, "--plant", "ropos_c1.fmu", "--controller", "gismc.fmu", "--trajectory", "complex")
    assert m["paper"]["is_paper_case"] and m["paper"]["table"] == paper_row("ropos_c1", "gismc", "complex")["table"]
    ratios = m["paper"]["ratios"]
    flagged = {c.removeprefix("paper_ratio_") for c in _codes(m) if c.startswith("paper_ratio_")}
    expect = {k for k, r in ratios.items() if not 0.5 <= r <= 2.0 and not (
        k in summary.POSITION_INDICES and abs(m[k] - m["paper"]["values"][k]) <= RATIO_FLOOR_POSITION)}
    assert flagged == expect and "MIAC_tau_r" in flagged
    assert stdout.splitlines()[1].split()[-3:] == ["ours", "paper", "ratio"]


def test_a_shorter_horizon_or_another_heading_hides_the_paper_column(fmus, tmp_path):
    stdout, m, _ = _run(tmp_path, "--t-final", "20", "--x0", "0.7,0.7,0,0,0,0", "-q")
    assert not m["paper"]["is_paper_case"]
    assert m["paper"]["differences"] == ["t_final 20 s (paper: 80 s)",
                                         f"psi0 = 0 rad (0 deg) (paper: {calibrated_psi0('bsiqv'):g} rad "
                                         f"({math.degrees(calibrated_psi0('bsiqv')):g} deg), calibrated: the paper "
                                         "states no heading)"]
    assert stdout == ""


def test_a_gain_preset_for_another_vehicle_than_the_plant_is_a_warning(fmus, tmp_path):
    stdout, m, _ = _run(tmp_path, "--vehicle", "ropos_c1", "--t-final", "5")
    assert "vehicle_mismatch" in _codes(m)                              # was silent
    assert "warning: the gains are the preset for ropos_c1, but the plant FMU is cranger" in stdout
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["derived"]["gain_preset"] == "bsiqv / ropos_c1 / linear"    # and --vehicle did choose them
