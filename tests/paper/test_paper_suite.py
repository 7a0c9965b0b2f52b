"""The paper suite, reduced to the C-Ranger cases at full length, through the real FMUs on warm campaign workers."""

from __future__ import annotations

import copy
import json
import re

import pytest
from helpers import PAPER, REPO

from orchestrator.paper.start import calibrated_psi0
from orchestrator.suite.cases import CONTROLLERS, INDICES, PSI0_PI_4, Case
from orchestrator.suite.report import table5_single_runs, write_report
from orchestrator.suite.runs import run_suite

AW = (("controller.anti_windup", 1.0),)


@pytest.fixture(scope="module")
def suite(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    cases = [Case("cranger", c, t) for t in ("linear", "complex") for c in CONTROLLERS]
    cases += [Case("cranger_sym", c, t, tag="sym") for t in ("linear", "complex") for c in CONTROLLERS]
    # windup or start: the complex case from the former default pi/4, as printed and with anti-windup
    cases += [Case("cranger", "bsiqv", "complex", x0=PSI0_PI_4, tag="pi4"),
              Case("cranger", "bsiqv", "complex", overrides=AW, x0=PSI0_PI_4, tag="pi4aw")]
    results = run_suite(cases, out, jobs=2, plots_for=lambda c: False, progress=False)
    assert all(r["complete"] for r in results.values()), {n: r["error"] for n, r in results.items()}
    return {"results": results, "manifest": {"command": ["pytest"], "n_runs": len(cases)}}, out


def test_a_reduced_live_run_reproduces_the_committed_numbers(suite):
    # the six C-Ranger main cases at the calibrated headings, against docs/paper/results.json (same FMUs, same
    # master: equal to rounding; compiled or not, the model math is bit-identical)
    payload, _ = suite
    committed = json.loads((REPO / "docs" / "paper" / "results.json").read_text())["results"]
    for c in CONTROLLERS:
        for t in ("linear", "complex"):
            name = f"main/cranger-{c}-{t}"
            ours, theirs = payload["results"][name], committed[name]
            assert ours["extra"]["x0"] == theirs["extra"]["x0"] == [0.7, 0.7, calibrated_psi0(c), 0.0, 0.0, 0.0]
            for k in (*INDICES, "settling_time", "final_position_error"):
                want = theirs["metrics"][k]
                assert ours["metrics"][k] == (want if want is None else pytest.approx(want, rel=1e-9, abs=1e-12)), \
                    (name, k)


def paper_row(vehicle, ctrl, traj):
    return next(r for r in PAPER["runs"] if (r["vehicle"], r["controller"], r["trajectory"]) == (vehicle, ctrl, traj))


def test_bsiqv_on_c_ranger_within_a_factor_1_5_at_the_shared_calibrated_heading_but_mia_ye(suite):
    payload, _ = suite
    res = payload["results"]
    # measured ratios at 17 deg: linear 0.94, 0.13, 0.71, 0.96, 0.86, 0.95; complex 0.85, 2.04, 1.03, 1.02, 1.29,
    # 1.05: MIA_ye is the exception on both paths (the report: a start transient over the paper's window)
    for t in ("linear", "complex"):
        m, pr = res[f"main/cranger-bsiqv-{t}"]["metrics"], paper_row("cranger", "bsiqv", t)
        outside = {k for k in INDICES if not 1 / 1.5 < m[k] / pr[k] < 1.5}
        assert outside == {"MIA_ye"}, (t, {k: m[k] / pr[k] for k in INDICES})
        assert res[f"main/cranger-bsiqv-{t}"]["extra"]["late_mean_position_error"] < 0.1


def test_the_complex_failure_from_pi_4_is_windup_that_the_start_triggers(suite):
    payload, _ = suite
    res = payload["results"]
    printed, frozen = res["pi4/cranger-bsiqv-complex"], res["pi4aw/cranger-bsiqv-complex"]
    # from pi/4 the law as printed winds up (tau_r at its limit for most of the run, w2c in the thousands) ...
    assert printed["extra"]["late_mean_position_error"] > 0.2 and printed["extra"]["final_w2_hat"] > 1000
    assert printed["metrics"]["time_in_saturation_r"] > 60.0
    # ... the same start with the integrals and estimates frozen under saturation tracks, and so does the law
    # as printed from its calibrated start
    assert frozen["extra"]["late_mean_position_error"] < 0.1 and frozen["extra"]["final_w2_hat"] < 100
    calibrated = res["main/cranger-bsiqv-complex"]
    assert calibrated["extra"]["late_mean_position_error"] < 0.1 and calibrated["extra"]["final_w2_hat"] < 1000


def test_table5_pattern_on_c_ranger(suite):
    payload, _ = suite
    t5 = table5_single_runs(payload["results"], vehicles=("cranger",))
    paper = PAPER["table5_verdicts"]
    # the verdicts of the C-Ranger runs at the calibrated headings (criteria: orchestrator/suite/report/table5.py)
    assert t5["Error_ye"]["gismc"] == paper["Error_ye"]["gismc"] == ["-", "-"]
    assert t5["Error_ye"]["bsiqv"] == ["+", "+"] and t5["P.Error"]["bsiqv"] == ["+", "+"]
    assert t5["P.Error"]["gismc"] == ["-", "-"]
    assert t5["CIV"]["gismc"] == t5["CIV"]["adsmc"] == ["++", "++"] == paper["CIV"]["gismc"]
    assert "CEBV" not in t5  # needs both vehicle families


def test_report_numbers_come_from_the_runs(suite, tmp_path):
    payload, _ = suite
    report = write_report(payload, tmp_path).read_text()
    m = payload["results"]["main/cranger-gismc-linear"]["metrics"]
    row = next(ln for ln in report.splitlines() if ln.startswith("| C-Ranger | linear | GISMC |"))
    assert f"{m['MIA_ye']:.4g} / 0.3046 ({m['MIA_ye'] / 0.3046:.2g})" in row
    # change one input and the table follows
    changed = copy.deepcopy(payload)
    changed["results"]["main/cranger-gismc-linear"]["metrics"]["MIA_ye"] = 0.6092
    report2 = write_report(changed, tmp_path / "b").read_text()
    row2 = next(ln for ln in report2.splitlines() if ln.startswith("| C-Ranger | linear | GISMC |"))
    assert "0.6092 / 0.3046 (2)" in row2 and row2 != row
    # and the list of >25 % differences picks it up
    assert re.search(r"\| C-Ranger linear GISMC \| MIA_ye \| 0\.6092 \| 0\.3046 \| 2\.00 \|", report2)


def test_suite_reports_a_failing_case_instead_of_stopping(fmus, tmp_path):
    cases = [Case("cranger", "bsiqv", "linear", overrides=(("plant.m33", 1.0),), tag="bad"),
             Case("cranger", "gismc", "linear", overrides=(("plant.n_substeps", 5.0),), tag="ok")]
    res = run_suite(cases, tmp_path, jobs=2, plots_for=lambda c: False, progress=False)
    bad, ok = res["bad/cranger-bsiqv-linear"], res["ok/cranger-gismc-linear"]
    assert not bad["complete"] and "M is not positive definite" in bad["error"]
    assert ok["complete"]
