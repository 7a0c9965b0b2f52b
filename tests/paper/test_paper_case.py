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
    SOURCE_DEFAULT,
    SOURCE_GIVEN,
    calibrated_psi0,
    paper_case_data,
    paper_start,
    resolve_x0,
)
from orchestrator.suite.calibration import CASES_PER_LAW, FLAT_MARGIN, calibrate, case_distance
from orchestrator.suite.cases import INDICES, TRAJECTORIES, VEHICLES
from orchestrator.suite.report import write_report
from orchestrator.suite.report.table5 import Obs, agreement, cebv, perror, table5
from orchestrator.suite.report.verdicts import FIT_FACTOR
from orchestrator.suite.studies import load_studies
from plant_fmu.initial_state import PAPER_INITIAL_STATE

DOCS = REPO / "docs"
GRID = np.linspace(-math.pi, math.pi, 16, endpoint=False)


def _rows(law, psi_star, slope=0.3, fail_at=None, extra=()):
    """Synthetic campaign rows: every index of every case = paper x exp(slope x |psi - psi_star|) (D known)."""
    rows = []
    for psi in GRID:
        d = slope * abs(math.remainder(psi - psi_star, 2 * math.pi))
        for v in VEHICLES:
            for traj in TRAJECTORIES:
                pr = paper_row(v, law, traj)
                row = {"plant": v, "controller": law, "trajectory": traj, "x0.psi": float(psi), "status": "ok",
                       **{k: pr[k] * math.exp(d) for k in INDICES}}
                if fail_at is not None and math.isclose(psi, fail_at) and (v, traj) == ("cranger", "complex"):
                    row["status"] = "failed"
                rows.append(row)
    return rows + list(extra)


def test_the_calibration_finds_the_known_optimum_and_its_flatness():
    psi_star = GRID[11]
    cal = calibrate(_rows("gismc", psi_star))["gismc"]
    assert cal.psi0 == psi_star and cal.distance == pytest.approx(0.0, abs=1e-12)
    step = GRID[1] - GRID[0]
    assert cal.neighbours == pytest.approx((0.3 * step, 0.3 * step))
    # D grows by 0.3 x step = 0.118 per step: nothing but the optimum lies within FLAT_MARGIN
    assert 0.3 * step > FLAT_MARGIN and cal.band == (psi_star, psi_star) and cal.n_within == 1
    flat = calibrate(_rows("gismc", psi_star, slope=0.01))["gismc"]
    assert flat.psi0 == psi_star and flat.n_within == 16 and flat.at(psi_star + 3 * step) == pytest.approx(0.03 * step)


def test_a_heading_where_one_case_failed_does_not_compete_and_twins_do_not_count():
    psi_star = GRID[3]
    twin = {"plant": "cranger_sym", "controller": "bsiqv", "trajectory": "linear", "x0.psi": float(GRID[8]),
            "status": "ok", **{k: 1e-9 for k in INDICES}}
    cal = calibrate(_rows("bsiqv", psi_star, fail_at=psi_star, extra=[twin]))["bsiqv"]
    assert cal.psi0 in (GRID[2], GRID[4]) and math.isnan(cal.distances[3])
    assert case_distance(twin) != case_distance(twin)  # NaN: not a paper case
    with pytest.raises(ValueError, match=f"all {CASES_PER_LAW} paper cases"):
        calibrate([r for r in _rows("adsmc", 0.0) if r["plant"] != "ropos_c2"])


def test_the_data_file_is_the_calibration_of_the_committed_heading_study():
    t = read_table(DOCS / "robustness" / "heading")
    assert t["x0.psi"].nunique() >= 16 and {"bsiqv", "adsmc", "gismc"} <= set(t["controller"])
    cals = calibrate(t.to_dict("records"))
    data = paper_case_data()
    assert data["campaign"] == "campaigns/heading.toml"
    for law, c in cals.items():
        assert calibrated_psi0(law) == c.psi0
        assert data["psi0"][law]["distance"] == pytest.approx(c.distance, rel=1e-12)
        # the criterion's value recomputed by hand from the rows at that heading
        at = t[(t["controller"] == law) & np.isclose(t["x0.psi"], c.psi0, atol=1e-12)]
        by_hand = [abs(math.log(r[k] / paper_row(r["plant"], law, r["trajectory"])[k]))
                   for r in at.to_dict("records") if paper_row(r["plant"], law, r["trajectory"]) for k in INDICES]
        assert len(by_hand) == 36 and np.mean(by_hand) == pytest.approx(c.distance, rel=1e-12)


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
    assert len(missed) <= 6, missed  # measured: 30 of 36 within x1.5
    assert f"{36 - len(missed)} of 36 cells within ×1.5" in text and "Every case tracks" in text
    rows = [ln for ln in text.splitlines() if ln.startswith("| ROPOS") and "| MIA_" in ln or "| RMS_e |" in ln]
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
