"""The calibrated initial heading: the criterion, the data file, the presets, and the committed report.

Nothing here runs a simulation except one short ``iqv-cosim`` run; the report is rebuilt from the committed
``docs/paper/results.json`` and ``docs/robustness/*/results.parquet``.
"""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
from helpers import REPO, run_cli

from orchestrator.campaign import read_table
from orchestrator.cosim.plan import plan_scenario
from orchestrator.model.scenario import Scenario
from orchestrator.paper.data import paper_row
from orchestrator.paper.start import (
    PAPER_CASE_FILE,
    SOURCE_DEFAULT,
    SOURCE_GIVEN,
    calibrated_psi0,
    paper_case_data,
    paper_start,
    resolve_x0,
)
from orchestrator.suite.calibration import (
    HALF_WIDTH,
    calibrate,
    case_distance,
    fit,
    leave_one_case_out,
    paper_tracking_cases,
)
from orchestrator.suite.cases import CONTROLLERS, INDICES, TRAJECTORIES, VEHICLES
from orchestrator.suite.report import write_report
from orchestrator.suite.report.table5 import Obs, agreement, cebv, perror, table5
from orchestrator.suite.report.verdicts import FIT_FACTOR
from orchestrator.suite.studies import load_studies
from plant_fmu.initial_state import PAPER_INITIAL_STATE

DOCS = REPO / "docs"
GRID = np.radians(np.arange(-180.0, 180.0, 1.0))
LAWS = ("bsiqv", "adsmc", "gismc")


def _rows(d_of, fails=lambda law, v, traj, psi: False, laws=LAWS, extra=()):
    """Synthetic heading-study rows: every index of every case = paper x exp(d_of(law, psi)) (so D is known);
    ``fails`` marks a case that stops tracking (late ||e|| 0.5 m) at a heading."""
    rows = []
    for psi in GRID:
        for law in laws:
            d = d_of(law, float(psi))
            for v in VEHICLES:
                for traj in TRAJECTORIES:
                    pr = paper_row(v, law, traj)
                    rows.append({"plant": v, "controller": law, "trajectory": traj, "x0.psi": float(psi),
                                 "status": "ok", "late_mean_position_error": 0.5 if fails(law, v, traj, psi) else 0.05,
                                 **{k: pr[k] * math.exp(d) for k in INDICES}})
    return rows + list(extra)


def _vee(centre_deg, slope=0.01):
    return lambda law, psi: slope * abs(math.degrees(math.remainder(psi - math.radians(centre_deg), 2 * math.pi)))


def test_one_shared_start_at_the_known_optimum_with_its_in_and_out_of_sample_figures():
    cal = calibrate(_rows(_vee(30.0)))
    s = cal.shared
    assert s.laws == CONTROLLERS and math.degrees(s.psi0) == pytest.approx(30.0)
    assert s.distance == pytest.approx(0.0, abs=1e-12) and s.n_fit == s.n_cells == 108
    assert s.window_max == pytest.approx(0.01 * HALF_WIDTH) and s.worst_near == pytest.approx(0.1)
    assert cal.psi0 == {law: s.psi0 for law in CONTROLLERS}
    loco = leave_one_case_out(cal.table, [list(cal.table.laws)])
    assert loco.n_cells == 108 and loco.n_fit == 108 and set(np.round(np.degrees(loco.picks))) == {30.0}


def test_the_plateau_criterion_keeps_off_a_cliff_that_the_smallest_distance_sits_next_to():
    # D has its minimum at 10 deg, but the paper's tracking case BS-IQV C-Ranger complex stops tracking at 4..8 deg
    # and D is flat (+0.002/deg) on the other side: the argmin picks 10, the plateau criterion a heading whose whole
    # +-5 deg window tracks
    def d_of(law, psi):
        x = math.degrees(psi)
        return 0.002 * abs(x - 10.0) if x >= 10.0 else 0.05 * (10.0 - x)

    def fails(law, v, traj, psi):
        return law == "bsiqv" and (v, traj) == ("cranger", "complex") and 4.0 <= math.degrees(psi) <= 8.0

    cal = calibrate(_rows(d_of, fails))
    table = cal.table
    assert math.degrees(fit(table, table.laws, "argmin").psi0) == pytest.approx(10.0)
    # windows that keep clear of 4..8 start at 9; the one from 10 to 20 has the smallest worst D (0.02 at 20)
    assert math.degrees(cal.shared.psi0) == pytest.approx(15.0)
    # the baselines' cases are not reported as tracking by the paper: their failures do not constrain
    cal2 = calibrate(_rows(d_of, lambda law, v, traj, psi: law != "bsiqv" and 10 <= math.degrees(psi) <= 20))
    assert math.degrees(cal2.shared.psi0) == pytest.approx(15.0)
    assert paper_tracking_cases("bsiqv") == tuple((v, t) for t in TRAJECTORIES for v in VEHICLES)
    assert paper_tracking_cases("gismc") == paper_tracking_cases("adsmc") == ()


def test_leave_one_case_out_scores_only_the_left_out_cells():
    # every case agrees exactly at 30 deg except ROPOS Case 2 complex, whose cells are 2x the paper's at every
    # heading: in sample and out of sample its 18 cells miss x1.5 (log 2 > log 1.5), the rest fit
    def ratio(law, psi):
        return _vee(30.0)(law, psi)

    rows = _rows(ratio)
    for r in rows:
        if (r["plant"], r["trajectory"]) == ("ropos_c2", "complex"):
            r.update({k: r[k] * 2.0 for k in INDICES})
    cal = calibrate(rows)
    loco = leave_one_case_out(cal.table, [list(cal.table.laws)])
    assert cal.shared.n_fit == 90 and loco.n_fit == 90 and loco.distance == pytest.approx(math.log(2) / 6)
    per = leave_one_case_out(cal.table, [[law] for law in cal.table.laws])
    assert per.n_cells == 108 and len(per.picks) == 18 and per.n_fit == 90


def test_a_heading_where_a_case_failed_does_not_compete_and_twins_do_not_count():
    twin = {"plant": "cranger_sym", "controller": "bsiqv", "trajectory": "linear", "x0.psi": float(GRID[8]),
            "status": "ok", "late_mean_position_error": 0.0, **{k: 1e-9 for k in INDICES}}
    rows = _rows(_vee(30.0), extra=[twin])
    for r in rows:
        if math.isclose(r["x0.psi"], math.radians(30.0)) and (r["plant"], r["trajectory"]) == ("ropos_c1", "linear"):
            r["status"] = "failed"
    cal = calibrate(rows)
    assert math.isnan(cal.shared.curve[cal.table.index_of(math.radians(30.0))])
    assert abs(math.degrees(cal.shared.psi0) - 30.0) > HALF_WIDTH  # no window that holds the failed heading
    assert case_distance(twin) != case_distance(twin)  # NaN: not a paper case
    with pytest.raises(ValueError, match="no run of a paper case"):
        calibrate([twin])


def test_the_committed_calibration_is_the_one_of_the_committed_heading_study():
    t = read_table(DOCS / "robustness" / "heading")
    assert t["x0.psi"].nunique() == 360 and {"bsiqv", "adsmc", "gismc"} <= set(t["controller"])
    cal = calibrate(t.to_dict("records"))
    data = paper_case_data()
    assert data["campaign"] == "campaigns/heading.toml" and data["shared"]["psi0"] == cal.shared.psi0
    for law in ("bsiqv", "adsmc", "gismc"):
        assert calibrated_psi0(law) == cal.shared.psi0
        assert data["sensitivity"]["per_law"][law]["psi0"] == cal.per_law[law].psi0
    # measured: 17 deg, 69 of 108 cells within x1.5 in sample, and 69 of 108 left out of the fit
    assert math.degrees(cal.shared.psi0) == pytest.approx(17.0) and cal.shared.n_fit == 69
    assert leave_one_case_out(cal.table, [list(cal.table.laws)]).n_fit == 69
    # the criterion's value recomputed by hand from the rows at that heading
    at = t[np.isclose(t["x0.psi"], cal.shared.psi0, atol=1e-12)]
    records = [(r, paper_row(r["plant"], r["controller"], r["trajectory"])) for r in at.to_dict("records")]
    by_hand = [abs(math.log(r[k] / pr[k])) for r, pr in records if pr for k in INDICES]
    assert len(by_hand) == 108 and np.mean(by_hand) == pytest.approx(cal.shared.distance, rel=1e-12)


def test_iqv_paper_calibrate_writes_a_user_file_that_runs_can_be_pointed_at(tmp_path, fmus):
    package = PAPER_CASE_FILE.read_bytes()
    (tmp_path / "heading").mkdir()
    pd = pytest.importorskip("pandas")
    rows = _rows(_vee(-60.0))
    pd.DataFrame(rows).to_parquet(tmp_path / "heading" / "results.parquet")
    res = run_cli("-m", "orchestrator.cli", "paper", "calibrate", str(tmp_path))
    assert res.returncode == 0, res.stderr
    written = tmp_path / "paper_case.json"
    assert PAPER_CASE_FILE.read_bytes() == package  # the package's data is never rewritten
    data = json.loads(written.read_text())
    assert data["shared"]["psi0_deg"] == pytest.approx(-60.0) and f"--paper-case {written}" in res.stdout
    out = tmp_path / "run"
    res = run_cli("-m", "orchestrator.cli", "cosim", "--paper-case", str(written), "--t-final", "0.1", "--out",
                  str(out), "--no-plots", "-q")
    assert res.returncode == 0, res.stderr
    derived = json.loads((out / "manifest.json").read_text())["derived"]
    assert derived["x0"][2] == pytest.approx(math.radians(-60.0)) and str(written) in derived["x0_source"]
    bad = tmp_path / "bad.json"
    bad.write_text('{"psi0": {}}')
    res = run_cli("-m", "orchestrator.cli", "cosim", "--paper-case", str(bad), "--t-final", "0.1", "-q",
                  "--out", str(tmp_path / "r2"))
    assert res.returncode == 1 and "not a calibration file" in res.stderr


def test_the_presets_start_each_law_at_its_calibrated_heading_and_x0_overrides(fmus):
    for law in ("bsiqv", "adsmc", "gismc"):
        plan = plan_scenario(Scenario(plant="ropos_c1.fmu", controller=f"{law}.fmu", trajectory="complex"))
        assert plan.x0 == (0.7, 0.7, calibrated_psi0(law), 0.0, 0.0, 0.0)
        assert plan.parameters["plant"]["psi0"] == calibrated_psi0(law)
        assert plan.info()["x0_source"] == f"calibrated psi0 of {law}"
    given = plan_scenario(Scenario(controller="gismc.fmu", x0=(1.0, 2.0, 0.5, 0.1, 0.0, 0.0)))
    assert given.x0 == (1.0, 2.0, 0.5, 0.1, 0.0, 0.0) and given.x0_source == SOURCE_GIVEN
    assert given.parameters["plant"]["x0"] == 1.0 and given.parameters["plant"]["psi0"] == 0.5
    # the start follows the controller FMU's identity, not a gain preset named for a third-party FMU
    assert plan_scenario(Scenario(controller="bsiqv.fmu", controller_law="gismc")).x0[2] == calibrated_psi0("bsiqv")


def test_a_controller_without_a_calibration_starts_at_the_former_default():
    assert resolve_x0(None, None) == (tuple(PAPER_INITIAL_STATE), SOURCE_DEFAULT)  # a third-party controller
    assert paper_start("constant_thrust").x0 == tuple(PAPER_INITIAL_STATE)
    assert resolve_x0((0, 0, 0, 0, 0, 0), "bsiqv").source == SOURCE_GIVEN
    assert PAPER_INITIAL_STATE[2] == pytest.approx(math.pi / 4)  # the plant FMU's own start values stay pi/4


def test_iqv_cosim_records_the_start_it_used(fmus, tmp_path):
    out = tmp_path / "run"
    res = run_cli("-m", "orchestrator.cli", "cosim", "--controller", "adsmc.fmu", "--t-final", "1", "--x0",
                  "0.7,0.7,pi/2,0,0,0", "--out", str(out), "--no-plots", "-q")
    assert res.returncode == 0, res.stderr
    derived = json.loads((out / "manifest.json").read_text())["derived"]
    assert derived["x0"] == [0.7, 0.7, math.pi / 2, 0.0, 0.0, 0.0] and derived["x0_source"] == SOURCE_GIVEN


def test_table5_formulas_on_hand_made_runs():
    good, bad = Obs(True, 0.05, 0.01, 10.0), Obs(True, 0.5, 0.2, 10.0)
    assert perror({"cranger": good, "ropos_c1": good, "ropos_c2": good}) == "+"
    assert perror({"cranger": bad, "ropos_c1": good, "ropos_c2": good}) == "-/+"
    assert perror({"cranger": bad, "ropos_c1": bad, "ropos_c2": Obs(False, 0.01, 0.0, 1.0)}) == "-"
    assert cebv({"cranger": bad, "ropos_c1": good, "ropos_c2": good}, "linear") == "No*"
    assert cebv({"cranger": bad, "ropos_c1": good, "ropos_c2": good}, "complex") == "No"


@pytest.fixture(scope="module")
def committed(tmp_path_factory):
    """The report rebuilt from the committed results into a copy of docs/paper (nothing runs)."""
    out = tmp_path_factory.mktemp("paper")
    shutil.copy2(DOCS / "paper" / "results.json", out / "results.json")
    shutil.copytree(DOCS / "paper" / "figures", out / "figures")
    payload = json.loads((out / "results.json").read_text())
    studies = load_studies(DOCS / "robustness")
    return payload, studies, write_report(payload, out, studies).read_text()


def test_the_committed_report_regenerates_from_the_committed_results(committed):
    _, _, text = committed
    assert text == (DOCS / "paper" / "report.md").read_text()


def test_bsiqv_cells_fit_or_carry_a_measured_reason_and_every_case_tracks(committed):
    payload, _, text = committed
    res, missed = payload["results"], []
    for v in VEHICLES:
        for traj in TRAJECTORIES:
            r = res[f"main/{v}-bsiqv-{traj}"]
            assert r["complete"] and r["extra"]["late_mean_position_error"] < 0.1, (v, traj)
            assert r["extra"]["x0"][2] == calibrated_psi0("bsiqv")
            for k in INDICES:
                ratio = r["metrics"][k] / paper_row(v, "bsiqv", traj)[k]
                if not 1 / FIT_FACTOR <= ratio <= FIT_FACTOR:
                    missed.append((v, traj, k, ratio))
    assert len(missed) == 8, missed  # measured at the shared start (17 deg): 28 of 36 within x1.5
    assert f"{36 - len(missed)} of 36 cells within ×1.5" in text and "Every case tracks" in text
    rows = [ln for ln in text.splitlines() if ln.startswith(("| ROPOS", "| C-Ranger")) and " | " in ln]
    for v, traj, k, ratio in missed:  # each missed cell has its row with a non-empty reason
        title = {"cranger": "C-Ranger", "ropos_c1": "ROPOS Case 1", "ropos_c2": "ROPOS Case 2"}[v]
        row = next(ln for ln in rows if ln.startswith(f"| {title} {traj} | {k} | {ratio:.3g} |"))
        assert row.rstrip(" |").split(" | ")[-1].strip() not in ("", "–")


def test_table5_from_the_evidence_and_its_agreement_count(committed):
    payload, studies, text = committed
    from orchestrator.paper.data import paper_results

    t5 = table5(payload["results"], studies.com_shift, studies.model_error)
    same, total = agreement(t5, paper_results()["table5_verdicts"])
    assert total == 30 and f"**{same} of 30 verdicts agree with the paper's**" in text and "had 19 of 30" in text
    # the MC spread is a share of 200 draws; MCSR's of the two nominal-model readings
    assert all(v.agreement is not None and 0 <= v.agreement <= 1 for k in t5 for c in t5[k] for v in t5[k][c])
    assert {v.agreement for c in t5["MCSR"] for v in t5["MCSR"][c]} <= {0.5, 1.0}
